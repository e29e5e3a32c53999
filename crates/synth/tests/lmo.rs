//! Masks of real LM-O frames against what BOP computed with the real depth.

mod common;

use std::collections::BTreeMap;

use bop::{BBox, Dataset, GtInfo};
use rayon::prelude::*;
use synth::{frame_gt, load_models, models_info, object_gt, Model, Visibility};

/// `None` (the test skips) where LM-O is missing.
#[track_caller]
fn lmo_scene() -> Option<(Dataset, bop::Scene)> {
    let dataset = Dataset::open(common::lmo()?).unwrap();
    let scene = dataset.split("test").unwrap().scene(2).unwrap();
    Some((dataset, scene))
}

#[test]
fn the_ape_at_its_ground_truth_pose_matches_bops_box_and_pixel_count() {
    let Some((dataset, scene)) = lmo_scene() else { return };
    let frame = &scene.frames()[0];
    let camera = frame.camera().unwrap();
    let ape = Model::load(&dataset.root().join("models/obj_000001.ply")).unwrap();
    let gt = frame.gt.iter().find(|g| g.obj_id == 1).unwrap();
    let bop_info = gt.info.unwrap();
    let shared = synth::rasterize(&camera, &[synth::Instance { model: &ape, cam_from_obj: gt.cam_from_obj }]);
    let ours = object_gt(&camera, &ape, &gt.cam_from_obj, Visibility::ZBuffer { frame: &shared, index: 0 }, None).info;
    eprintln!("ape, image {}: ours {:?} {} px, BOP {:?} {} px", frame.im_id, ours.bbox_obj, ours.px_count_all, bop_info.bbox_obj, bop_info.px_count_all);
    let (a, b) = (ours.bbox_obj, bop_info.bbox_obj);
    for (name, x, y) in [("x", a.x, b.x), ("y", a.y, b.y), ("width", a.width, b.width), ("height", a.height, b.height)] {
        assert!((x - y).abs() <= 2, "bbox {name}: ours {x}, BOP {y}");
    }
    let ratio = ours.px_count_all as f64 / bop_info.px_count_all as f64;
    assert!((ratio - 1.0).abs() < 0.03, "px_count_all ours {} BOP {}", ours.px_count_all, bop_info.px_count_all);
    // Alone in the frame, the whole silhouette is visible.
    assert_eq!(ours.px_count_visib, ours.px_count_all);
}

/// Nearest-rank percentile of sorted `values`.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let rank = ((p / 100.0 * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

fn distribution(name: &str, mut values: Vec<f64>) -> Vec<f64> {
    values.sort_by(f64::total_cmp);
    let [p50, p90, p95, p99] = [50.0, 90.0, 95.0, 99.0].map(|p| percentile(&values, p));
    eprintln!("{name}: p50 {p50:.4}, p90 {p90:.4}, p95 {p95:.4}, p99 {p99:.4}, max {:.4}", values[values.len() - 1]);
    values
}

