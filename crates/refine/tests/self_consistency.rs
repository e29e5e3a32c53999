//! The refiner recovers a pose from an image the GPU renderer made of the
//! same model: the only error left is the optimiser's.

mod common;

use common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use refine::ObservedFrame;
use render::GpuModel;
use std::path::PathBuf;

#[test]
fn recovers_a_perturbed_pose_of_a_rendered_model() {
    let mut gpu = gpu();
    let Some(RenderedApe { host, model, truth, target }) = rendered_ape(&mut gpu) else { return };
    let camera = camera();
    let observed =
        ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders: None, camera };
    let options = refine::RefineOptions { trace_iterations: vec![0, 20, 50], ..short_options(100, 96) };
    let init = perturb(&mut ChaCha8Rng::seed_from_u64(3), &truth, 7.0, 0.02 * 0.8, false);
    let Gpu { ctx, refiner, .. } = &mut *gpu;
    let result = refiner.refine(ctx, &observed, &model, &host, init, &options).unwrap();
    let (r0, t0) = pose_error(&init, &truth);
    let (r, t) = pose_error(&result.cam_from_obj, &truth);
    eprintln!(
        "start {r0:.2}° {:.1} mm → {r:.3}° {:.2} mm, loss {:.4} → {:.4}, {} iterations in {:?}, crop {}x{}",
        t0 * 1e3,
        t * 1e3,
        result.history[0].loss,
        result.loss,
        result.history.len(),
        result.elapsed,
        result.crop.camera.width,
        result.crop.camera.height
    );
    let path = std::env::temp_dir().join("refine_self_consistency.png");
    result.trace_png(&path).unwrap();
    eprintln!("trace: {}", path.display());
    assert!(r < 1.0, "rotation error {r}°");
    assert!(t < 2e-3, "translation error {} mm", t * 1e3);
}

/// The ape refined from 7° / 16 mm (RGB-D, a 96 px crop of a larger window)
/// at fixed rates and with the rates following the gradient's sign:
/// (rotation error °, translation error m) of each.
fn fixed_and_adapted(max_native_render_side: u32) -> Option<[(f64, f64); 2]> {
    let mut gpu = gpu();
    let RenderedApe { host, model, truth, target } = rendered_ape(&mut gpu)?;
    let camera = camera();
    let observed =
        ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders: None, camera };
    let init = perturb(&mut ChaCha8Rng::seed_from_u64(3), &truth, 7.0, 0.02 * 0.8, false);
    let Gpu { ctx, refiner, .. } = &mut *gpu;
    let errors = [None, Some(refine::StepAdaptation::default())].map(|step_adaptation| {
        let options = refine::RefineOptions { step_adaptation, max_native_render_side, ..short_options(100, 96) };
        let result = refiner.refine(ctx, &observed, &model, &host, init, &options).unwrap();
        pose_error(&result.cam_from_obj, &truth)
    });
    let [(r_fixed, t_fixed), (r, t)] = errors;
    eprintln!("fixed {r_fixed:.3}° {:.2} mm, adapted {r:.3}° {:.2} mm", t_fixed * 1e3, t * 1e3);
    Some(errors)
}

/// With the crop rendered at its size through the box filter, the adapted
/// rates end nearer the truth than the fixed ones (measured: 0.19° /
/// 0.13 mm against 0.37° / 0.19 mm; the fixed rates' end moves with the
/// renderer's rounding: 0.72° at 79ac9aa).
#[test]
fn adapted_steps_end_nearer_than_fixed_rates_on_a_filtered_crop() {
    let Some([(r_fixed, t_fixed), (r, t)]) = fixed_and_adapted(0) else { return };
    assert!(r < 0.75 * r_fixed && t < 2e-3, "adapted {r}° {t} m against fixed {r_fixed}° {t_fixed} m");
}

