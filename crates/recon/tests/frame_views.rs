//! `recon::frame_views` on a small synthetic BOP dataset (synth, 160x120,
//! LM-O's ape annotated, its cat and boxes as clutter): which frames become
//! views, what their crops hold, and the frame list option.

use std::path::{Path, PathBuf};

use bop::Dataset;
use recon::{FrameId, FrameViewOptions, ReconError, View};

const APE: u32 = 1;
const CAT: u32 = 6;

/// A models folder with LM-O's ape and cat only; `None` (the test skips)
/// where the LM-O meshes are missing.
#[track_caller]
fn small_models(dir: &Path) -> Option<PathBuf> {
    let lmo = testdata::require("lmo/models")?;
    let models = dir.join("models_src");
    std::fs::create_dir_all(&models).expect("models folder");
    let info: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(lmo.join("models_info.json")).expect("LM-O models_info.json")).expect("JSON");
    let kept: serde_json::Map<_, _> = info.into_iter().filter(|(k, _)| k == "1" || k == "6").collect();
    std::fs::write(models.join("models_info.json"), serde_json::to_string(&kept).expect("JSON")).expect("write");
    for id in [APE, CAT] {
        let name = format!("obj_{id:06}.ply");
        std::fs::copy(lmo.join(&name), models.join(&name)).expect("copy model");
    }
    Some(models)
}

/// Two scenes of four frames, the ape 0.35–0.6 m away, among clutter that
/// occludes it by different amounts; `None` as [`small_models`].
#[track_caller]
fn synthetic_dataset(dir: &Path) -> Option<Dataset> {
    let models = small_models(dir)?;
    let out = dir.join("synthetic");
    let config = synth::SynthConfig {
        objects: vec![APE],
        scenes: 2,
        frames_per_scene: 4,
        camera: synth::lmo_camera(160, 120),
        seed: 11,
        poses: synth::PoseRanges { distance_m: [0.35, 0.6], ..Default::default() },
        ..synth::SynthConfig::new(models, &out)
    };
    synth::generate(&config, |_, _| {}).expect("generate");
    Some(Dataset::open(&out).expect("open"))
}

/// A frame that shows the ape, as the test reads it from the dataset itself.
struct Candidate {
    id: FrameId,
    frame: bop::Frame,
    gt_index: usize,
    cam_from_obj: lie::Se3,
    visib_fract: f64,
}

fn candidates(dataset: &Dataset) -> Vec<Candidate> {
    let split = dataset.split("test").expect("split");
    let mut out = Vec::new();
    for scene in split.scenes() {
        for frame in scene.expect("scene").frames() {
            let Some((gt_index, gt)) = frame.gt.iter().enumerate().find(|(_, g)| g.obj_id == APE) else { continue };
            out.push(Candidate {
                id: FrameId { scene_id: frame.scene_id, im_id: frame.im_id },
                frame: frame.clone(),
                gt_index,
                cam_from_obj: gt.cam_from_obj,
                visib_fract: gt.info.expect("synth writes scene_gt_info.json").visib_fract,
            });
        }
    }
    out
}

/// The frames the views come from, found by their poses (each frame has its own).
fn sources<'a>(views: &[View], candidates: &'a [Candidate]) -> Vec<&'a Candidate> {
    views
        .iter()
        .map(|v| {
            let source = candidates.iter().find(|c| Some(c.id) == v.frame).expect("a view names a frame of the ape");
            assert_eq!(source.cam_from_obj, v.cam_from_obj, "{:?}: the view's pose is the ground truth", source.id);
            source
        })
        .collect()
}

fn ids(candidates: &[&Candidate]) -> Vec<FrameId> {
    candidates.iter().map(|c| c.id).collect()
}

