//! On a plate of Gaussians: frames that cannot be registered give a typed
//! error, never a panic; and translation-only stages keep the rotation.

use icp::{register, GaussianRaycaster, HitRule, IcpError, IcpOptions, Observation};
use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use splat::{GaussianModel, InitOptions};

const W: u32 = 64;
const H: u32 = 48;

fn camera() -> Camera {
    Camera::new(Intrinsics::new(120.0, 120.0, 31.5, 23.5).unwrap(), W, H)
}

/// A 10 cm square of opaque discs facing the camera, 0.5 m away.
fn plate() -> (GaussianRaycaster, Se3) {
    let positions: Vec<[f32; 3]> = (0..40).flat_map(|i| (0..40).map(move |j| [i as f32 * 0.0025 - 0.05, j as f32 * 0.0025 - 0.05, 0.0])).collect();
    let normals = vec![[0.0, 0.0, 1.0]; positions.len()];
    let init = InitOptions { opacity_logit: 3.0, sh_degree: 0, ..InitOptions::default() };
    let model = GaussianModel::from_points(&positions, None, Some(&normals), &init).unwrap();
    let raycaster = GaussianRaycaster::new(&model, HitRule::default()).unwrap();
    (raycaster, Se3::new(So3::identity(), Vector3::new(0.0, 0.0, 0.5)))
}

fn full_mask() -> Vec<bool> {
    vec![true; (W * H) as usize]
}

fn run(depth: &[f32], mask: &[bool], pose: &Se3) -> Result<icp::Registration, IcpError> {
    let (raycaster, _) = plate();
    let observation = Observation::new(camera(), depth, mask)?;
    register(&raycaster, &observation, pose, &IcpOptions::default())
}

/// 5° of tilt about x and 2 cm too far: the plane's normal fixes the tilt,
/// unless every stage may move only the translation.
#[test]
fn translation_only_stages_keep_the_rotation_and_later_stages_free_it() {
    let (raycaster, pose) = plate();
    let depth = vec![0.5; (W * H) as usize];
    let tilt = So3::exp(&Vector3::new(5f64.to_radians(), 0.0, 0.0));
    let start = Se3::new(tilt * pose.rotation, pose.translation + Vector3::new(0.0, 0.0, 0.02));
    let mask = full_mask();
    let observation = Observation::new(camera(), &depth, &mask).unwrap();
    let stages = IcpOptions::default().stage_distances_m.len();
    let locked = IcpOptions { translation_only_stages: stages, ..IcpOptions::default() };
    let result = register(&raycaster, &observation, &start, &locked).unwrap();
    assert_eq!(result.cam_from_obj.rotation, start.rotation);
    let freed = IcpOptions { translation_only_stages: 1, ..IcpOptions::default() };
    let result = register(&raycaster, &observation, &start, &freed).unwrap();
    let left = result.cam_from_obj.rotation.angle_to(&pose.rotation).to_degrees();
    assert!(left < 0.5, "{left}° of the 5° tilt left");
}

#[test]
fn a_clean_plate_registers() {
    let (_, pose) = plate();
    let depth = vec![0.5; (W * H) as usize];
    let start = Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, 0.0, 0.02));
    let result = run(&depth, &full_mask(), &start).unwrap();
    // A plane constrains only the depth: that is what must come back.
    assert!((result.cam_from_obj.translation.z - 0.5).abs() < 1e-4, "{:?}", result.cam_from_obj);
    assert!(result.inlier_fraction > 0.99);
}

#[test]
fn empty_mask() {
    let (_, pose) = plate();
    let depth = vec![0.5; (W * H) as usize];
    let err = run(&depth, &vec![false; (W * H) as usize], &pose).unwrap_err();
    assert!(matches!(err, IcpError::EmptyMask), "{err}");
}

#[test]
fn mask_without_valid_depth() {
    let (_, pose) = plate();
    let mut depth = vec![0.5; (W * H) as usize];
    let mut mask = vec![false; (W * H) as usize];
    for i in 0..100 {
        mask[i] = true;
        depth[i] = 0.0;
    }
    let err = run(&depth, &mask, &pose).unwrap_err();
    assert!(matches!(err, IcpError::NoValidDepth { mask_pixels: 100 }), "{err}");
}

#[test]
fn all_zero_depth() {
    let (_, pose) = plate();
    let err = run(&vec![0.0; (W * H) as usize], &full_mask(), &pose).unwrap_err();
    assert!(matches!(err, IcpError::NoValidDepth { .. }), "{err}");
}

