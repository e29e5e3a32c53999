//! Reconstruction end to end on lavapipe (`WGPU_BACKEND=vulkan`), and the
//! typed refusals of bad input.

use std::path::Path;

use lie::{Camera, Intrinsics, Se3};
use recon::{MeshViewOptions, ReconError, ReconOptions, View, ViewSampling};

/// A 6 cm cube whose faces have six different colours (vertices repeated
/// per face so the colours do not blend across edges), centred at the origin.
fn coloured_cube() -> bop::Mesh {
    let h = 0.03f32;
    let colours: [[u8; 3]; 6] = [[220, 40, 40], [40, 200, 40], [40, 60, 220], [230, 210, 40], [200, 40, 200], [40, 200, 210]];
    let mut mesh = bop::Mesh { colors: Some(Vec::new()), ..Default::default() };
    for (face, colour) in colours.iter().enumerate() {
        let (axis, sign) = (face / 2, if face % 2 == 0 { 1.0 } else { -1.0 });
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let base = mesh.vertices_m.len() as u32;
        for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let mut p = [0.0; 3];
            p[axis] = sign * h;
            p[u] = a * h;
            p[v] = b * h;
            mesh.vertices_m.push(p);
            mesh.colors.as_mut().expect("set above").push(*colour);
        }
        // Counter-clockwise seen from outside.
        let quad = if sign > 0.0 { [[0, 1, 2], [0, 2, 3]] } else { [[0, 2, 1], [0, 3, 2]] };
        mesh.triangles.extend(quad.map(|t| t.map(|i| base + i)));
    }
    mesh
}

fn small_view() -> View {
    let camera = Camera::new(Intrinsics::new(50.0, 50.0, 7.5, 7.5).expect("intrinsics"), 16, 16);
    let mut mask = vec![false; 256];
    mask[120] = true;
    View {
        camera,
        cam_from_obj: Se3::from_rt(&lie::Matrix3::identity(), &lie::Vector3::new(0.0, 0.0, 0.5)).expect("pose"),
        rgb: vec![[0.5; 3]; 256],
        mask,
        depth: None,
        frame: None,
    }
}

fn tiny_model() -> splat::GaussianModel {
    recon::init_in_box([-0.01; 3], [0.01; 3], 8, 0, 1).expect("model")
}

#[test]
fn bad_input_is_refused_with_typed_errors() {
    let options = ReconOptions::new(10);
    let run = |views: &[View]| recon::reconstruct(views, tiny_model(), &options, |_| {});
    assert!(matches!(run(&[]), Err(ReconError::NoViews)));

    let mut short = small_view();
    short.rgb.pop();
    assert!(matches!(run(&[small_view(), short]), Err(ReconError::ViewSize { view: 1, field: "rgb", len: 255, expected: 256, .. })));

    let mut empty = small_view();
    empty.mask.fill(false);
    assert!(matches!(run(&[empty]), Err(ReconError::EmptyMask { view: 0 })));

    let mut nan_pose = small_view();
    nan_pose.cam_from_obj = Se3::new(lie::So3::identity(), lie::Vector3::new(f64::NAN, 0.0, 0.5));
    assert!(matches!(run(&[nan_pose]), Err(ReconError::NonFinitePose { view: 0 })));

    let mut nan_rgb = small_view();
    nan_rgb.rgb[3] = [f32::NAN, 0.0, 0.0];
    assert!(matches!(run(&[nan_rgb]), Err(ReconError::NonFinite { view: 0, field: "rgb", pixel: 3 })));

    let zero = ReconOptions::new(0);
    assert!(matches!(
        recon::reconstruct(&[small_view()], tiny_model(), &zero, |_| {}),
        Err(ReconError::InvalidOption { field: "iterations", .. })
    ));
}

#[test]
fn kernels_pass_naga_validation() {
    for (name, source) in recon::kernels() {
        let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        // Parameters are read-only storage (see `render::params_buffer`).
        for (_, global) in module.global_variables.iter() {
            assert!(global.space != naga::AddressSpace::Uniform, "{name}: `{:?}` is a uniform", global.name);
        }
    }
}

/// 30 views of the cube at 48 px (every 5th held out), 1,000 surface
/// samples (albedo colours, while the views are shaded), 150 iterations,
/// at most 2,500 Gaussians: the held-out views must come out right.
#[test]
fn reconstructs_a_coloured_cube_from_mesh_views() {
    let mesh = coloured_cube();
    let options = MeshViewOptions { views: 30, sampling: ViewSampling::Crop(48), seed: 3, ..Default::default() };
    let views = recon::mesh_views(&mesh, Path::new("coloured cube"), &options).expect("views");
    let (train, held_out) = recon::split_held_out(views, 5);
    assert_eq!((train.len(), held_out.len()), (24, 6));
    let init = recon::init_from_mesh(&mesh, 1000, 3, 7).expect("init");
    let ctx = render::GpuContext::new().expect("GPU (set WGPU_BACKEND=vulkan for lavapipe)");
    let (before, _) = recon::evaluate(&ctx, &init, &held_out).expect("evaluate init");

    let mut recon_options = ReconOptions { seed: 5, ..ReconOptions::new(150) };
    recon_options.densify.max_gaussians = 2500;
    let mut last = None;
    let (model, report) =
        recon::reconstruct_on(&ctx, &train, init, &recon_options, |p| last = Some(*p)).expect("reconstruct");
    let (after, _) = recon::evaluate(&ctx, &model, &held_out).expect("evaluate");
    eprintln!("before {:?}\nafter {:?}\nreport {report:?}", before.mean, after.mean);

    assert_eq!(last.map(|p| p.iteration), Some(150));
    assert_eq!(report.gaussians, model.len());
    model.validate().expect("a valid model");
    // Measured on lavapipe (seed 5): IoU 0.798 → 0.954, masked PSNR
    // 10.5 → 16.6 dB, SSIM 0.59 → 0.76. The thresholds leave room for the
    // summation order of the GPU's float atomics; a run that does not learn
    // the silhouette or the colours misses them.
    assert!(after.mean.silhouette_iou > 0.9, "IoU {}", after.mean.silhouette_iou);
    assert!(
        after.mean.masked_psnr > before.mean.masked_psnr + 3.0,
        "PSNR {} from {}",
        after.mean.masked_psnr,
        before.mean.masked_psnr
    );
}
