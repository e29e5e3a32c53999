//! Generated datasets: readable by the bop crate, consistent with their
//! own ground truth, deterministic.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bop::Dataset;
use synth::{compute_masks, frame_gt, generate, lmo_camera, load_models, models_info, SynthConfig, SynthError};

/// A models folder with LM-O's ape (annotated) and cat (clutter) only;
/// `None` (the test skips) where LM-O is missing.
#[track_caller]
fn small_models(dir: &Path) -> Option<PathBuf> {
    let models = dir.join("models_src");
    synth::copy_models(&common::lmo()?.join("models"), &[1, 6], &models).expect("copy the LM-O models");
    Some(models)
}

fn config(models: &Path, out: PathBuf, seed: u64) -> SynthConfig {
    SynthConfig {
        objects: vec![1],
        scenes: 2,
        frames_per_scene: 2,
        camera: lmo_camera(160, 120),
        seed,
        poses: synth::PoseRanges { distance_m: [0.35, 0.6], ..Default::default() },
        ..SynthConfig::new(models, out)
    }
}

fn files(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(path.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

#[test]
fn a_generated_dataset_reopens_and_its_ground_truth_rerenders_to_its_masks() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(models_dir) = small_models(tmp.path()) else { return };
    let out = tmp.path().join("synthetic");
    let mut calls = 0;
    let summary = generate(&config(&models_dir, out.clone(), 7), |done, total| {
        calls += 1;
        assert_eq!((done, total), (calls, 4));
    })
    .unwrap();
    assert_eq!(summary.frames, 4);

    let dataset = Dataset::open(&out).unwrap();
    assert_eq!(dataset.camera().unwrap().camera, lmo_camera(160, 120));
    let targets = dataset.targets_bop19().unwrap();
    assert_eq!(targets.len(), summary.instances);
    let info = models_info(&out.join("models")).unwrap();
    let models = load_models(&out.join("models"), &info, [1]).unwrap();
    let mut instances = 0;
    for scene in dataset.split("test").unwrap().scenes() {
        let scene = scene.unwrap();
        for frame in scene.frames() {
            let depth = frame.depth_m().unwrap();
            assert!(frame.rgb().is_ok());
            let camera = frame.camera().unwrap();
            let rerendered = frame_gt(&camera, &models, frame, Some(&depth)).unwrap();
            for (gt_index, (gt, again)) in frame.gt.iter().zip(&rerendered).enumerate() {
                instances += 1;
                let (mask, visib, info) = (frame.mask(gt_index).unwrap(), frame.mask_visib(gt_index).unwrap(), gt.info.unwrap());
                assert_eq!(mask, again.mask, "image {} instance {gt_index}", frame.im_id);
                assert_eq!(info.px_count_all, again.info.px_count_all);
                // BOP leaves the box empty when nothing is visible.
                if info.px_count_visib > 0 {
                    assert_eq!(info.bbox_obj, again.info.bbox_obj);
                }
                assert_eq!(info.px_count_valid, again.info.px_count_valid);
                assert_eq!(visib.count() as u64, info.px_count_visib);
                // The written visible mask is exact (z-buffer); BOP's depth
                // test also counts missing depth as visible, so it holds it.
                assert!(visib.inside.iter().zip(&again.mask_visib.inside).all(|(&exact, &bop)| !exact || bop));
                // The ground-truth depth under the visible mask is the
                // object's own, up to the sensor noise.
                let differences: Vec<f32> = (0..visib.inside.len())
                    .filter(|&i| visib.inside[i] && depth.depth_m[i] > 0.0 && again.mask.inside[i])
                    .map(|i| (depth.depth_m[i] - rendered_depth(&camera, &models[&1], &gt.cam_from_obj, i)).abs())
                    .collect();
                assert!(differences.iter().all(|&d| d < 0.02), "{:?}", differences.iter().fold(0.0f32, |a, &b| a.max(b)));
            }
        }
    }
    assert_eq!(instances, summary.instances);
    assert!(instances >= 3);

    // compute_masks on the synthetic dataset rewrites masks that bop reads.
    let masks = compute_masks(&dataset, "test", |_, _| {}).unwrap();
    assert_eq!((masks.frames, masks.frames_with_depth, masks.instances), (4, 4, instances));
    let dataset = Dataset::open(&out).unwrap();
    let scene = dataset.split("test").unwrap().scene(0).unwrap();
    let frame = &scene.frames()[0];
    if !frame.gt.is_empty() {
        assert!(frame.mask_visib(0).unwrap().count() as u64 == frame.gt[0].info.unwrap().px_count_visib);
    }
}

fn rendered_depth(camera: &lie::Camera, model: &synth::Model, pose: &lie::Se3, i: usize) -> f32 {
    let g = synth::rasterize(camera, &[synth::Instance { model, cam_from_obj: *pose }]);
    g.depth_m[i]
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_other_images() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(models_dir) = small_models(tmp.path()) else { return };
    let small = |out: PathBuf, seed| SynthConfig { scenes: 1, frames_per_scene: 2, camera: lmo_camera(96, 72), ..config(&models_dir, out, seed) };
    for (name, seed) in [("a", 3), ("b", 3), ("c", 4)] {
        generate(&small(tmp.path().join(name), seed), |_, _| {}).unwrap();
    }
    let (a, b, c) = (files(&tmp.path().join("a")), files(&tmp.path().join("b")), files(&tmp.path().join("c")));
    assert_eq!(a, b);
    let rgb = Path::new("test/000000/rgb/000000.png");
    assert_ne!(a[rgb], c[rgb]);
    assert_ne!(a[Path::new("test/000000/scene_gt.json")], c[Path::new("test/000000/scene_gt.json")]);
}

#[test]
fn bad_models_and_settings_are_named_in_the_error() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(models_dir) = small_models(tmp.path()) else { return };
    let out = tmp.path().join("out");
    let err = generate(&SynthConfig { objects: vec![3], ..config(&models_dir, out.clone(), 0) }, |_, _| {}).unwrap_err();
    assert!(matches!(&err, SynthError::UnknownObject { obj_id: 3, .. }), "{err}");
    assert!(err.to_string().contains("models_info.json"), "{err}");

    std::fs::remove_file(models_dir.join("obj_000006.ply")).unwrap();
    let err = generate(&config(&models_dir, out.clone(), 0), |_, _| {}).unwrap_err();
    assert!(matches!(&err, SynthError::MissingModel { obj_id: 6, .. }), "{err}");
    assert!(err.to_string().contains("obj_000006.ply"), "{err}");

    let err = generate(&SynthConfig { light_variation: 2.0, ..config(&models_dir, out, 0) }, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("light_variation"), "{err}");

    let err = synth::Model::from_mesh(&bop::Mesh::default(), Path::new("empty.ply")).unwrap_err();
    assert!(matches!(&err, SynthError::EmptyMesh { .. }) && err.to_string().contains("empty.ply"), "{err}");
}

#[test]
fn copying_an_unlisted_model_names_the_models_info() {
    let Some(lmo) = common::lmo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let err = synth::copy_models(&lmo.join("models"), &[1, 99], &tmp.path().join("models")).unwrap_err();
    assert!(matches!(err, SynthError::UnknownObject { obj_id: 99, .. }), "{err}");
    assert!(err.to_string().contains("models_info.json"), "{err}");
}
