//! The refiner at its defaults brings a real 3DGS (the shipped donut, 45,624
//! Gaussians, ~21 cm across) home from exactly 10° / 10 mm: frames rendered
//! at 640×480 where the object spans 140–220 px, so the 128² crop is
//! downscaled, RGB only and with depth, stages camera and object; every
//! pose must end within 1° and 2 mm (issue #31's acceptance test).
//!
//! Both pass at the defaults (60 iterations with step adaptation, the crop
//! rendered at the frame's resolution and binned, the silhouette term at
//! weight 8; about 2 and 3 minutes on lavapipe). RGB only, pose 1 passes
//! by 0.01 mm. `cargo test --release -p pipeline --test convergence --
//! --nocapture` prints the errors. On lavapipe (2 cores, shared), errors per
//! pose (° / mm), RGB only unless said; "outliers after" is the phase after
//! which the refiner drops the mask's unexplained pixels, "filter"
//! `filter_downscaled`, "binned" the native render binned into the crop
//! (`max_native_render_side`, on by default since 2026-12-24; "not binned"
//! is `GS2POSE_CONVERGENCE_NATIVE_SIDE=0`), "σ" the silhouette weight
//! (`GS2POSE_CONVERGENCE_SILHOUETTE`; 8 by default, 0 before), "plain α" the
//! silhouette term on the rendered alpha itself (tried, not landed) instead
//! of its sharpened `splat::loss::sharpened_alpha`:
//!
//! | settings (30 iterations unless said)       | pose 0      | pose 1      | pose 2      | pose 3      |
//! |--------------------------------------------|-------------|-------------|-------------|-------------|
//! | **defaults** (60, step adaptation, binned, filter, outliers after 1, σ 8) | 0.53 / 1.39 | 0.20 / 1.99 | 0.31 / 0.40 | 0.13 / 0.18 |
//! | **defaults**, RGB-D                        | 0.45 / 0.42 | 0.24 / 0.34 | 0.29 / 0.49 | 0.18 / 0.15 |
//! | defaults, σ 16                             | 0.66 / 1.51 | 0.16 / 1.63 | 0.33 / 0.54 | 0.24 / 1.20 |
//! | defaults, σ 4                              | 0.49 / 0.79 | 0.14 / 0.78 | 0.41 / 0.35 | 0.54 / 2.01 |
//! | defaults, σ 1                              | 0.38 / 0.38 | 0.17 / 0.90 | 0.27 / 2.48 | 0.68 / 3.00 |
//! | defaults, σ 4, plain α                     | 0.52 / 0.83 | 0.20 / 3.09 | 0.47 / 1.59 | 0.48 / 1.41 |
//! | defaults, σ 1, plain α                     | 0.32 / 0.38 | 0.12 / 1.17 | 0.14 / 1.45 | 0.69 / 3.17 |
//! | σ 0 (the defaults at a2b5e54)              | 0.16 / 0.13 | 0.19 / 0.51 | 0.26 / 0.50 | 0.31 / 2.85 |
//! | the same, RGB-D                            | 0.35 / 0.34 | 0.69 / 0.79 | 0.36 / 0.32 | 0.38 / 0.56 |
//! | σ 0, 90 iterations                         | 0.16 / 0.13 | 0.25 / 2.08 | 0.14 / 1.37 | 0.45 / 1.78 |
//! | σ 0, 175 iterations                        | 0.08 / 0.66 | 0.09 / 2.37 | 0.05 / 1.98 | 0.17 / 0.89 |
//! | σ 0, mask where alpha ≥ 0.02 (not 0.5)     | 0.26 / 1.08 | 0.08 / 0.72 | 0.12 / 1.32 | 0.52 / 1.58 |
//! | σ 0, not binned                            | 0.36 / 1.94 | 0.29 / 3.80 | 0.08 / 0.37 | 2.17 / 4.84 |
//! | the same, RGB-D                            | 0.41 / 0.66 | 0.20 / 0.32 | 0.49 / 0.38 | 0.19 / 0.40 |
//! | σ 0, crop ≤ 320 px (not downscaled)        | 0.17 / 0.90 | 0.23 / 0.43 | 0.16 / 0.36 | 1.42 / 2.06 |
//! | filter, outliers after 1 (the defaults before 2026-12-24) | 1.00 / 3.87 | 1.91 / 2.11 | 0.85 / 3.63 | 1.20 / 0.99 |
//! | the same, RGB-D                            | 3.01 / 1.15 | 0.28 / 0.78 | 3.75 / 2.72 | 0.50 / 1.14 |
//! | filter, outliers after 2                   | 1.00 / 3.87 | 1.14 / 1.12 | 0.85 / 3.76 | 1.20 / 0.99 |
//! | filter, no outlier rejection               | 1.00 / 3.87 | 0.99 / 2.37 | 0.85 / 3.76 | 1.20 / 0.99 |
//! | filter, outliers after 0 (before a5b48fc)  | 2.55 / 5.29 | 0.84 / 1.97 | 0.84 / 2.84 | 9.08 / 0.75 |
//! | no filter, outliers after 0                | 2.67 / 8.37 | 4.26 / 3.93 | 1.32 / 5.76 | 7.87 / 7.73 |
//! | no filter, no outlier rejection            | 1.28 / 11.1 | 2.26 / 2.36 | 0.91 / 5.90 | 1.42 / 13.4 |
//! | 175 iterations, no filter, after 0         | 1.28 / 17.5 | 1.41 / 20.5 | 0.78 / 17.5 | 0.65 / 17.2 |
//! | the same, RGB-D                            | 2.10 / 3.13 | 2.28 / 2.03 | 0.72 / 1.58 | 2.18 / 3.72 |
//! | 175 iterations, filter, after 0            | 1.14 / 6.59 | 0.34 / 5.13 | 0.22 / 1.53 | 0.41 / 4.51 |
//! | defaults, crop ≤ 320 px (not downscaled)   | 4.02 / 4.00 | 0.88 / 2.95 | 1.67 / 2.27 | 0.20 / 0.57 |
//! | defaults, step adaptation                  | 1.68 / 1.84 | 2.93 / 1.22 | 0.73 / 1.00 | 0.35 / 1.42 |
//! | 175 iterations, step adaptation            | 0.37 / 4.27 | 0.08 / 4.88 | 0.18 / 1.29 | not run     |
//! | the same, colour L1 on every masked pixel  | 0.38 / 4.02 | 0.11 / 4.53 | 0.16 / 0.67 | 0.09 / 1.99 |
//! | the same, crop ≤ 320 px (not downscaled)   | 0.07 / 0.81 | 0.12 / 0.16 | 0.02 / 0.64 | 0.08 / 0.24 |
//!
//! The silhouette term (σ 8) is what brought pose 3 home at 60 iterations
//! and every pose within 2 mm; σ 4 and 16 were tried beside it and 8 was
//! taken from this table alone. On real frames (the fixed 74-target LM-O
//! sample, RGB only, docs/results/studies.md) it moved R<5° 0.730 → 0.932
//! and the mean error along the camera ray +3.2 → +0.9 mm, once the pixels
//! that other objects may hide were left out of the term (counted, four
//! half-hidden targets were pushed off and ADD(-S) fell 0.986 → 0.932).
//!
//! Before it (σ 0): binning a native render makes render and observation the same function
//! of the pose: three poses end within 0.51 mm at the defaults, where the
//! crop-sized render with the box filter left 1.9–4.8 mm. What is left is
//! pose 3 (the largest, 220 px), still on its way at 60 iterations (0.89 mm
//! at 175; a native 320 px crop is no better at 60, 1.42° / 2.06 mm), and a
//! bias of the binary mask: the observed colour is black outside the mask
//! (alpha < 0.5) while the render's faint edge is not, which at 90 and 175
//! iterations pulls poses 1 and 2 about 1.4–2.4 mm away from the camera; with a
//! mask at alpha ≥ 0.02 every pose passes at 60 iterations (the errors then
//! lean towards the camera). The test keeps the 0.5 mask, the analogue of a
//! segmenter's or BOP's visible-surface mask. Masking the render's colour
//! like the observation's instead (each frame pixel outside the mask black
//! before binning; tried, not landed) is far worse: 0.83° / 3.39, 0.62° /
//! 12.6, 0.35° / 9.77, 1.87° / 10.1 mm, all nearer the camera. What the
//! render shows outside the mask is what stops the object growing. Counting
//! the crop pixels just outside the mask (some of their frame pixels in it)
//! in no term (tried, not landed): 0.16° / 0.12, 0.34° / 2.44, 0.29° / 0.22,
//! 0.61° / 2.64 mm, no better. Leaving the frame pixels within a pixel
//! outside the mask out of both bin averages, render and observation alike
//! (tried, not landed): 0.81° / 2.47, 0.25° / 0.41, 0.32° / 5.32 mm (pose 3
//! not run), nearer the camera. With a binary mask the pixels at its edge
//! carry both the halo's push and the pull that stops growth; only the
//! observed pixels' coverage (a soft mask) would tell them apart. The
//! silhouette term answers it differently: it does not separate the two
//! but adds a pull that holds the render's ½ level on the mask's edge.
//!
//! The rows from "not binned" down are without binning; "defaults" below
//! them are those before 2026-12-24 (30 iterations, fixed rates). The last
//! row (at 8d00b9b) passes: with a native-resolution crop, step adaptation
//! and the reference's 175 iterations, every pose ends within 0.12° and 0.81 mm (0.11–0.80 mm of it along the ray, farther than the
//! truth). At the 128² crop the same schedule leaves 1.3–4.9 mm: what is
//! left there is the downscaled crop's model (each splat widened by the
//! box filter's variance before compositing makes a silhouette that is a
//! little larger than the frame's pixels averaged down), not the loss's
//! L1 mask, which the row above it rules out.
//! Also tried at 30 iterations and found no better: the pose's learning
//! rates decaying to 10 % or 3 % over the schedule (1.6–2.8° / 2.8–3.7 mm,
//! 2.7–4.6° / 3.7–5.9 mm: too short a reach from 10°), and the colour L1
//! on every pixel instead of those rendered opaque (0.4–1.5° / 0.8–3.3 mm).
//! The translations still move by about a millimetre per step at the end:
//! the schedule is too short to settle at the translation rates that bring
//! a coarse start home. At 30 iterations, rendering the crop at the frame's
//! resolution (no downscale, 2–7× the pixels) is no better: the schedule is
//! too short either way. Rates that follow the gradient's sign
//! (`refine::StepAdaptation`) bring every translation under 2 mm at 30
//! iterations but one rotation to 2.9°; at 175 the rotations settle under
//! 0.4° and, at 128², the translations end 1.3–4.9 mm off, about where they
//! end at fixed rates: the downscaled crop's loss has its minimum there
//! (see below the table). `GS2POSE_CONVERGENCE_ITERS=N`,
//! `GS2POSE_CONVERGENCE_ADAPT=1`, `GS2POSE_CONVERGENCE_CROP_SIDE=PX`,
//! `GS2POSE_CONVERGENCE_L1_ALL=1` (the colour L1 on every masked pixel),
//! `GS2POSE_CONVERGENCE_FILTER_DOWNSCALE=0|1` and
//! `GS2POSE_CONVERGENCE_OUTLIERS_AFTER=PHASE|none`,
//! `GS2POSE_CONVERGENCE_NATIVE_SIDE=PX` (`max_native_render_side`),
//! `GS2POSE_CONVERGENCE_MASK_ALPHA=A` (the mask's alpha threshold, 0.5) and
//! `GS2POSE_CONVERGENCE_SILHOUETTE=W` (the silhouette weight) change those
//! settings.