/// The criterion on all 100 frames of LM-O scene 2: silhouettes
/// (box within 3 px, pixel count within 3%) match BOP's for ≥ 95% of the
/// instances, and our depth-less visibility is, for ≥ 95%, not below BOP's
/// by more than 0.03. Without depth only the annotated objects occlude, so
/// ours is mostly the higher; where it is lower, BOP saw through an
/// annotated occluder: at pixels without depth (which bop19 counts as
/// visible), where the occluder is within δ = 15 mm in front, or across
/// the real depth's edge misregistration. The distributions are printed
/// for the README (`-- --nocapture`).
#[test]
fn on_all_frames_silhouettes_match_bop_and_visibility_rarely_falls_below_it() {
    let Some((dataset, scene)) = lmo_scene() else { return };
    let info = models_info(&dataset.root().join("models")).unwrap();
    let frames = scene.frames();
    assert_eq!(frames.len(), 100);
    let models: BTreeMap<u32, Model> = load_models(&dataset.root().join("models"), &info, frames.iter().flat_map(|f| f.gt.iter().map(|g| g.obj_id))).unwrap();
    // One frame per task: the windows an object is rendered alone in are
    // too small to keep both cores busy through the rasterizer's own bands.
    let per_frame: Vec<Vec<(u32, u32, GtInfo, GtInfo)>> = frames
        .par_iter()
        .map(|frame| {
            let objects = frame_gt(&frame.camera().unwrap(), &models, frame, None).unwrap();
            assert_eq!(objects.len(), frame.gt.len());
            objects
                .iter()
                .zip(&frame.gt)
                .map(|(object, gt)| {
                    assert_eq!(object.mask.count() as u64, object.info.px_count_valid);
                    assert!(object.mask_visib.inside.iter().zip(&object.mask.inside).all(|(&v, &m)| !v || m));
                    (frame.im_id, gt.obj_id, object.info, gt.info.unwrap())
                })
                .collect()
        })
        .collect();
    let instances: Vec<_> = per_frame.into_iter().flatten().collect();
    let n = instances.len();
    assert_eq!(n, 761);

    let box_px = |(_, _, ours, theirs): &(u32, u32, GtInfo, GtInfo)| {
        let (a, b): (BBox, BBox) = (ours.bbox_obj, theirs.bbox_obj);
        [a.x - b.x, a.y - b.y, a.width - b.width, a.height - b.height].iter().map(|d| d.abs()).max().unwrap_or(0)
    };
    let count_rel = |(_, _, ours, theirs): &(u32, u32, GtInfo, GtInfo)| (ours.px_count_all as f64 / theirs.px_count_all as f64 - 1.0).abs();
    let shortfall = |(_, _, ours, theirs): &(u32, u32, GtInfo, GtInfo)| theirs.visib_fract - ours.visib_fract;

    eprintln!("{n} instances in {} frames", frames.len());
    distribution("|Δ bbox_obj| px (largest of x, y, w, h)", instances.iter().map(|i| f64::from(box_px(i))).collect());
    distribution("|Δ px_count_all| %", instances.iter().map(|i| 100.0 * count_rel(i)).collect());
    let shortfalls = distribution("BOP visib_fract − ours", instances.iter().map(shortfall).collect());
    let silhouette_ok = instances.iter().filter(|i| box_px(i) <= 3 && count_rel(i) <= 0.03).count();
    let visib_ok = instances.iter().filter(|i| shortfall(i) <= 0.03).count();
    eprintln!(
        "box ≤ 3 px and count ≤ 3%: {silhouette_ok} of {n}; visib_fract more than 0.03 below BOP's: {} of {n} (of which ≥ 0.1: {})",
        n - visib_ok,
        shortfalls.iter().filter(|&&s| s >= 0.1).count()
    );
    let mean = |d: fn(&BBox) -> i32| instances.iter().map(|(_, _, o, t)| f64::from(d(&o.bbox_obj) - d(&t.bbox_obj))).sum::<f64>() / n as f64;
    eprintln!(
        "mean signed Δ (ours − BOP): x {:+.3}, y {:+.3}, width {:+.3}, height {:+.3} px",
        mean(|b| b.x),
        mean(|b| b.y),
        mean(|b| b.width),
        mean(|b| b.height)
    );
    // BOP (mode bop19) counts silhouette pixels without measured depth as
    // visible, so an occluded part whose occluder has no depth there is
    // "visible" to BOP and not to the z-buffer: such a shortfall is at most
    // the object's pixels without depth, px_count_all − px_count_valid.
    let short: Vec<_> = instances.iter().filter(|i| shortfall(i) > 0.03).collect();
    let within_missing =
        short.iter().filter(|(_, _, o, t)| (t.visib_fract - o.visib_fract) * t.px_count_all as f64 <= (t.px_count_all - t.px_count_valid) as f64).count();
    eprintln!("of the {} more than 0.03 below BOP's, {within_missing} fall short by fewer pixels than the object has without depth", short.len());
    for i in instances.iter().filter(|i| box_px(i) > 3 || count_rel(i) > 0.03 || shortfall(i) > 0.03) {
        let (im_id, obj_id, ours, theirs) = i;
        eprintln!(
            "  image {im_id:3} obj {obj_id:2}: bbox {:?} vs {:?}, all {} vs {}, visib_fract {:.3} vs {:.3} (valid {} of {})",
            ours.bbox_obj,
            theirs.bbox_obj,
            ours.px_count_all,
            theirs.px_count_all,
            ours.visib_fract,
            theirs.visib_fract,
            theirs.px_count_valid,
            theirs.px_count_all
        );
    }
    assert!(silhouette_ok * 100 >= 95 * n, "box within 3 px and pixel count within 3% for only {silhouette_ok} of {n}");
    assert!(visib_ok * 100 >= 95 * n, "visib_fract within 0.03 of BOP's or above for only {visib_ok} of {n}");
}
