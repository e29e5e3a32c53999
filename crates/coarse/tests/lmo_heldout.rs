//! The shipped Pose-Unet (`assets/models/posenet_lmo.onnx`) on the real
//! LM-O frames of `shared/data/lmo`: the 25 frames of
//! `python/training/lmo_heldout_frames.json`, never trained on, and
//! separately the other 75, whose crops the net was trained on.
//!
//! `lmo_heldout_table` (ignored: about a minute in release) prints, per
//! group of frames and object, over the ground-truth instances with BOP
//! `visib_fract` ≥ 0.5:
//! the median rotation error (symmetry-aware), the median translation error,
//! the share with rotation error < 15° and < 5°, ADD(-S) recall at 0.1·d,
//! the NOCS L1 against the ground-truth NOCS inside the mask, and the median
//! inference and PnP times. The masks are rendered from the annotated models
//! and ground-truth poses (the frames have none and no depth), so pixels of
//! unannotated occluders count as the object's.
//!
//! cargo test --release -p coarse --test lmo_heldout -- --ignored --nocapture

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use coarse::{estimate_coarse, CoarseOptions, CorrespondenceOptions, NocsBox, PoseNet, RansacOptions};
use synth::{CropSquare, Instance};

const MIN_VISIB_FRACT: f64 = 0.5;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lmo() -> PathBuf {
    root().join("../shared/data/lmo")
}

fn shipped_model() -> PathBuf {
    root().join("assets/models/posenet_lmo.onnx")
}