use std::path::PathBuf;

use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use pipeline::{Estimator, GtNoise, Init, InstanceKey, ModelLibrary, ModelUnits, PipelineOptions, Stages, TargetImage};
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
        let mask: Vec<bool> = rendered.alpha.iter().map(|&a| a >= mask_alpha()).collect();
        // The render's depth is alpha-weighted: the surface's is that over alpha.
        let depth_m: Vec<f32> =
            rendered.depth.iter().zip(&rendered.alpha).zip(&mask).map(|((&d, &a), &m)| if m { d / a } else { 0.0 }).collect();
        let image = TargetImage { rgb: &rendered.rgb, depth_m: depth.then_some(depth_m.as_slice()), mask: &mask, occluders: None, camera };
        let start = noise.perturb(&truth, InstanceKey { scene_id: 0, im_id: i as u32, obj_id: 1, instance: 0 });
        let estimate = estimator.estimate(model, &image, Init::Pose(start), options).unwrap();
        let re = estimate.cam_from_obj.rotation.angle_to(&truth.rotation).to_degrees();
        let te = (estimate.cam_from_obj.translation - truth.translation).norm() * 1e3;
        // Positive: farther from the camera than the truth, along its ray.
        let along_ray = (estimate.cam_from_obj.translation - truth.translation).dot(&truth.translation.normalize()) * 1e3;
        let width = mask.chunks(640).map(|row| row.iter().filter(|&&m| m).count()).max().unwrap_or(0);
        let iterations: Vec<u32> = estimate.stages.iter().map(|s| s.iterations).collect();
        eprintln!("pose {i}: {width} px wide; {re:.2}° {te:.2} mm ({along_ray:+.2} mm along the ray), refine {:.1} s, iterations {iterations:?}", estimate.refine_seconds.unwrap_or(0.0));
        errors.push((re, te));
    }
    errors
}

