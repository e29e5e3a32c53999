//! Bad input is refused with a typed error, before any GPU work; and the
//! best-pose guard holds under an absurd learning rate.

mod common;

use common::*;
use lie::{Se3, So3, Vector3};
use refine::{ObservedFrame, RefineError, RefineOptions};
use render::GpuModel;
use splat::GaussianModel;

fn truth() -> Se3 {
    pose([2.0, 0.4, -0.3], [0.0, 0.0, 0.8])
}

#[test]
fn refuses_bad_input() {
    let Some(ape) = load_mesh(1) else { return };
    let mut gpu = gpu();
    let host = model_from_mesh(&ape, 500, 1.0, 1);
    let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
    let camera = camera();
    let target = render_target(&mut gpu, &model, &truth(), &camera);
    let observed =
        ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders: None, camera };
    let options = RefineOptions::default();
    let Gpu { ctx, refiner, .. } = &mut *gpu;
    let mut run =
        |observed: &ObservedFrame, model: &GpuModel, host: &GaussianModel, init: Se3, options: &RefineOptions| {
            refiner.refine(ctx, observed, model, host, init, options).map(|_| ()).unwrap_err()
        };

    let mut nan = truth();
    nan.translation.x = f64::NAN;
    assert!(matches!(run(&observed, &model, &host, nan, &options), RefineError::NonFiniteInit));

    let no_mask = vec![false; target.mask.len()];
    let blind = ObservedFrame { mask: &no_mask, ..observed };
    assert!(matches!(run(&blind, &model, &host, truth(), &options), RefineError::EmptyMask));

    // The mask is elsewhere: nothing of it inside the crop.
    let corner: Vec<bool> = (0..target.mask.len()).map(|i| i == 0).collect();
    let elsewhere = ObservedFrame { mask: &corner, ..observed };
    assert!(matches!(run(&elsewhere, &model, &host, truth(), &options), RefineError::EmptyMask));

    let aside = Se3::new(So3::identity(), Vector3::new(3.0, 0.0, 0.8));
    assert!(matches!(run(&observed, &model, &host, aside, &options), RefineError::CropOutsideImage { .. }));

    let behind = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, -0.5));
    assert!(matches!(run(&observed, &model, &host, behind, &options), RefineError::BehindCamera { .. }));

    let empty = GaussianModel::default();
    assert!(matches!(run(&observed, &model, &empty, truth(), &options), RefineError::EmptyModel));

    let other = model_from_mesh(&ape, 400, 1.0, 1);
    assert!(matches!(run(&observed, &model, &other, truth(), &options), RefineError::ModelMismatch { .. }));

    let short = &target.rgb[1..];
    let cut = ObservedFrame { rgb: short, ..observed };
    assert!(matches!(run(&cut, &model, &host, truth(), &options), RefineError::SizeMismatch { field: "rgb", .. }));

    let mut bad_lr = RefineOptions::default();
    bad_lr.phases[1].lr_rotation = f64::NAN;
    assert!(matches!(run(&observed, &model, &host, truth(), &bad_lr), RefineError::InvalidOption { .. }));

    let mut nan_rgb = target.rgb.clone();
    let centre = nan_rgb.len() / 2 + 320;
    nan_rgb[centre] = [f32::NAN; 3];
    let poisoned = ObservedFrame { rgb: &nan_rgb, ..observed };
    assert!(matches!(run(&poisoned, &model, &host, truth(), &options), RefineError::Loss(_)));
}

#[test]
fn an_absurd_learning_rate_never_returns_a_worse_pose() {
    let Some(ape) = load_mesh(1) else { return };
    let mut gpu = gpu();
    let host = model_from_mesh(&ape, 1000, 1.0, 2);
    let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
    let camera = camera();
    let target = render_target(&mut gpu, &model, &truth(), &camera);
    // RGB only: no depth loss (and the path without depth runs).
    let observed = ObservedFrame { rgb: &target.rgb, depth: None, mask: &target.mask, occluders: None, camera };
    let mut options = short_options(12, 64);
    for phase in &mut options.phases {
        phase.lr_rotation = 3.0;
        phase.lr_translation = 0.3;
    }
    let init =
        perturb(&mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(5), &truth(), 3.0, 0.005, true);
    let Gpu { ctx, refiner, .. } = &mut *gpu;
    let result = refiner.refine(ctx, &observed, &model, &host, init, &options).unwrap();
    let start = result.history[0].loss;
    let worst = result.history.iter().map(|h| h.loss).fold(f64::MIN, f64::max);
    eprintln!("start loss {start:.4}, worst {worst:.4}, returned {:.4}", result.loss);
    assert!(worst > 2.0 * start, "the run did not diverge (worst {worst}, start {start}): the test tests nothing");
    assert!(result.loss <= start, "returned loss {} above the start's {start}", result.loss);
}
