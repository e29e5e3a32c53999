//! GS-light under a changed light: the model's colours were baked under one
//! light, the frames are drawn (by `synth`, from the mesh) under another,
//! coloured and from the other side. Refining with the SH learning through
//! the object phases must end closer to the truth than the same refinement
//! with the SH frozen.

mod common;

use common::*;
use lie::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use refine::{LightSchedule, ObservedFrame, RefineOptions, Stages};
use render::GpuModel;

#[test]
fn gs_light_lowers_the_error_under_a_changed_light() {
    let mut gpu = gpu();
    let camera = camera();
    let built_under = synth::Light::default();
    let changed = synth::Light {
        direction_cam: Vector3::new(0.7, -0.2, -0.68).normalize(),
        color: [1.0, 0.8, 0.6],
        ..synth::Light::default()
    };
    let mut options = short_options(32, 64).with_light_schedule(LightSchedule::ObjectPhases);
    // The pipeline's scaling of the reference's translation rates (metres
    // per step), without which translations run off.
    for phase in &mut options.phases {
        phase.lr_translation *= 0.1;
    }
    let frozen = RefineOptions { stages: Stages { light: false, ..Stages::default() }, ..options.clone() };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut lit_sum, mut frozen_sum, mut lower_loss) = ([0.0; 2], [0.0; 2], 0);
    let mut scenes = 0;
    for obj_id in [1, 5, 8] {
        let Some(mesh) = load_mesh(obj_id) else { return };
        for k in 0..3 {
            let k = f64::from(k);
            let truth = pose([2.0 + 0.7 * k, 0.4 - 0.3 * k, -0.3], [0.02, -0.01, 0.8]);
            let host = lit_model_from_mesh(&mesh, 3000, 13, &built_under, &truth);
            let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
            let target = synth_target(&mesh, &truth, &camera, &changed);
            let observed = ObservedFrame {
                rgb: &target.rgb,
                depth: Some(&target.depth),
                mask: &target.mask,
                occluders: None,
                camera,
            };
            let init = perturb(&mut rng, &truth, 5.0, 0.005, true);
            let Gpu { ctx, refiner, .. } = &mut *gpu;
            let lit = refiner.refine(ctx, &observed, &model, &host, init, &options).unwrap();
            let plain = refiner.refine(ctx, &observed, &model, &host, init, &frozen).unwrap();
            assert_eq!(lit.stages_run.last(), Some(&refine::StageKind::Light));
            assert!(!plain.stages_run.contains(&refine::StageKind::Light));
            let (r_lit, t_lit) = pose_error(&lit.cam_from_obj, &truth);
            let (r_plain, t_plain) = pose_error(&plain.cam_from_obj, &truth);
            eprintln!(
                "obj {obj_id} pose {k}: GS-light {r_lit:.2}° {:.1} mm (loss {:.4}), frozen {r_plain:.2}° {:.1} mm (loss {:.4})",
                t_lit * 1e3,
                lit.loss,
                t_plain * 1e3,
                plain.loss
            );
            lit_sum[0] += r_lit;
            lit_sum[1] += t_lit;
            frozen_sum[0] += r_plain;
            frozen_sum[1] += t_plain;
            lower_loss += usize::from(lit.loss < plain.loss);
            scenes += 1;
        }
    }
    let mean = |sum: [f64; 2]| [sum[0] / f64::from(scenes), sum[1] * 1e3 / f64::from(scenes)];
    let (lit, plain) = (mean(lit_sum), mean(frozen_sum));
    eprintln!("mean: GS-light {:.2}° {:.2} mm, frozen {:.2}° {:.2} mm", lit[0], lit[1], plain[0], plain[1]);
    // Measured on lavapipe: 3.20° / 6.5 mm against 6.12° / 8.9 mm.
    assert!(lit[0] < 0.75 * plain[0], "mean rotation error {:.2}° with GS-light, {:.2}° without", lit[0], plain[0]);
    assert!(lit[1] < plain[1], "mean translation error {:.2} mm with GS-light, {:.2} mm without", lit[1], plain[1]);
    assert!(lower_loss >= 6, "GS-light's loss below the frozen one's in only {lower_loss} of {scenes} scenes");
}

/// Runs of two objects that take turns on one refiner, paused inside their
/// GS-light phases, end where each ends refined alone: each keeps its own
/// optimisers, mask and learned colours while the other runs.
#[test]
fn runs_taking_turns_end_where_each_ends_alone() {
    let mut gpu = gpu();
    let camera = camera();
    let light = synth::Light::default();
    let mut options = short_options(24, 64).with_light_schedule(LightSchedule::ObjectPhases);
    for phase in &mut options.phases {
        phase.lr_translation *= 0.1;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut scenes = Vec::new();
    for (obj_id, gaussians) in [(1, 3000), (5, 2500)] {
        let Some(mesh) = load_mesh(obj_id) else { return };
        let truth = pose([2.4, 0.2, -0.3], [0.01, -0.02, 0.75]);
        let host = lit_model_from_mesh(&mesh, gaussians, obj_id.into(), &light, &truth);
        let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
        let target = synth_target(&mesh, &truth, &camera, &light);
        let init = perturb(&mut rng, &truth, 6.0, 0.006, true);
        scenes.push((host, model, target, init));
    }
    fn observed(target: &Target, camera: lie::Camera) -> ObservedFrame<'_> {
        ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders: None, camera }
    }
    let Gpu { ctx, refiner, .. } = &mut *gpu;
    let alone: Vec<_> =
        scenes.iter().map(|(host, model, target, init)| refiner.refine(ctx, &observed(target, camera), model, host, *init, &options).unwrap()).collect();
    let mut runs: Vec<_> =
        scenes.iter().map(|(host, model, target, init)| refiner.start(ctx, &observed(target, camera), model, host, *init, &options).unwrap()).collect();
    // The object phases (and GS-light) begin at iteration 7.
    for until in [4, 9, 13, 20] {
        for run in &mut runs {
            refiner.advance(ctx, run, until).unwrap();
            assert!(run.iterations() <= until);
        }
    }
    for (run, alone) in runs.into_iter().zip(&alone) {
        let turns = refiner.finish(ctx, run).unwrap();
        assert_eq!(turns.stages_run, alone.stages_run);
        assert_eq!(turns.stages_run.last(), Some(&refine::StageKind::Light));
        assert_eq!(turns.history.len(), alone.history.len());
        let (degrees, metres) = pose_error(&turns.cam_from_obj, &alone.cam_from_obj);
        // Only the float atomics' rounding tells them apart.
        assert!(degrees < 0.01 && metres < 1e-5, "{degrees}° {} mm apart", metres * 1e3);
        assert!((turns.loss - alone.loss).abs() < 1e-3 * alone.loss, "loss {} in turns, {} alone", turns.loss, alone.loss);
    }
}