/// With the window rendered natively and binned (the default), both
/// schedules end within 0.6° / 1 mm and the adapted rates lose their lead
/// (measured at da40d1a: fixed 0.46° / 0.35 mm, adapted 0.42° / 0.66 mm).
#[test]
fn on_a_binned_crop_fixed_and_adapted_rates_both_end_near_the_truth() {
    let Some(errors) = fixed_and_adapted(refine::MAX_NATIVE_RENDER_SIDE) else { return };
    assert!(errors.iter().all(|&(r, t)| r < 0.6 && t < 1e-3), "{errors:?}");
}

/// RGB only, from the truth, with the crop 2–4× smaller than its window of
/// the frame: the shipped ape model (many splats smaller than a render
/// pixel) stays at the truth when the render is made at the frame's
/// resolution and binned as the observation is (the default), stays nearer
/// it when the crop-sized render stands for the frame's pixels averaged
/// down (`filter_downscaled` without the native render), and drifts away
/// from the camera when it is rendered as if its pixels were native. The
/// error is ADD (mean displacement of the model's Gaussian centres), since
/// the plain run's error goes into rotation as well as translation.
/// Measured with the ape shipped at ff374d1 (30 iterations, lavapipe): at
/// 3.6× binned 0.00° / 0.00 mm (no step beat the truth's loss), filtered
/// 2.46° / 6.5 mm (ADD 6.8 mm), plain 23.9° / 8.4 mm (ADD 16.1 mm); at 2.4×
/// binned 0.00 mm, filtered 1.41° / 5.1 mm (ADD 5.1 mm), plain 4.80° /
/// 17.8 mm (ADD 18.6 mm).
#[test]
fn a_downscaled_crop_keeps_the_true_pose() {
    let mut gpu = gpu();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/lmo/obj_000001.ply");
    let host = splat::GaussianModel::load_ply(&shipped).unwrap().rescaled(1e-3);
    let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
    let camera = camera();
    let truth = pose([2.0, 0.4, -0.3], [0.02, -0.01, 0.8]);
    let target = render_target(&mut gpu, &model, &truth, &camera);
    let observed = ObservedFrame { rgb: &target.rgb, depth: None, mask: &target.mask, occluders: None, camera };
    let add = |estimate: &lie::Se3| {
        let moved = |p: &[f32; 3]| {
            let p = lie::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            (estimate.transform(&p) - truth.transform(&p)).norm()
        };
        host.means.iter().map(moved).sum::<f64>() / host.means.len() as f64
    };
    for max_crop_side in [32, 48] {
        let mut drift = |filter_downscaled: bool, max_native_render_side: u32| {
            let mut options =
                refine::RefineOptions { filter_downscaled, max_native_render_side, ..short_options(30, max_crop_side) };
            // The pipeline's translation rates (`pipeline::TRANSLATION_LR_SCALE`).
            options.phases.iter_mut().for_each(|phase| phase.lr_translation *= 0.1);
            let Gpu { ctx, refiner, .. } = &mut *gpu;
            let result = refiner.refine(ctx, &observed, &model, &host, truth, &options).unwrap();
            let (r, t) = pose_error(&result.cam_from_obj, &truth);
            let away = (result.cam_from_obj.translation - truth.translation).dot(&truth.translation.normalize());
            (r, t, away, result.crop.pixel_scale(), add(&result.cam_from_obj))
        };
        let (binned, filtered, plain) = (drift(true, u32::MAX), drift(true, 0), drift(false, 0));
        let show = |d: &(f64, f64, f64, [f64; 2], f64)| {
            format!("{:.2}° {:.2} mm ({:+.2} mm away, ADD {:.2} mm)", d.0, d.1 * 1e3, d.2 * 1e3, d.4 * 1e3)
        };
        eprintln!(
            "crop {max_crop_side}, pixel scale {:.2?}: binned {}, filtered {}, plain {}",
            filtered.3,
            show(&binned),
            show(&filtered),
            show(&plain)
        );
        assert!(filtered.3[0] > 1.5, "the crop should be downscaled");
        assert!(filtered.4 < 0.5 * plain.4 && plain.2 > 0.0, "filtered {filtered:?}, plain {plain:?}");
        assert!(binned.4 < 0.5 * filtered.4, "binned {binned:?}, filtered {filtered:?}");
    }
}
