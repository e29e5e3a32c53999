//! Synthetic RGB-D of an LM-O mesh (drawn and shaded by `synth`, not by the
//! splatting renderer), refined with a 3DGS model sampled from the same mesh
//! from GT + noise (10°, 10 mm lateral).

mod common;

use common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use refine::ObservedFrame;
use render::GpuModel;

#[test]
fn refines_synthetic_rgbd_from_ten_degrees_and_a_centimetre() {
    let Some(mesh) = load_mesh(1) else { return };
    let mut gpu = gpu();
    let camera = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let options = short_options(50, 64);
    let light = synth::Light::default();
    let poses = [
        pose([2.0, 0.4, -0.3], [0.02, -0.01, 0.8]),
        pose([1.2, -1.0, 0.5], [-0.03, 0.02, 0.75]),
        pose([-1.5, 0.2, 1.1], [0.0, 0.03, 0.85]),
        pose([0.3, 2.4, -0.8], [0.04, 0.0, 0.7]),
    ];
    let mut successes = 0;
    let (mut rotation_before, mut rotation_after) = (0.0, 0.0);
    let (mut translation_before, mut translation_after) = (0.0, 0.0);
    for (trial, truth) in poses.iter().enumerate() {
        // The model's colours carry the diffuse shading of this view (no
        // highlight, no shadow): what a reconstruction from nearby views bakes in.
        let host = lit_model_from_mesh(&mesh, 1500, 11, &light, truth);
        let model = GpuModel::upload(&gpu.ctx, &host).unwrap();
        let target = synth_target(&mesh, truth, &camera, &light);
        let observed =
            ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders: None, camera };
        let init = perturb(&mut rng, truth, 10.0, 0.01, true);
        let Gpu { ctx, refiner, .. } = &mut *gpu;
        let result = refiner.refine(ctx, &observed, &model, &host, init, &options).unwrap();
        let (r0, t0) = pose_error(&init, truth);
        let (r, t) = pose_error(&result.cam_from_obj, truth);
        let ok = r < 5.0 && t < 0.01;
        rotation_before += r0 / poses.len() as f64;
        rotation_after += r / poses.len() as f64;
        translation_before += t0 / poses.len() as f64;
        translation_after += t / poses.len() as f64;
        assert!(t < 1.5 * t0, "trial {trial}: translation error {:.1} → {:.1} mm: the refinement ran away", t0 * 1e3, t * 1e3);
        successes += usize::from(ok);
        eprintln!(
            "trial {trial}: {r0:.1}° {:.1} mm → {r:.2}° {:.2} mm ({}), loss {:.4} → {:.4}, {} px rejected, {:?}",
            t0 * 1e3,
            t * 1e3,
            if ok { "ok" } else { "miss" },
            result.history[0].loss,
            result.loss,
            result.rejected_pixels,
            result.elapsed
        );
    }
    let fraction = successes as f64 / poses.len() as f64;
    eprintln!("R < 5° and t < 1 cm: {successes}/{} = {fraction:.2}", poses.len());
    eprintln!("mean rotation error {rotation_before:.2}° → {rotation_after:.2}°");
    // Measured with this schedule (50 iterations, 64 px, lavapipe): 1 of 4
    // within 5° and 1 cm, mean rotation error 10° → 6.2° (−38 %), mean
    // translation error 10 → 5.1 mm (−49 %; one trial ends at 10.2 mm).
    // The bar is that the refinement helps both, with margin.
    assert!(
        rotation_after < 0.85 * rotation_before,
        "mean rotation error {rotation_before:.2}° → {rotation_after:.2}°: not improved by 15 %"
    );
    assert!(
        translation_after < 0.7 * translation_before,
        "mean translation error {:.1} → {:.1} mm: not improved by 30 %",
        translation_before * 1e3,
        translation_after * 1e3
    );
}
