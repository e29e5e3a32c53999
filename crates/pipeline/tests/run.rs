//! A dataset run on a CI-sized synthetic BOP dataset (meshes drawn by
//! `synth`, the shipped 3DGS reconstructions of the same meshes): the run improves the
//! starts, writes every target once, survives a kill midway, and records a
//! target it cannot do without stopping.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pipeline::{
    run_dataset, Estimator, GtNoise, InitSource, MaskSource, ModelLibrary, ModelUnits, PipelineOptions, RunConfig, Stages,
};


fn shipped_models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/lmo")
}

/// Two frames of objects 1 and 5 with depth, and their 3DGS models (mm);
/// `None` (the test skips) where the LM-O meshes are missing.
fn dataset(dir: &Path) -> Option<(bop::Dataset, PathBuf)> {
    let lmo_models = testdata::require("lmo/models")?;
    let mut config = synth::SynthConfig::new(lmo_models, dir.join("synth"));
    config.objects = vec![1, 5];
    config.frames_per_scene = 2;
    config.clutter_per_frame = 0;
    config.seed = 4;
    config.poses.distance_m = [0.5, 0.7];
    synth::generate(&config, |_, _| {}).unwrap();
    // The shipped reconstructions (from views of the same meshes, `gs2pose reconstruct --from-mesh`).
    let models = dir.join("gs");
    std::fs::create_dir_all(&models).unwrap();
    for obj_id in [1u32, 5] {
        let name = format!("obj_{obj_id:06}.ply");
        std::fs::copy(shipped_models().join(&name), models.join(&name)).unwrap();
    }
    Some((bop::Dataset::open(dir.join("synth")).unwrap(), models))
}

fn config(dataset: &bop::Dataset, out: &Path, log: &Path) -> RunConfig {
    let mut options = PipelineOptions { stages: "icp,camera,object".parse::<Stages>().unwrap(), ..Default::default() };
    options = options.with_refine_iterations(24);
    // The CLI's default crop. At 64² the can's crop is rendered at about a
    // quarter of these frames' resolution (≈ 0.25 px/mm; its model was
    // fitted at 0.61), where a model's splats outgrow the mesh they were
    // fitted to (docs/reconstruction.md, "The pixel a model is trained at"), and the object
    // refiner wandered to 2.9–4.6° on three of the four instances.
    options.refine.max_crop_side = 128;
    RunConfig {
        split: "test".into(),
        targets: dataset.targets_bop19().unwrap(),
        init: InitSource::GtNoise(GtNoise { rotation_deg: 8.0, translation_mm: 20.0, seed: 1 }),
        masks: MaskSource::MaskVisib,
        use_depth: true,
        options,
        out_csv: out.into(),
        vis_dir: None,
        log: Some(log.into()),
    }
}

