//! Shared pieces of the refiner's tests: one device per test binary, a
//! Gaussian model of an LM-O mesh, pose noise and pose errors.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};

use lie::{Camera, Se3, So3, Vector3, Vector6};
use rand::Rng;
use refine::Refiner;
use render::{GpuContext, GpuModel, Renderer};
use splat::{GaussianModel, InitOptions, RenderSettings};
use testdata::shared::{PerBinary, Shared};

pub struct Gpu {
    pub ctx: GpuContext,
    pub refiner: Refiner,
    pub renderer: Renderer,
}

/// The device, a refiner and a renderer (for targets), shared by the tests
/// of one binary; lavapipe on two cores gains nothing from parallel tests.
pub fn gpu() -> Shared<Gpu> {
    static GPU: PerBinary<Gpu> = PerBinary::new(|gpu| {
        // A lost device has nothing left in flight.
        let _ = gpu.ctx.wait();
    });
    GPU.get(|| {
        let ctx = GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
        eprintln!("adapter: {}", ctx.describe());
        let refiner = Refiner::new(&ctx);
        let renderer = Renderer::new(&ctx);
        Gpu { ctx, refiner, renderer }
    })
}

/// The LM-O mesh of `obj_id` in the test data folder; `None` (the test
/// skips) where it is missing.
#[track_caller]
pub fn lmo_model_path(obj_id: u32) -> Option<PathBuf> {
    testdata::require(&format!("lmo/models/obj_{obj_id:06}.ply"))
}

/// `None` as [`lmo_model_path`].
#[track_caller]
pub fn load_mesh(obj_id: u32) -> Option<bop::Mesh> {
    Some(bop::Mesh::from_ply(&lmo_model_path(obj_id)?).expect("the LM-O models of the test data folder"))
}

/// The sRGB transfer function inverted, as `synth` applies it to vertex
/// colours before shading: the model carries the same linear albedo.
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// `n` disc Gaussians on the mesh surface, coloured by the linear albedo
/// times `albedo_gain`, mostly opaque, SH degree 3.
pub fn model_from_mesh(mesh: &bop::Mesh, n: usize, albedo_gain: f32, seed: u64) -> GaussianModel {
    baked_model_from_mesh(mesh, n, seed, |_| albedo_gain)
}

/// As [`model_from_mesh`], with the diffuse shading of `light` seen from
/// `cam_from_obj` baked into the colours, as a reconstruction from views
/// under that light bakes it (faces turned away from the light get the
/// ambient term only; the light turns with the object, so only
/// views near `cam_from_obj` are consistent with it).
pub fn lit_model_from_mesh(mesh: &bop::Mesh, n: usize, seed: u64, light: &synth::Light, cam_from_obj: &Se3) -> GaussianModel {
    let l = light.direction_cam.cast::<f64>();
    let light_obj = cam_from_obj.rotation.inverse().transform(&l).cast::<f32>();
    baked_model_from_mesh(mesh, n, seed, |normal| {
        let diffuse = Vector3::from(normal).dot(&light_obj).max(0.0);
        light.ambient + light.intensity * diffuse
    })
}

fn baked_model_from_mesh(mesh: &bop::Mesh, n: usize, seed: u64, gain: impl Fn([f32; 3]) -> f32) -> GaussianModel {
    let colors: Option<Vec<[f32; 3]>> =
        mesh.colors.as_ref().map(|c| c.iter().map(|c| c.map(|v| srgb_to_linear(f32::from(v) / 255.0))).collect());
    let samples = splat::sample_mesh_surface(&mesh.vertices_m, &mesh.triangles, colors.as_deref(), n, seed).unwrap();
    let colors: Option<Vec<[f32; 3]>> = samples.colors.map(|c| {
        c.iter().zip(&samples.normals).map(|(c, &normal)| c.map(|v| (v * gain(normal)).min(1.0))).collect()
    });
    let options = InitOptions { opacity_logit: 2.0, ..InitOptions::default() };
    GaussianModel::from_points(&samples.positions, colors.as_deref(), Some(&samples.normals), &options).unwrap()
}

/// LM-O's 640×480 camera.
pub fn camera() -> Camera {
    synth::lmo_camera(640, 480)
}

