//! GS-ICP on synthetic RGB-D frames with exact ground truth: LM-O meshes
//! drawn by `synth` with Kinect-like depth noise and holes, registered with
//! Gaussian models sampled from the same meshes, from GT perturbed by 30 mm
//! along the viewing ray, 10 mm across it and 10°.

mod common;

use common::{lmo_object, median, perturb, pose_errors, random_pose, LmoObject};
use icp::{register, register_to, Dof, GaussianRaycaster, HitRule, IcpOptions, Observation, TargetCloud};
use lie::Se3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use synth::{degrade_depth, lmo_camera, rasterize, DepthNoise, Instance};

const OBJECTS: [u32; 5] = [1, 5, 6, 8, 9];
const TRIALS_PER_OBJECT: usize = 4;

struct Trial {
    obj_id: u32,
    before: (f64, f64),
    after: (f64, f64),
    inlier_fraction: f64,
    rmse_m: f64,
}

/// `None` (the test skips) where the LM-O models are missing.
fn run_trials(dof: Dof) -> Option<Vec<Trial>> {
    let camera = lmo_camera(640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let options = IcpOptions { dof, ..IcpOptions::default() };
    let mut trials = Vec::new();
    for obj_id in OBJECTS {
        let LmoObject { mesh, gaussians, .. } = lmo_object(obj_id, 15_000)?;
        let raycaster = GaussianRaycaster::new(&gaussians, HitRule::default()).unwrap();
        for _ in 0..TRIALS_PER_OBJECT {
            let gt = random_pose(&mut rng, &camera, [0.6, 1.1], 120.0);
            let gbuffer = rasterize(&camera, &[Instance { model: &mesh, cam_from_obj: gt }]);
            let mask: Vec<bool> = gbuffer.instance.iter().map(|i| *i == Some(0)).collect();
            let depth = degrade_depth(&camera, &gbuffer, &DepthNoise::default(), &mut rng);
            let observation = Observation::new(camera, &depth, &mask).unwrap();
            let start = perturb(&mut rng, &gt, 0.030, 0.010, 10f64.to_radians());
            let result = register(&raycaster, &observation, &start, &options).unwrap();
            trials.push(Trial {
                obj_id,
                before: pose_errors(&start, &gt),
                after: pose_errors(&result.cam_from_obj, &gt),
                inlier_fraction: result.inlier_fraction,
                rmse_m: result.rmse_m,
            });
        }
    }
    for t in &trials {
        println!(
            "{dof:?} obj {:2}: t {:5.1} -> {:5.1} mm, R {:5.2} -> {:5.2} deg, inliers {:.2}, rmse {:.2} mm",
            t.obj_id,
            t.before.0 * 1e3,
            t.after.0 * 1e3,
            t.before.1,
            t.after.1,
            t.inlier_fraction,
            t.rmse_m * 1e3
        );
    }
    Some(trials)
}

fn medians(trials: &[Trial]) -> [f64; 4] {
    let pick = |f: fn(&Trial) -> f64| median(&trials.iter().map(f).collect::<Vec<_>>());
    [pick(|t| t.before.0), pick(|t| t.after.0), pick(|t| t.before.1), pick(|t| t.after.1)]
}

#[test]
fn full_dof_corrects_depth_and_does_not_worsen_rotation() {
    let Some(trials) = run_trials(Dof::Full) else { return };
    let [t_before, t_after, r_before, r_after] = medians(&trials);
    println!("Full: median t {:.1} -> {:.1} mm, median R {:.2} -> {:.2} deg", t_before * 1e3, t_after * 1e3, r_before, r_after);
    assert!(t_after < 0.005, "median translation error {:.1} mm", t_after * 1e3);
    assert!(r_after <= r_before, "median rotation error {r_before:.2} -> {r_after:.2} deg");
    let good: Vec<&Trial> = trials.iter().filter(|t| t.after.0 < 0.005).collect();
    assert!(good.iter().all(|t| t.inlier_fraction > 0.7), "a good registration with few inliers");
}

#[test]
fn translation_only_keeps_the_rotation_and_removes_most_of_the_offset() {
    let Some(trials) = run_trials(Dof::Translation) else { return };
    let [t_before, t_after, r_before, r_after] = medians(&trials);
    println!("Translation: median t {:.1} -> {:.1} mm, median R {:.2} -> {:.2} deg", t_before * 1e3, t_after * 1e3, r_before, r_after);
    assert!(trials.iter().all(|t| (t.after.1 - t.before.1).abs() < 1e-9), "translation-only changed a rotation");
    assert!(t_after < 0.5 * t_before, "median translation error {:.1} -> {:.1} mm", t_before * 1e3, t_after * 1e3);
}

/// One synthetic frame of object `obj_id` at a random pose (`random_pose`'s
/// distance range and spread about the image centre), the model's
/// raycaster, and the generator for what the test draws next.
struct SingleFrame {
    camera: lie::Camera,
    raycaster: GaussianRaycaster,
    gt: Se3,
    depth: Vec<f32>,
    mask: Vec<bool>,
    rng: ChaCha8Rng,
}

fn single_frame(obj_id: u32, seed: u64, distance_m: [f64; 2], spread_px: f64) -> Option<SingleFrame> {
    let camera = lmo_camera(640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let LmoObject { mesh, gaussians, .. } = lmo_object(obj_id, 15_000)?;
    let raycaster = GaussianRaycaster::new(&gaussians, HitRule::default()).unwrap();
    let gt: Se3 = random_pose(&mut rng, &camera, distance_m, spread_px);
    let gbuffer = rasterize(&camera, &[Instance { model: &mesh, cam_from_obj: gt }]);
    let mask: Vec<bool> = gbuffer.instance.iter().map(|i| *i == Some(0)).collect();
    let depth = degrade_depth(&camera, &gbuffer, &DepthNoise::default(), &mut rng);
    Some(SingleFrame { camera, raycaster, gt, depth, mask, rng })
}

/// GT itself is a fixed point: starting there, ICP stays within the noise.
#[test]
fn ground_truth_is_kept() {
    let Some(SingleFrame { camera, raycaster, gt, depth, mask, .. }) = single_frame(6, 3, [0.7, 0.8], 50.0) else { return };
    let observation = Observation::new(camera, &depth, &mask).unwrap();
    let result = register(&raycaster, &observation, &gt, &IcpOptions::default()).unwrap();
    let (dt, dr) = pose_errors(&result.cam_from_obj, &gt);
    assert!(dt < 0.002 && dr < 1.0, "moved away from GT by {:.2} mm, {dr:.2} deg", dt * 1e3);
    assert!(result.inlier_fraction > 0.9, "inlier fraction {}", result.inlier_fraction);
    assert!(result.rmse_m < 0.003, "rmse {} m", result.rmse_m);
}

/// One target cloud serves several starts (the pipeline's multi-start ICP)
/// with the same result as building it for each.
#[test]
fn a_prepared_target_registers_like_a_fresh_one() {
    let Some(SingleFrame { camera, raycaster, gt, depth, mask, mut rng }) = single_frame(5, 11, [0.7, 0.9], 60.0) else { return };
    let observation = Observation::new(camera, &depth, &mask).unwrap();
    let options = IcpOptions::default();
    let target = TargetCloud::from_observation(&observation, &options.target, options.min_points).unwrap();
    for _ in 0..2 {
        let start = perturb(&mut rng, &gt, 0.030, 0.010, 10f64.to_radians());
        let fresh = register(&raycaster, &observation, &start, &options).unwrap();
        let prepared = register_to(&raycaster, &observation, &target, &start, &options).unwrap();
        assert_eq!(fresh, prepared);
        assert!(pose_errors(&prepared.cam_from_obj, &gt).0 < pose_errors(&start, &gt).0, "the registration did not move toward GT");
    }
}
