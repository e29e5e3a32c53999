//! The refiner at its defaults brings a real 3DGS (the shipped donut, 45,624
//! Gaussians, ~21 cm across) home from exactly 10° / 10 mm: frames rendered
//! at 640×480 where the object spans 140–220 px, so the 128² crop is
//! downscaled, RGB only and with depth, stages camera and object; every
//! pose must end within 1° and 2 mm (issue #31's acceptance test).
//!
//! It fails today, so it is ignored: run it with `cargo test --release -p
//! pipeline --test convergence -- --ignored --nocapture`. On lavapipe
//! (2 cores, shared), errors per pose (° / mm):
//!
//! | settings                                  | pose 0     | pose 1     | pose 2     | pose 3     |
//! |-------------------------------------------|------------|------------|------------|------------|
//! | defaults (30 iterations), RGB             | 2.67 / 8.37 | 4.26 / 3.93 | 1.32 / 5.76 | 7.87 / 7.73 |
//! | defaults, `filter_downscaled`, RGB        | 2.55 / 5.29 | 0.84 / 1.97 | 0.84 / 2.84 | 9.08 / 0.75 |
//! | 175 iterations, RGB                       | 1.28 / 17.5 | 1.41 / 20.5 | 0.78 / 17.5 | 0.65 / 17.2 |
//! | 175 iterations, RGB-D                     | 2.10 / 3.13 | 2.28 / 2.03 | 0.72 / 1.58 | 2.18 / 3.72 |
//! | 175 iterations, `filter_downscaled`, RGB  | 1.14 / 6.59 | 0.34 / 5.13 | 0.22 / 1.53 | 0.41 / 4.51 |
//!
//! `GS2POSE_CONVERGENCE_ITERS=N` and `GS2POSE_CONVERGENCE_FILTER_DOWNSCALE=1`
//! change those two settings for such studies.

use std::path::PathBuf;

use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use pipeline::{Estimator, GtNoise, InstanceKey, ModelLibrary, ModelUnits, PipelineOptions, Stages, TargetImage};
use splat::RenderSettings;

fn case_poses() -> Vec<Se3> {
    [
        ([0.3, -0.5, 0.2], [0.02, -0.01, 0.62]),
        ([1.9, 0.4, -0.3], [-0.05, 0.03, 0.70]),
        ([-0.8, 1.2, 0.9], [0.04, 0.02, 0.78]),
        ([2.6, -1.0, 0.4], [-0.02, -0.04, 0.58]),
    ]
    .into_iter()
    .map(|(w, t)| Se3::new(So3::exp(&Vector3::from(w)), Vector3::from(t)))
    .collect()
}

fn run(depth: bool, options: &PipelineOptions) -> Vec<(f64, f64)> {
    let dir = tempfile::tempdir().unwrap();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/donut_sh0.ply");
    std::fs::copy(shipped, dir.path().join("obj_000001.ply")).unwrap();
    let mut estimator = Estimator::new(render::GpuContext::new().unwrap());
    let mut models = ModelLibrary::new(dir.path(), ModelUnits::Metres);
    let model = models.get(estimator.ctx(), 1).unwrap();
    let camera = Camera::new(Intrinsics::new(572.4114, 573.57043, 325.2611, 242.04899).unwrap(), 640, 480);
    let noise = GtNoise { rotation_deg: 10.0, translation_mm: 10.0, seed: 0 };
    let mut errors = Vec::new();
    for (i, truth) in case_poses().into_iter().enumerate() {
        let (ctx, renderer) = estimator.gpu();
        let rendered = renderer.render(ctx, &model.gpu, &truth, &camera, &RenderSettings::default()).unwrap().read(ctx).unwrap();
        let mask: Vec<bool> = rendered.alpha.iter().map(|&a| a >= 0.5).collect();
        // The render's depth is alpha-weighted: the surface's is that over alpha.
        let depth_m: Vec<f32> =
            rendered.depth.iter().zip(&rendered.alpha).zip(&mask).map(|((&d, &a), &m)| if m { d / a } else { 0.0 }).collect();
        let image = TargetImage { rgb: &rendered.rgb, depth_m: depth.then_some(depth_m.as_slice()), mask: &mask, occluders: None, camera };
        let start = noise.perturb(&truth, InstanceKey { scene_id: 0, im_id: i as u32, obj_id: 1, instance: 0 });
        let estimate = estimator.estimate_from_starts(model, &image, &[start], options).unwrap();
        let re = estimate.cam_from_obj.rotation.angle_to(&truth.rotation).to_degrees();
        let te = (estimate.cam_from_obj.translation - truth.translation).norm() * 1e3;
        let width = mask.chunks(640).map(|row| row.iter().filter(|&&m| m).count()).max().unwrap_or(0);
        eprintln!("pose {i}: {width} px wide; {re:.2}° {te:.2} mm, refine {:.1} s", estimate.refine_seconds.unwrap_or(0.0));
        errors.push((re, te));
    }
    errors
}

fn options() -> PipelineOptions {
    let mut options = PipelineOptions { stages: "camera,object".parse::<Stages>().unwrap(), ..PipelineOptions::default() };
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_ITERS") {
        options = options.with_refine_iterations(v.parse().unwrap());
    }
    if std::env::var("GS2POSE_CONVERGENCE_FILTER_DOWNSCALE").is_ok() {
        options.refine.filter_downscaled = true;
    }
    options
}

/// Every pose within 1° and 2 mm of its truth.
fn assert_converges(depth: bool) {
    let errors = run(depth, &options());
    assert!(errors.iter().all(|&(re, te)| re < 1.0 && te < 2.0), "{errors:.2?}");
}

#[test]
#[ignore = "fails at today's defaults (#31): 17–20 mm RGB-only, 2–4 mm with depth; 14 min on lavapipe"]
fn rgb_only_from_ten_degrees_and_ten_millimetres() {
    assert_converges(false);
}

#[test]
#[ignore = "fails at today's defaults (#31): 17–20 mm RGB-only, 2–4 mm with depth; 14 min on lavapipe"]
fn with_depth_from_ten_degrees_and_ten_millimetres() {
    assert_converges(true);
}
