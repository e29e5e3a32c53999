//! The refiner recovers a pose from an image the GPU renderer made of the
//! same model: the only error left is the optimiser's.

mod common;

use common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use refine::ObservedFrame;
use render::GpuModel;

#[test]
fn recovers_a_perturbed_pose_of_a_rendered_model() {
    let mut gpu = gpu();
    let host = model_from_mesh(&load_mesh(1), 2000, 1.0, 7);
    let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
    let camera = camera();
    let truth = pose([2.0, 0.4, -0.3], [0.02, -0.01, 0.8]);
    let target = render_target(&mut gpu, &model, &truth, &camera);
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
