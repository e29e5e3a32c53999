//! VSD and AR_BOP19 end to end on a small synthetic BOP dataset with depth,
//! made by the `synth` crate from LM-O's models.

mod common;

use bop::{Dataset, ResultRow};
use eval::{evaluate, EvalOptions, Metric, Report};
use lie::{Se3, Vector3};
use synth::{generate, lmo_camera, DepthNoise, SynthConfig};

const OBJECTS: [u32; 2] = [1, 9];

/// Two frames of the ape and the duck at 320x240 with exact depth, and the
/// evaluation models copied from LM-O; `None` (the test skips) where LM-O
/// is missing.
#[track_caller]
fn synthetic_dataset(root: &std::path::Path) -> Option<Dataset> {
    let lmo = common::lmo_root()?;
    let config = SynthConfig {
        objects: OBJECTS.to_vec(),
        frames_per_scene: 2,
        camera: lmo_camera(320, 240),
        clutter_per_frame: 0,
        depth_noise: DepthNoise::none(),
        rgb_noise: 0.0,
        ..SynthConfig::new(lmo.join("models"), root)
    };
    generate(&config, |_, _| {}).expect("synthetic dataset");
    std::fs::create_dir_all(root.join("models_eval")).unwrap();
    for obj_id in OBJECTS {
        let name = format!("obj_{obj_id:06}.ply");
        std::fs::copy(
            lmo.join("models_eval").join(&name),
            root.join("models_eval").join(&name),
        )
        .unwrap();
    }
    Some(Dataset::open(root).unwrap())
}

/// The ground truth moved by `shift` times each object's diameter.
fn evaluate_shifted(dataset: &Dataset, shift: Vector3<f64>) -> Report {
    let split = dataset.split("test").unwrap();
    let targets = dataset.targets_bop19().unwrap();
    let info = dataset.models_info().unwrap();
    let mut results = Vec::new();
    for scene in split.scenes() {
        let scene = scene.unwrap();
        for frame in scene.frames() {
            for gt in &frame.gt {
                let shift = shift * info[&gt.obj_id].diameter_m;
                results.push(ResultRow {
                    scene_id: frame.scene_id,
                    im_id: frame.im_id,
                    obj_id: gt.obj_id,
                    score: 1.0,
                    cam_from_obj: Se3::new(
                        gt.cam_from_obj.rotation,
                        gt.cam_from_obj.translation + shift,
                    ),
                    time_s: None,
                });
            }
        }
    }
    let metrics = [Metric::Mssd, Metric::Mspd, Metric::Vsd];
    evaluate(
        dataset,
        &split,
        &results,
        &targets,
        &EvalOptions::bop19(&metrics),
    )
    .unwrap()
}

#[test]
fn ground_truth_has_full_vsd_and_ar_and_a_far_shift_has_none() {
    let dir = tempfile::tempdir().unwrap();
    let Some(dataset) = synthetic_dataset(dir.path()) else { return };

    // The estimate's depth equals the ground truth's, and both match the
    // measured depth to within the difference of the two meshes (≪ δ):
    // every pixel is visible in both, aligned, so VSD = 0 at every τ.
    let exact = evaluate_shifted(&dataset, Vector3::zeros());
    assert!(exact.overall.n > 0);
    assert_eq!(exact.missing_depth, None);
    assert_eq!(exact.overall.ar_vsd, Some(1.0));
    assert_eq!(exact.overall.ar, Some(1.0));
    assert!(exact.to_string().lines().next().unwrap().contains("ar_vsd"));

    // 0.6·d farther away: where the ground truth is visible the estimate is
    // 0.6·d (more than every τ·d) behind it, and elsewhere it is hidden
    // behind the measured surface or outside the ground truth's mask, so
    // nothing is correct. MSSD is 0.6 > 0.5 too.
    let far = evaluate_shifted(&dataset, Vector3::z() * 0.6);
    assert_eq!(far.overall.ar_vsd, Some(0.0));
    assert_eq!(far.overall.ar_mssd, Some(0.0));
    assert_eq!(far.overall.ar, Some(far.overall.ar_mspd.unwrap() / 3.0));

    // 0.12·d sideways: MSSD is 0.12·d, right at 0.15..0.50 (AR_MSSD 0.8);
    // VSD and MSPD land in between. AR is the mean of the three averages.
    let mid = evaluate_shifted(&dataset, Vector3::x() * 0.12);
    let o = mid.overall;
    let (vsd, mssd, mspd) = (o.ar_vsd.unwrap(), o.ar_mssd.unwrap(), o.ar_mspd.unwrap());
    approx::assert_relative_eq!(mssd, 0.8, epsilon = 1e-12);
    assert!(vsd > 0.0 && vsd < 1.0, "AR_VSD {vsd}");
    assert!(mspd > 0.0 && mspd < 1.0, "AR_MSPD {mspd}");
    assert_eq!(o.ar, Some((vsd + mssd + mspd) / 3.0));
    for (obj_id, s) in &mid.objects {
        let mean = (s.ar_vsd.unwrap() + s.ar_mssd.unwrap() + s.ar_mspd.unwrap()) / 3.0;
        assert_eq!(s.ar, Some(mean), "object {obj_id}");
    }
}