/// The rendered alpha from which a pixel is in the object's mask.
fn mask_alpha() -> f32 {
    std::env::var("GS2POSE_CONVERGENCE_MASK_ALPHA").map_or(0.5, |v| v.parse().unwrap())
}

fn options() -> PipelineOptions {
    let mut options = PipelineOptions { stages: "camera,object".parse::<Stages>().unwrap(), ..PipelineOptions::default() };
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_ITERS") {
        options = options.with_refine_iterations(v.parse().unwrap());
    }
    if std::env::var("GS2POSE_CONVERGENCE_ADAPT").is_ok_and(|v| v == "1") {
        options.refine.step_adaptation = Some(refine::StepAdaptation::default());
    }
    if std::env::var("GS2POSE_CONVERGENCE_L1_ALL").is_ok_and(|v| v == "1") {
        options.refine.loss.min_rendered_alpha = None;
    }
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_CROP_SIDE") {
        options.refine.max_crop_side = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_FILTER_DOWNSCALE") {
        options.refine.filter_downscaled = v == "1";
    }
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_NATIVE_SIDE") {
        options.refine.max_native_render_side = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_SILHOUETTE") {
        options.refine.loss.silhouette_weight = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("GS2POSE_CONVERGENCE_OUTLIERS_AFTER") {
        options.refine.outliers = match v.as_str() {
            "none" => None,
            phase => Some(refine::OutlierRejection { after_phase: phase.parse().unwrap(), ..Default::default() }),
        };
    }
    options
}

/// Every pose within 1° and 2 mm of its truth.
fn assert_converges(depth: bool) {
    let errors = run(depth, &options());
    assert!(errors.iter().all(|&(re, te)| re < 1.0 && te < 2.0), "{errors:.2?}");
}

#[test]
fn rgb_only_from_ten_degrees_and_ten_millimetres() {
    assert_converges(false);
}

#[test]
fn with_depth_from_ten_degrees_and_ten_millimetres() {
    assert_converges(true);
}