#[test]
fn nan_and_infinite_depth() {
    let (_, pose) = plate();
    let err = run(&vec![f32::NAN; (W * H) as usize], &full_mask(), &pose).unwrap_err();
    assert!(matches!(err, IcpError::NoValidDepth { .. }), "{err}");
    // Scattered NaN and infinity are holes, not points.
    let depth: Vec<f32> = (0..W * H).map(|i| [0.5, f32::NAN, f32::INFINITY, -1.0][i as usize % 4]).collect();
    let start = Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, 0.0, 0.01));
    let result = run(&depth, &full_mask(), &start).unwrap();
    assert!((result.cam_from_obj.translation.z - 0.5).abs() < 1e-4);
}

#[test]
fn nan_pose() {
    let (_, pose) = plate();
    let depth = vec![0.5; (W * H) as usize];
    let nan_pose = Se3::new(pose.rotation, Vector3::new(f64::NAN, 0.0, 0.5));
    let err = run(&depth, &full_mask(), &nan_pose).unwrap_err();
    assert!(matches!(err, IcpError::NonFinitePose), "{err}");
    let (raycaster, _) = plate();
    assert!(matches!(raycaster.cast(&nan_pose, &camera().intrinsics, &[[0, 0]]), Err(IcpError::NonFinitePose)));
}

#[test]
fn pose_that_misses_the_mask() {
    let (_, pose) = plate();
    let depth = vec![0.5; (W * H) as usize];
    let away = Se3::new(pose.rotation, Vector3::new(2.0, 0.0, 0.5));
    let err = run(&depth, &full_mask(), &away).unwrap_err();
    assert!(matches!(err, IcpError::TooFewSourcePoints { stage: 0, .. }), "{err}");
    // Behind the camera the model is not seen either.
    let behind = Se3::new(pose.rotation, Vector3::new(0.0, 0.0, -0.5));
    assert!(matches!(run(&depth, &full_mask(), &behind), Err(IcpError::TooFewSourcePoints { .. })));
}

#[test]
fn depth_far_from_the_model_has_no_correspondences() {
    let (_, pose) = plate();
    let depth = vec![1.5; (W * H) as usize];
    let err = run(&depth, &full_mask(), &pose).unwrap_err();
    assert!(matches!(err, IcpError::TooFewCorrespondences { stage: 0, .. }), "{err}");
}

#[test]
fn wrong_sizes_and_options() {
    let depth = vec![0.5; 10];
    let err = Observation::new(camera(), &depth, &full_mask()).unwrap_err();
    assert!(matches!(err, IcpError::ImageSize { what: "depth_m", len: 10, .. }), "{err}");
    let zero = Camera::new(camera().intrinsics, 0, 0);
    assert!(matches!(Observation::new(zero, &[], &[]), Err(IcpError::InvalidCamera(_))));

    let (raycaster, pose) = plate();
    let depth = vec![0.5; (W * H) as usize];
    let mask = full_mask();
    let observation = Observation::new(camera(), &depth, &mask).unwrap();
    for options in [
        IcpOptions { stage_distances_m: vec![], ..IcpOptions::default() },
        IcpOptions { stage_distances_m: vec![0.01, f64::NAN], ..IcpOptions::default() },
        IcpOptions { trim_fraction: 0.0, ..IcpOptions::default() },
        IcpOptions { ray_stride_px: 0, ..IcpOptions::default() },
    ] {
        let err = register(&raycaster, &observation, &pose, &options).unwrap_err();
        assert!(matches!(err, IcpError::InvalidOptions(_)), "{err}");
    }
}

#[test]
fn models_nothing_can_hit() {
    let faint = GaussianModel::from_points(&[[0.0; 3], [0.01, 0.0, 0.0]], None, None, &InitOptions::default()).unwrap();
    // 3DGS's initial opacity 0.1 is below the default threshold.
    let err = GaussianRaycaster::new(&faint, HitRule::default()).err().unwrap();
    assert!(matches!(err, IcpError::NoHittableGaussians { usable: 0, total: 2 }), "{err}");
    let err = GaussianRaycaster::new(&GaussianModel::default(), HitRule::NearestMean { epsilon_m: 0.001 }).err().unwrap();
    assert!(matches!(err, IcpError::NoHittableGaussians { total: 0, .. }), "{err}");
    let err = GaussianRaycaster::new(&faint, HitRule::NearestMean { epsilon_m: -1.0 }).err().unwrap();
    assert!(matches!(err, IcpError::InvalidOptions(_)), "{err}");
    let mut broken = faint.clone();
    broken.means[0][1] = f32::NAN;
    assert!(matches!(GaussianRaycaster::new(&broken, HitRule::default()), Err(IcpError::InvalidModel(_))));
}
