//! The template bank of a real reconstruction (the shipped LM-O ape) finds
//! the rotation of renders of that model at random poses, as the coarse
//! stage meets them: a full 640×480 frame, the object off the optical axis,
//! at LM-O's distances.

use std::path::PathBuf;

use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use pipeline::{Estimator, ModelLibrary, ModelUnits, TemplateInit};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use splat::RenderSettings;

fn shipped_models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/lmo")
}

/// A uniformly random rotation (a normalised Gaussian quaternion).
fn random_rotation(rng: &mut ChaCha8Rng) -> So3 {
    loop {
        let q: [f64; 4] = std::array::from_fn(|_| rng.random::<f64>() * 2.0 - 1.0);
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (0.1..=1.0).contains(&n) {
            return So3::from_quaternion(q[0] / n, q[1] / n, q[2] / n, q[3] / n).unwrap();
        }
    }
}

#[test]
fn a_bank_of_the_model_retrieves_the_rotation_of_random_views_of_it() {
    // The bank is cached beside the model: work on a copy, so that the
    // shipped bank is used when it was made from this model and these
    // options, and a new one never lands in assets/.
    let dir = tempfile::tempdir().unwrap();
    for name in ["obj_000001.ply", "obj_000001.templates"] {
        let from = shipped_models().join(name);
        if from.is_file() {
            std::fs::copy(&from, dir.path().join(name)).unwrap();
        }
    }
    let mut estimator = Estimator::new(render::GpuContext::new().unwrap());
    let mut models = ModelLibrary::new(dir.path(), ModelUnits::Millimetres);
    let model = models.get(estimator.ctx(), 1).unwrap();
    let mut templates = TemplateInit::default();
    let camera = Camera::new(Intrinsics::new(572.4114, 573.57043, 325.2611, 242.04899).unwrap(), 640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut errors = Vec::new();
    for _ in 0..30 {
        let z = rng.random_range(0.6..1.1);
        let truth = Se3::new(random_rotation(&mut rng), Vector3::new(rng.random_range(-0.2..0.2) * z, rng.random_range(-0.15..0.15) * z, z));
        let (ctx, renderer) = estimator.gpu();
        let rendered = renderer.render(ctx, &model.gpu, &truth, &camera, &RenderSettings::default()).unwrap().read(ctx).unwrap();
        let mask: Vec<bool> = rendered.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb: Vec<[f32; 3]> = rendered.rgb.iter().zip(&rendered.alpha).map(|(c, &a)| c.map(|v| v / a.max(1e-3))).collect();
        let found = templates.hypotheses(ctx, renderer, model, &camera, &rgb, &mask, None, &mut |_| {}).unwrap();
        let best = &found[0].cam_from_obj;
        let re = best.rotation.angle_to(&truth.rotation).to_degrees();
        let te = (best.translation - truth.translation).norm();
        errors.push((re, te * 1e3));
    }
    let within = errors.iter().filter(|(re, _)| *re < 10.0).count();
    eprintln!("rotation / translation errors (°, mm): {errors:.1?}");
    assert!(within * 10 >= errors.len() * 9, "{within} of {} within 10°: {errors:.1?}", errors.len());
    // The box gives the depth to a few per cent: a pose the align stage can start from.
    let mut te: Vec<f64> = errors.iter().map(|e| e.1).collect();
    te.sort_by(f64::total_cmp);
    assert!(te[te.len() / 2] < 40.0, "median translation error {:.1} mm", te[te.len() / 2]);
}
