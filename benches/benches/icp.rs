//! GS-ICP for one object at 640×480 with a 20k-Gaussian model (the LM-O
//! driller sampled from its mesh): the ray cast alone, and the whole
//! registration (target cloud, re-casts, ICP) from a pose 30 mm off along
//! the viewing ray, 10 mm across and 10° off. The observed depth is the
//! reference renderer's expected depth at the true pose.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use icp::{mask_pixels, register, GaussianRaycaster, HitRule, IcpOptions, Observation};
use lie::{Camera, Intrinsics, Se3, So3, Vector3, Vector6};
use splat::{GaussianModel, InitOptions, RenderSettings};

const GAUSSIANS: usize = 20_000;

/// `None` (the bench is skipped, saying so) where the LM-O copy is missing.
fn driller() -> Option<GaussianModel> {
    let root = testdata::require("lmo")?;
    let mesh = bop::Dataset::open(root).expect("LM-O copy of the test data folder").model(8).expect("driller model");
    let samples = splat::sample_mesh_surface(&mesh.vertices_m, &mesh.triangles, None, GAUSSIANS, 8).expect("samples");
    let init = InitOptions { opacity_logit: 3.0, sh_degree: 0, ..InitOptions::default() };
    Some(GaussianModel::from_points(&samples.positions, None, Some(&samples.normals), &init).expect("model"))
}

fn gs_icp(c: &mut Criterion) {
    let Some(model) = driller() else { return };
    let camera = Camera::new(Intrinsics::new(572.4114, 573.57043, 325.2611, 242.04899).expect("LM-O intrinsics"), 640, 480);
    let gt = Se3::new(So3::exp(&Vector3::new(1.2, -0.8, 0.4)), Vector3::new(0.02, -0.01, 0.8));
    let image = splat::reference::render(&model, &gt, &camera, &RenderSettings::default()).expect("reference render");
    let mask: Vec<bool> = image.alpha.iter().map(|&a| a > 0.5).collect();
    let depth_m: Vec<f32> = image.depth.iter().zip(&image.alpha).map(|(&d, &a)| if a > 0.5 { d / a } else { 0.0 }).collect();
    let ray = gt.translation.normalize();
    let across = ray.cross(&Vector3::y()).normalize();
    let start = gt.right_perturb(&Vector6::new(0.0, 0.0, 0.0, 0.0, 10f64.to_radians(), 0.0));
    let start = Se3::new(start.rotation, start.translation + ray * 0.03 + across * 0.01);

    let raycaster = GaussianRaycaster::new(&model, HitRule::default()).expect("raycaster");
    let observation = Observation::new(camera, &depth_m, &mask).expect("observation");
    let options = IcpOptions::default();
    let pixels = mask_pixels(&mask, camera.width, options.ray_stride_px);
    let result = register(&raycaster, &observation, &start, &options).expect("registration");
    println!(
        "{} mask pixels, {} rays; error after ICP {:.2} mm, {:.2} deg, {} iterations",
        mask.iter().filter(|&&m| m).count(),
        pixels.len(),
        (result.cam_from_obj.translation - gt.translation).norm() * 1e3,
        result.cam_from_obj.rotation.angle_to(&gt.rotation).to_degrees(),
        result.iterations
    );

    let mut group = c.benchmark_group("gs_icp 640x480, 20k Gaussians");
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    group.bench_function("build BVH", |b| b.iter(|| GaussianRaycaster::new(&model, HitRule::default()).expect("raycaster")));
    group.bench_function("ray cast", |b| b.iter(|| raycaster.cast(&start, &camera.intrinsics, &pixels).expect("cast")));
    group.bench_function("register", |b| b.iter(|| register(&raycaster, &observation, &start, &options).expect("registration")));
    group.finish();
}

criterion_group!(benches, gs_icp);
criterion_main!(benches);