/// The crop is centred on the projected object centre, and holds exactly
/// the frame's `mask_visib` pixels and colours.
fn check_crop(view: &View, source: &Candidate, centre: &lie::Vector3<f64>) {
    let crop = &view.camera;
    assert_eq!(crop.width, crop.height, "square crops");
    let [u, v] = crop.intrinsics.project(&view.cam_from_obj.transform(centre));
    let middle = 0.5 * f64::from(crop.width);
    assert!((u - middle).abs() <= 1.0 && (v - middle).abs() <= 1.0, "centre at ({u}, {v}) in a {}-pixel crop", crop.width);

    let full = source.frame.camera().expect("camera");
    let (x0, y0) = ((full.intrinsics.cx - crop.intrinsics.cx).round() as i64, (full.intrinsics.cy - crop.intrinsics.cy).round() as i64);
    let mask = source.frame.mask_visib(source.gt_index).expect("mask_visib");
    let rgb = source.frame.rgb().expect("rgb");
    for y in 0..crop.height {
        for x in 0..crop.width {
            let p = (y * crop.width + x) as usize;
            let (fx, fy) = (x0 + i64::from(x), y0 + i64::from(y));
            let inside = fx >= 0 && fy >= 0 && fx < i64::from(full.width) && fy < i64::from(full.height);
            let expected = inside && mask.get(fx as u32, fy as u32);
            assert_eq!(view.mask[p], expected, "mask at crop ({x}, {y}) of {:?}", source.id);
            if expected {
                let colour = rgb.get_pixel(fx as u32, fy as u32).0.map(|c| f32::from(c) / 255.0);
                assert_eq!(view.rgb[p], colour, "colour at crop ({x}, {y}) of {:?}", source.id);
            }
        }
    }
    let count = view.mask.iter().filter(|&&m| m).count();
    assert!(count > 0, "{:?}: empty mask", source.id);
    assert_eq!(count, mask.count(), "{:?}: the crop holds all of the visible object", source.id);
}

#[test]
fn frame_views_follow_visibility_every_and_the_frame_list() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let Some(dataset) = synthetic_dataset(tmp.path()) else { return };
    let all = candidates(&dataset);
    // Between the two least visible instances: the least visible one fails.
    let mut visib: Vec<f64> = all.iter().map(|c| c.visib_fract).collect();
    visib.sort_by(f64::total_cmp);
    visib.dedup();
    assert!(visib.len() >= 4, "the clutter should occlude the ape by different amounts: {visib:?}");
    let visib_min = 0.5 * (visib[0] + visib[1]);
    let qualifying: Vec<&Candidate> = all.iter().filter(|c| c.visib_fract >= visib_min).collect();
    let rejected: Vec<&Candidate> = all.iter().filter(|c| c.visib_fract < visib_min).collect();
    assert!(qualifying.len() >= 3 && !rejected.is_empty());

    let options = FrameViewOptions { visib_min, ..Default::default() };
    let views = recon::frame_views(&dataset, APE, &options).expect("views");
    assert_eq!(ids(&sources(&views, &all)), ids(&qualifying), "every qualifying frame, in scene and image order");
    let models = dataset.root().join("models");
    let (centre, _) = synth::Model::load(&synth::model_path(&models, APE)).expect("ape").bounding_sphere();
    for (view, source) in views.iter().zip(sources(&views, &all)) {
        view.validate(0).expect("a valid view");
        assert!(view.depth.is_some(), "synth frames have depth");
        check_crop(view, source, &centre);
    }

    // The sampling mesh views should copy: the median fx / z of the ape's
    // instances, within what the 0.35–0.6 m poses allow.
    let sampling = recon::frame_sampling(&dataset, APE, "test").expect("sampling");
    let per_instance: Vec<f64> = all
        .iter()
        .map(|c| c.frame.camera().expect("camera").intrinsics.fx / c.cam_from_obj.transform(&centre).z)
        .collect();
    let fx = per_instance[0] * all[0].cam_from_obj.transform(&centre).z;
    assert!(fx / 0.62 < sampling && sampling < fx / 0.33, "{sampling} px/m for fx {fx}");
    let finer = per_instance.iter().filter(|&&s| s > sampling).count();
    let coarser = per_instance.iter().filter(|&&s| s < sampling).count();
    assert!(finer.abs_diff(coarser) <= 1, "the median: {finer} finer, {coarser} coarser of {per_instance:?}");
    let none = recon::frame_sampling(&dataset, CAT, "test");
    assert!(matches!(&none, Err(ReconError::NoInstances { obj_id: CAT, .. })), "{:?}", none.as_ref().err());

    let every_2 = recon::frame_views(&dataset, APE, &FrameViewOptions { every: 2, ..options.clone() }).expect("views");
    let expected: Vec<FrameId> = qualifying.iter().step_by(2).map(|c| c.id).collect();
    assert_eq!(ids(&sources(&every_2, &all)), expected, "every 2nd qualifying frame");

    // A list, out of order and with a repeat, plus a frame that misses visib_min.
    let listed = vec![qualifying[2].id, rejected[0].id, qualifying[0].id, qualifying[2].id];
    let only = recon::frame_views(&dataset, APE, &FrameViewOptions { frames: Some(listed), ..options.clone() }).expect("views");
    let mut expected = vec![qualifying[0].id, qualifying[2].id];
    expected.sort();
    assert_eq!(ids(&sources(&only, &all)), expected, "exactly the listed frames that qualify");

    // Named held-out frames: taken whatever `every` says, never trained on.
    let every_2 = FrameViewOptions { every: 2, ..options.clone() };
    let (train, held) = recon::frame_views_holding_out(&dataset, APE, &every_2, &[qualifying[1].id, qualifying[0].id]).expect("views");
    assert_eq!(ids(&sources(&held, &all)), vec![qualifying[0].id, qualifying[1].id]);
    let expected: Vec<FrameId> = qualifying.iter().step_by(2).skip(1).map(|c| c.id).collect();
    assert_eq!(ids(&sources(&train, &all)), expected, "every 2nd qualifying frame but the held-out one");
    let unusable = recon::frame_views_holding_out(&dataset, APE, &options, &[qualifying[0].id, rejected[0].id]);
    let id = rejected[0].id;
    assert!(
        matches!(&unusable, Err(ReconError::HeldOutFrameUnusable { scene_id, im_id, obj_id: APE, .. }) if (*scene_id, *im_id) == (id.scene_id, id.im_id)),
        "{:?}",
        unusable.as_ref().err()
    );
}