fn log_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn run_improves_starts_writes_each_target_once_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let Some((dataset, models_dir)) = dataset(dir.path()) else { return };
    let out = dir.path().join("out/gs2pose_synth-test.csv");
    let log = dir.path().join("out/log.jsonl");
    let mut estimator = Estimator::new(render::GpuContext::new().unwrap());
    let mut models = ModelLibrary::new(&models_dir, ModelUnits::Millimetres);
    let all_targets = dataset.targets_bop19().unwrap();
    let instances: usize = all_targets.iter().map(|t| t.inst_count as usize).sum();
    assert!(instances >= 3, "the synthetic dataset is too small: {instances} instances");

    // A run killed after the first image: only that image's targets are in the CSV.
    let mut first = config(&dataset, &out, &log);
    let first_image = (all_targets[0].scene_id, all_targets[0].im_id);
    first.targets.retain(|t| (t.scene_id, t.im_id) == first_image);
    let summary = run_dataset(&dataset, &mut models, &mut estimator, &mut first, |_| {}).unwrap();
    assert_eq!(summary.instances_failed, 0, "{:?}", log_lines(&log));
    let rows_before = bop::read_results(&out).unwrap();

    // The rerun does the rest and leaves the first image's rows as they were.
    let mut rest = config(&dataset, &out, &log);
    let summary = run_dataset(&dataset, &mut models, &mut estimator, &mut rest, |_| {}).unwrap();
    assert_eq!(summary.images_resumed, 1);
    let rows = bop::read_results(&out).unwrap();
    assert_eq!(rows.len(), instances, "every instance once");
    assert_eq!(&rows[..rows_before.len()], &rows_before[..]);
    let mut per_target: BTreeMap<(u32, u32, u32), usize> = BTreeMap::new();
    for r in &rows {
        *per_target.entry((r.scene_id, r.im_id, r.obj_id)).or_default() += 1;
        assert!(r.time_s.is_some_and(|t| t > 0.0));
    }
    for t in &all_targets {
        assert_eq!(per_target[&(t.scene_id, t.im_id, t.obj_id)], t.inst_count as usize);
    }

    // A third run finds nothing to do.
    let mut again = config(&dataset, &out, &log);
    let summary = run_dataset(&dataset, &mut models, &mut estimator, &mut again, |_| {}).unwrap();
    assert_eq!((summary.images_resumed, summary.instances_ok), (summary.images, 0));
    assert_eq!(bop::read_results(&out).unwrap().len(), instances);

    // The log: one line per instance, the start exactly 8° / 20 mm off.
    // Measured (lavapipe, 24 refiner iterations at 128²): GS-ICP 0.6–1.0°
    // and 2.5–2.8 mm; final 0.6–1.2° and 0.8–3.1 mm, except one ape: 4.3°
    // with `filter_downscaled`, the default since it brought the donut of
    // `convergence.rs` home (1.2° without it): on this mesh-drawn frame the
    // refiner's lowest loss lies 4° off. Hence 5°.
    let records = log_lines(&log);
    assert_eq!(records.len(), instances);
    let mut after = Vec::new();
    for r in &records {
        assert_eq!(r["status"], "ok", "{r}");
        let error = |stage: &serde_json::Value| (stage["re_deg"].as_f64().unwrap(), stage["te_mm"].as_f64().unwrap());
        let stages: Vec<&str> = r["stages"].as_array().unwrap().iter().map(|s| s["stage"].as_str().unwrap()).collect();
        let trail: Vec<String> =
            r["stages"].as_array().unwrap().iter().map(|s| format!("{} {:.2}° {:.2} mm", s["stage"], error(s).0, error(s).1)).collect();
        eprintln!("obj {}: {}", r["obj_id"], trail.join(" → "));
        assert_eq!(stages, ["init", "icp", "camera", "object"], "{r}");
        // Every stage after the start is timed, and the refiner's stages
        // together take no longer than the refinement.
        let seconds: Vec<f64> = r["stages"].as_array().unwrap()[1..].iter().map(|s| s["seconds"].as_f64().unwrap()).collect();
        assert!(seconds.iter().all(|&s| s > 0.0), "{seconds:?}");
        let refine_seconds = r["refine_seconds"].as_f64().unwrap();
        assert!(seconds[1] + seconds[2] <= refine_seconds, "{seconds:?} vs {refine_seconds}");
        let (re0, te0) = error(&r["stages"][0]);
        assert!((re0 - 8.0).abs() < 1e-6 && (te0 - 20.0).abs() < 1e-6, "the start is exactly 8° / 20 mm off");
        let (re, te) = error(&r["final"]);
        assert!(re < 5.0, "final rotation error {re:.2}° (start 8°)");
        after.push(te);
    }
    after.sort_by(f64::total_cmp);
    let median_after = after[after.len() / 2];
    assert!(median_after < 5.0, "median translation error after the pipeline {median_after:.2} mm (start 20 mm)");
}

#[test]
fn a_target_without_a_model_is_logged_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let Some((dataset, models_dir)) = dataset(dir.path()) else { return };
    std::fs::remove_file(models_dir.join("obj_000005.ply")).unwrap();
    let out = dir.path().join("res.csv");
    let log = dir.path().join("log.jsonl");
    let mut estimator = Estimator::new(render::GpuContext::new().unwrap());
    let mut models = ModelLibrary::new(&models_dir, ModelUnits::Millimetres);
    let mut run = config(&dataset, &out, &log);
    run.options.stages = Stages::none();
    let summary = run_dataset(&dataset, &mut models, &mut estimator, &mut run, |_| {}).unwrap();
    let rows = bop::read_results(&out).unwrap();
    assert!(rows.iter().all(|r| r.obj_id == 1) && !rows.is_empty());
    assert_eq!(summary.instances_ok, rows.len());
    let failed: Vec<serde_json::Value> = log_lines(&log).into_iter().filter(|r| r["status"] == "failed").collect();
    assert_eq!(failed.len(), summary.instances_failed);
    assert!(!failed.is_empty());
    for f in &failed {
        assert_eq!(f["obj_id"], 5);
        let reason = f["error"].as_str().unwrap();
        assert!(reason.contains("obj_000005.ply"), "the reason names the missing file: {reason}");
    }
    // With no stage, the answer is the start: exactly 8° off.
    for r in log_lines(&log).iter().filter(|r| r["status"] == "ok") {
        assert!((r["final"]["re_deg"].as_f64().unwrap() - 8.0).abs() < 1e-6);
    }
}