/// `pose` turned by `degrees` about a random axis through the object origin
/// and shifted by `metres` in a random direction perpendicular to the
/// viewing ray when `lateral`, else in any direction.
pub fn perturb(rng: &mut impl Rng, pose: &Se3, degrees: f64, metres: f64, lateral: bool) -> Se3 {
    let mut unit = || {
        let v = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        v.normalize()
    };
    let axis = unit();
    let mut shift = unit();
    if lateral {
        let ray = pose.translation.normalize();
        shift = (shift - ray * shift.dot(&ray)).normalize();
    }
    let rotated = pose.right_perturb(&Vector6::new(0.0, 0.0, 0.0, axis.x, axis.y, axis.z).scale(degrees.to_radians()));
    Se3::new(rotated.rotation, pose.translation + shift * metres)
}

/// (rotation error in degrees, translation error in metres).
pub fn pose_error(estimate: &Se3, truth: &Se3) -> (f64, f64) {
    (estimate.rotation.angle_to(&truth.rotation).to_degrees(), (estimate.translation - truth.translation).norm())
}

/// The full-frame images of `model` at `cam_from_obj` as an observation:
/// colour, expected depth (metres) and the mask where alpha > 0.5.
pub struct Target {
    pub rgb: Vec<[f32; 3]>,
    pub depth: Vec<f32>,
    pub mask: Vec<bool>,
}

pub fn render_target(gpu: &mut Gpu, model: &GpuModel, cam_from_obj: &Se3, camera: &Camera) -> Target {
    let Gpu { ctx, renderer, .. } = gpu;
    let frame = renderer.render(ctx, model, cam_from_obj, camera, &RenderSettings::default()).unwrap();
    let images = frame.read(ctx).unwrap();
    Target {
        rgb: images.rgb,
        depth: images.depth.iter().zip(&images.alpha).map(|(d, &a)| if a > 0.5 { d / a } else { 0.0 }).collect(),
        mask: images.alpha.iter().map(|&a| a > 0.5).collect(),
    }
}

/// The ape's mesh sampled into 2,000 Gaussians, on the GPU, and the GPU's
/// own render of it at an LM-O pose through [`camera`]: a case where only
/// the optimiser can err. `None` without the LM-O data.
pub struct RenderedApe {
    pub host: GaussianModel,
    pub model: GpuModel,
    pub truth: Se3,
    pub target: Target,
}

pub fn rendered_ape(gpu: &mut Gpu) -> Option<RenderedApe> {
    let ape = load_mesh(1)?;
    let host = model_from_mesh(&ape, 2000, 1.0, 7);
    let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
    let truth = pose([2.0, 0.4, -0.3], [0.02, -0.01, 0.8]);
    let target = render_target(gpu, &model, &truth, &camera());
    Some(RenderedApe { host, model, truth, target })
}

/// The reference schedule shortened to fit lavapipe (the same phases and
/// learning rates, `iterations` spread as 45:95:20:15), with a depth weight
/// that lets depth fix the distance (the reference's 2e-5 per metre leaves
/// depth to GS-ICP), at most `max_crop_side` render pixels.
pub fn short_options(iterations: u32, max_crop_side: u32) -> refine::RefineOptions {
    let mut options = refine::RefineOptions { max_crop_side, ..refine::RefineOptions::default() };
    let shares = [45, 95, 20, 15];
    for (phase, share) in options.phases.iter_mut().zip(shares) {
        phase.iterations = (iterations * share).div_ceil(175).max(1);
    }
    options.loss.depth_weight = 1.0;
    options
}

/// An LM-O pose in front of the camera: `rotation` (axis-angle) at `translation` metres.
pub fn pose(axis_angle: [f64; 3], translation: [f64; 3]) -> Se3 {
    Se3::new(So3::exp(&Vector3::from(axis_angle)), Vector3::from(translation))
}

/// A frame of the mesh drawn by `synth` (not by the splatting renderer)
/// under `light`, on black: linear colour, depth in metres, the object's mask.
pub fn synth_target(mesh: &bop::Mesh, cam_from_obj: &Se3, camera: &Camera, light: &synth::Light) -> Target {
    // The path only names the mesh in errors; `mesh` is already loaded.
    let model = synth::Model::from_mesh(mesh, Path::new("lmo/models/obj_000001.ply")).unwrap();
    let gbuffer = synth::rasterize(camera, &[synth::Instance { model: &model, cam_from_obj: *cam_from_obj }]);
    let background = vec![[0.0; 3]; gbuffer.depth_m.len()];
    Target {
        rgb: synth::shade(camera, &gbuffer, light, &background),
        depth: gbuffer.depth_m.clone(),
        mask: gbuffer.instance.iter().map(|i| *i == Some(0)).collect(),
    }
}