#[test]
fn frame_lists_are_read_from_json_or_targets_files_and_checked() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let Some(dataset) = synthetic_dataset(tmp.path()) else { return };
    let all = candidates(&dataset);
    let list_path = tmp.path().join("frames.json");
    let entries: Vec<serde_json::Value> =
        [&all[1], &all[0]].iter().map(|c| serde_json::json!({ "scene_id": c.id.scene_id, "im_id": c.id.im_id })).collect();
    std::fs::write(&list_path, serde_json::to_string(&entries).expect("JSON")).expect("write list");
    assert_eq!(recon::read_frame_list(&list_path, APE).expect("list"), vec![all[0].id, all[1].id]);

    // A BOP targets file: the entries of the asked object only.
    let targets = dataset.root().join("test_targets_bop19.json");
    let from_targets = recon::read_frame_list(&targets, APE).expect("targets");
    assert_eq!(from_targets, all.iter().map(|c| c.id).collect::<Vec<_>>());
    assert!(matches!(recon::read_frame_list(&targets, CAT), Err(ReconError::FrameListEmpty { obj_id: Some(CAT), .. })));
    // Every object's frames, once each, in order.
    let lines: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(&targets).expect("read targets")).expect("targets JSON");
    let every: std::collections::BTreeSet<bop::FrameId> = lines
        .iter()
        .map(|l| bop::FrameId { scene_id: l["scene_id"].as_u64().expect("scene_id") as u32, im_id: l["im_id"].as_u64().expect("im_id") as u32 })
        .collect();
    assert_eq!(recon::read_frame_list_all(&targets).expect("all frames"), every.into_iter().collect::<Vec<_>>());

    let missing = tmp.path().join("no such list.json");
    let error = recon::read_frame_list(&missing, APE).expect_err("missing file");
    assert!(matches!(&error, ReconError::FrameListRead { path, .. } if *path == missing));
    assert!(error.to_string().contains("no such list.json"), "{error}");

    let corrupt = tmp.path().join("corrupt.json");
    std::fs::write(&corrupt, r#"[{"scene_id": 1, "im_id": "#).expect("write");
    let error = recon::read_frame_list(&corrupt, APE).expect_err("corrupt file");
    assert!(matches!(&error, ReconError::FrameListJson { path, .. } if *path == corrupt));
    assert!(error.to_string().contains("corrupt.json"), "{error}");

    let frame_views = |frames: Vec<FrameId>| {
        recon::frame_views(&dataset, APE, &FrameViewOptions { visib_min: 0.0, frames: Some(frames), ..Default::default() })
    };
    let scene = all[0].id.scene_id;
    assert!(matches!(
        frame_views(vec![all[0].id, FrameId { scene_id: scene, im_id: 999 }]),
        Err(ReconError::ListedFrameMissing { im_id: 999, .. })
    ));
    assert!(matches!(
        frame_views(vec![FrameId { scene_id: 99, im_id: 0 }]),
        Err(ReconError::ListedFrameMissing { scene_id: 99, .. })
    ));
    // A frame that exists but does not show the object (the cat is clutter, never annotated).
    let cat_views = recon::frame_views(&dataset, CAT, &FrameViewOptions { frames: Some(vec![all[0].id]), ..Default::default() });
    assert!(matches!(cat_views, Err(ReconError::ListedFrameWithoutObject { obj_id: CAT, .. })));
}