/// The frames kept out of the net's training (`gs2pose nocs-data --exclude-frames`).
fn held_out_frames() -> std::collections::BTreeSet<bop::FrameId> {
    let path = root().join("python/training/lmo_heldout_frames.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

#[test]
fn training_crops_are_cut_where_posenet_looks() {
    let net = PoseNet::load(&shipped_model()).expect("the shipped model loads");
    assert_eq!(net.object_ids(), &[1, 5, 6, 8, 9, 10, 11, 12]);
    let size = net.input_size();
    for bbox in [bop::BBox::from([300, 200, 41, 17]), bop::BBox::from([-5, 470, 80, 30]), bop::BBox::from([10, 10, 0, 0])] {
        let window = net.crop_window(&bbox);
        // The crop scale is not exposed: recover it from the window and
        // check that synth's square puts every crop pixel at the same place.
        let side_px = window.scale * f64::from(size);
        let crop_scale = side_px / f64::from(bbox.width.max(bbox.height).max(1));
        let square = CropSquare::around(&bbox, crop_scale, size);
        for (i, j) in [(0, 0), (size - 1, 0), (3, size / 2), (size - 1, size - 1)] {
            let [u, v] = window.frame_from_crop(f64::from(i), f64::from(j));
            let [su, sv] = square.frame_from_crop(i, j);
            assert!((u - su).abs() < 1e-9 && (v - sv).abs() < 1e-9, "bbox {bbox:?} crop ({i},{j}): PoseNet ({u},{v}), synth ({su},{sv})");
        }
    }
}

/// One ground-truth instance's outcome.
struct Outcome {
    nocs_l1: f64,
    infer_ms: f64,
    /// Per entry of [`option_sets`]: the PnP time, and the pose's errors
    /// (`None` when the coarse stage found no pose).
    poses: Vec<(f64, Option<PoseOutcome>)>,
}

struct PoseOutcome {
    rotation_deg: f64,
    translation_mm: f64,
    add_correct: bool,
}

/// The coarse stage's defaults, the reference code's filters and RANSAC
/// threshold, and each default change alone.
fn option_sets() -> Vec<(&'static str, CoarseOptions)> {
    let defaults = CoarseOptions::default();
    let reference = CoarseOptions { correspondences: CorrespondenceOptions::reference(), ransac: RansacOptions { inlier_threshold_px: 3.0, ..defaults.ransac } };
    let mut no_brightness = reference;
    no_brightness.correspondences.min_brightness = 0.0;
    let mut no_brightness_confidence = no_brightness;
    no_brightness_confidence.correspondences.min_confidence = 0.0;
    vec![
        ("defaults: gradient filter only, inliers < 8 px", defaults),
        ("reference: confidence ≥ 0.5, brightness ≥ 120/255, gradient, inliers < 3 px", reference),
        ("reference without the brightness filter", no_brightness),
        ("reference without the brightness and confidence filters", no_brightness_confidence),
    ]
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    if values.is_empty() {
        f64::NAN
    } else {
        values[values.len() / 2]
    }
}

#[test]
#[ignore = "a minute in release; prints the held-out table for python/training/README.md"]
fn lmo_heldout_table() {
    let dataset = bop::Dataset::open(lmo()).unwrap();
    let info = dataset.models_info().unwrap();
    let models_dir = lmo().join("models");
    let models = synth::load_models(&models_dir, &info, info.keys().copied()).unwrap();
    let points: BTreeMap<u32, eval::ModelPoints> = info.keys().map(|&id| (id, eval::ModelPoints::new(id, &dataset.eval_model(id).unwrap().vertices_m).unwrap())).collect();
    let symmetries: BTreeMap<u32, Vec<lie::Se3>> = info.iter().map(|(&id, i)| (id, eval::symmetry_transformations(i, eval::BOP19_MAX_SYM_DISC_STEP))).collect();
    let mut net = PoseNet::load(&shipped_model()).unwrap();
    let option_sets = option_sets();

    let held_out = held_out_frames();
    // Keyed by (trained on, object).
    let mut outcomes: BTreeMap<(bool, u32), Vec<Outcome>> = BTreeMap::new();
    let scene = dataset.split("test").unwrap().scene(2).unwrap();
    for frame in scene.frames() {
        let camera = frame.camera().unwrap();
        let rgb = frame.rgb().unwrap();
        let instances: Vec<Instance> = frame.gt.iter().map(|g| Instance { model: &models[&g.obj_id], cam_from_obj: g.cam_from_obj }).collect();
        let gbuffer = synth::rasterize(&camera, &instances);
        for (index, gt) in frame.gt.iter().enumerate() {
            let Some(gt_info) = gt.info.filter(|i| i.visib_fract >= MIN_VISIB_FRACT) else { continue };
            let inside = gbuffer.instance.iter().map(|&i| i == Some(index as u32)).collect();
            let mask = bop::Mask { width: camera.width, height: camera.height, inside };
            let model_info = &info[&gt.obj_id];
            let frame_nocs = synth::object_nocs(&camera, &gbuffer, index as u32, &gt.cam_from_obj, model_info);
            let bbox = gt_info.bbox_visib;

            let started = Instant::now();
            let prediction = net.predict(&rgb, &mask, &bbox, gt.obj_id).unwrap();
            let infer_ms = started.elapsed().as_secs_f64() * 1e3;
            let crop_scale = prediction.nocs.window.scale * f64::from(net.input_size()) / f64::from(bbox.width.max(bbox.height).max(1));
            let truth = synth::cut_crop(&rgb, &mask, &frame_nocs, &bbox, crop_scale, net.input_size());
            assert_eq!(truth.mask, prediction.mask, "the crop of the mask must match PoseNet's");
            let (mut l1_sum, mut l1_count) = (0.0, 0usize);
            for (target, predicted) in truth.nocs.iter().zip(&prediction.nocs.nocs) {
                if let Some(target) = target {
                    l1_sum += (0..3).map(|c| f64::from((target[c] - predicted[c]).abs())).sum::<f64>() / 3.0;
                    l1_count += 1;
                }
            }

            let model_box = NocsBox::from_model_info(model_info).unwrap();
            let poses = option_sets
                .iter()
                .map(|(_, options)| {
                    let started = Instant::now();
                    let estimate = estimate_coarse(&prediction.nocs, &prediction.mask, &frame.intrinsics, &model_box, options);
                    let pnp_ms = started.elapsed().as_secs_f64() * 1e3;
                    let pose = estimate.ok().map(|coarse| {
                        let est = coarse.best.cam_from_obj;
                        let rotation_deg = symmetries[&gt.obj_id]
                            .iter()
                            .map(|s| eval::rotation_error_deg(&est.rotation, &(gt.cam_from_obj.rotation * s.rotation)))
                            .fold(f64::INFINITY, f64::min);
                        let translation_mm = 1e3 * eval::translation_error_m(&est.translation, &gt.cam_from_obj.translation);
                        let points = &points[&gt.obj_id];
                        let error_m = if model_info.is_symmetric() { points.adi(&est, &gt.cam_from_obj) } else { points.add(&est, &gt.cam_from_obj) };
                        PoseOutcome { rotation_deg, translation_mm, add_correct: error_m < 0.1 * model_info.diameter_m }
                    });
                    (pnp_ms, pose)
                })
                .collect();
            outcomes.entry((!held_out.contains(&frame.id()), gt.obj_id)).or_default().push(Outcome { nocs_l1: l1_sum / l1_count.max(1) as f64, infer_ms, poses });
        }
    }

    for (trained, frames) in [(false, "held-out frames"), (true, "training frames")] {
        for (set, (name, _)) in option_sets.iter().enumerate() {
            println!("\n{frames}, correspondence and RANSAC options: {name}\n");
            println!("| obj | targets | no pose | median R err (deg) | median t err (mm) | R < 15° | R < 5° | ADD(-S) < 0.1d | NOCS L1 | infer (ms) | PnP (ms) |");
            println!("|---|---|---|---|---|---|---|---|---|---|---|");
            let mut all: Vec<&Outcome> = Vec::new();
            for ((_, obj_id), list) in outcomes.range((trained, 0)..=(trained, u32::MAX)) {
                print_row(&obj_id.to_string(), &list.iter().collect::<Vec<_>>(), set);
                all.extend(list);
            }
            print_row("all", &all, set);
        }
    }
    assert!(outcomes.keys().any(|&(trained, _)| !trained), "no held-out target with visib_fract ≥ {MIN_VISIB_FRACT}");
}

/// The row of option set `set`; a failed estimate counts as wrong in every
/// share and as 180° / ∞ in the medians.
fn print_row(name: &str, list: &[&Outcome], set: usize) {
    let n = list.len();
    let found: Vec<&PoseOutcome> = list.iter().filter_map(|o| o.poses[set].1.as_ref()).collect();
    let share = |pred: &dyn Fn(&PoseOutcome) -> bool| 100.0 * found.iter().filter(|o| pred(o)).count() as f64 / n as f64;
    let failed = n - found.len();
    let with_failures = |value: fn(&PoseOutcome) -> f64, worst: f64| median(found.iter().map(|o| value(o)).chain(std::iter::repeat_n(worst, failed)).collect());
    println!(
        "| {name} | {n} | {failed} | {:.1} | {:.0} | {:.0}% | {:.0}% | {:.0}% | {:.3} | {:.1} | {:.1} |",
        with_failures(|o| o.rotation_deg, 180.0),
        with_failures(|o| o.translation_mm, f64::INFINITY),
        share(&|o| o.rotation_deg < 15.0),
        share(&|o| o.rotation_deg < 5.0),
        share(&|o| o.add_correct),
        median(list.iter().map(|o| o.nocs_l1).collect()),
        median(list.iter().map(|o| o.infer_ms).collect()),
        median(list.iter().map(|o| o.poses[set].0).collect()),
    );
}
