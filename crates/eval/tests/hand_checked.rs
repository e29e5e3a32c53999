//! The whole evaluation on a one-frame dataset written here, with numbers
//! chosen so that every error is exact in binary floating point: an error
//! equal to a threshold really is equal, and the strict `<` of bop_toolkit
//! decides.
//!
//! The object: four points in its x = 0 plane, (0, 0.25, 0), (0, −1, 0),
//! (0, 0, ±0.5) m; diameter 1.25 m (the first two are 1.25 apart). The
//! ground truth: unrotated, 2 m in front of the camera. The camera:
//! fx = fy = 400 px.

use std::path::Path;

use approx::assert_relative_eq;
use bop::{Dataset, ResultRow};
use eval::{evaluate, EvalOptions, Metric, ModelPoints, Report};
use lie::{Se3, So3, Vector3};

const DIAMETER_M: f64 = 1.25;
const POINTS_M: [[f32; 3]; 4] = [
    [0.0, 0.25, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 0.5],
    [0.0, 0.0, -0.5],
];
const FOCAL_PX: f64 = 400.0;

fn gt_pose() -> Se3 {
    Se3::new(So3::identity(), Vector3::new(0.0, 0.0, 2.0))
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// The dataset in BOP's layout and millimetres, images `width_px` wide.
fn tiny_dataset(root: &Path, width_px: u32) -> Dataset {
    let cx = f64::from(width_px) / 2.0;
    let vertices: String = POINTS_M
        .iter()
        .map(|p| format!("{} {} {}\n", p[0] * 1e3, p[1] * 1e3, p[2] * 1e3))
        .collect();
    let ply = format!(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n{vertices}"
    );
    write(&root.join("models/obj_000001.ply"), &ply);
    write(&root.join("models_eval/obj_000001.ply"), &ply);
    write(
        &root.join("models/models_info.json"),
        r#"{"1": {"diameter": 1250, "min_x": 0, "min_y": -1000, "min_z": -500,
                  "size_x": 0, "size_y": 1250, "size_z": 1000}}"#,
    );
    write(
        &root.join("camera.json"),
        &format!(
            r#"{{"cx": {cx}, "cy": 240, "fx": {FOCAL_PX}, "fy": {FOCAL_PX}, "width": {width_px}, "height": 480, "depth_scale": 1.0}}"#
        ),
    );
    let scene = root.join("test/000001");
    write(
        &scene.join("scene_camera.json"),
        &format!(
            r#"{{"0": {{"cam_K": [{FOCAL_PX}, 0, {cx}, 0, {FOCAL_PX}, 240, 0, 0, 1], "depth_scale": 1.0}}}}"#
        ),
    );
    write(
        &scene.join("scene_gt.json"),
        r#"{"0": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 2000], "obj_id": 1}]}"#,
    );
    write(
        &scene.join("scene_gt_info.json"),
        r#"{"0": [{"bbox_obj": [0, 0, 1, 1], "bbox_visib": [0, 0, 1, 1], "px_count_all": 1,
                   "px_count_valid": 1, "px_count_visib": 1, "visib_fract": 1.0}]}"#,
    );
    write(
        &root.join("test_targets_bop19.json"),
        r#"[{"scene_id": 1, "im_id": 0, "obj_id": 1, "inst_count": 1}]"#,
    );
    Dataset::open(root).unwrap()
}

/// One estimate: the ground truth moved by `shift_m`.
fn evaluate_shift(dataset: &Dataset, shift_m: Vector3<f64>, metrics: &[Metric]) -> Report {
    let gt = gt_pose();
    let estimate = ResultRow {
        scene_id: 1,
        im_id: 0,
        obj_id: 1,
        score: 1.0,
        cam_from_obj: Se3::new(gt.rotation, gt.translation + shift_m),
        time_s: None,
    };
    let split = dataset.split("test").unwrap();
    let targets = dataset.targets_bop19().unwrap();
    evaluate(
        dataset,
        &split,
        &[estimate],
        &targets,
        &EvalOptions::bop19(metrics),
    )
    .unwrap()
}

/// The premise of the exact cases: the files read back to exactly these numbers.
#[test]
fn the_dataset_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = tiny_dataset(dir.path(), 640);
    assert_eq!(dataset.eval_model(1).unwrap().vertices_m, POINTS_M);
    assert_eq!(dataset.models_info().unwrap()[&1].diameter_m, DIAMETER_M);
    let split = dataset.split("test").unwrap();
    let scene = split.scene(1).unwrap();
    assert_eq!(scene.frame(0).unwrap().gt[0].cam_from_obj, gt_pose());
}

#[test]
fn the_ground_truth_pose_scores_one() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = tiny_dataset(dir.path(), 640);
    let report = evaluate_shift(&dataset, Vector3::zeros(), &Metric::ALL);
    let s = report.overall;
    assert_eq!(s.n, 1);
    assert_eq!(
        [
            s.ad,
            s.re5,
            s.re5_te1cm,
            s.mssd,
            s.mspd,
            s.ar_mssd,
            s.ar_mspd
        ],
        [Some(1.0); 7]
    );
    // No depth/ folder: VSD and with it AR are skipped.
    assert_eq!((s.ar_vsd, s.ar), (None, None));
    assert!(report.missing_depth.is_some());
    assert_eq!(report.objects[&1], s);
}

#[test]
fn add_at_exactly_a_tenth_of_the_diameter_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = tiny_dataset(dir.path(), 640);
    // A shift along x moves every point by exactly its length:
    // ADD = MSSD = 0.125 m = 0.1·d.
    let tenth = 0.1 * DIAMETER_M;
    assert_eq!(tenth, 0.125);
    let model = ModelPoints::new(1, &POINTS_M).unwrap();
    let gt = gt_pose();
    let est = Se3::new(gt.rotation, gt.translation + Vector3::x() * tenth);
    assert_eq!(model.add(&est, &gt.into()), tenth);

    let metrics = [Metric::Ad, Metric::Mssd];
    let at = |shift: f64| evaluate_shift(&dataset, Vector3::x() * shift, &metrics).overall;
    let hair = 1e-9;
    // Below: right. At and beyond: wrong.
    assert_eq!(at(tenth - hair).ad, Some(1.0));
    assert_eq!(at(tenth).ad, Some(0.0));
    assert_eq!(at(tenth + hair).ad, Some(0.0));
    // MSSD's grid 0.05, 0.10, ..., 0.50 has 0.1 in it, strictly too: below,
    // 9 of 10 thresholds are met; at 0.1·d only the 8 from 0.15 on.
    assert_relative_eq!(at(tenth - hair).ar_mssd.unwrap(), 0.9, epsilon = 1e-12);
    assert_relative_eq!(at(tenth).ar_mssd.unwrap(), 0.8, epsilon = 1e-12);
    assert_eq!(at(tenth).mssd, Some(1.0));
}

#[test]
fn a_translation_of_exactly_one_centimetre_fails_re5_te1cm() {
    let dir = tempfile::tempdir().unwrap();
    let dataset = tiny_dataset(dir.path(), 640);
    let at = |shift: f64| evaluate_shift(&dataset, Vector3::x() * shift, &[Metric::Rete]).overall;
    assert_eq!(
        (at(0.0099).re5, at(0.0099).re5_te1cm),
        (Some(1.0), Some(1.0))
    );
    assert_eq!((at(0.01).re5, at(0.01).re5_te1cm), (Some(1.0), Some(0.0)));
}

#[test]
fn mspd_is_scaled_to_an_image_640_pixels_wide() {
    // A 5 cm shift along x moves the projection of a point at depth Z by
    // 400·0.05/Z px; the largest is (0, 0, −0.5)'s at Z = 1.5: 13.33 px.
    let shift = Vector3::x() * 0.05;
    let gt = gt_pose();
    let est = Se3::new(gt.rotation, gt.translation + shift);
    let model = ModelPoints::new(1, &POINTS_M).unwrap();
    let mut mspds = Vec::new();
    for width_px in [640, 1280] {
        let dir = tempfile::tempdir().unwrap();
        let dataset = tiny_dataset(dir.path(), width_px);
        let frame_intrinsics = dataset
            .split("test")
            .unwrap()
            .scene(1)
            .unwrap()
            .frame(0)
            .unwrap()
            .intrinsics;
        let mspd_px = model.mspd(&est, &gt.into(), &frame_intrinsics, &[Se3::identity()]);
        assert_relative_eq!(mspd_px, FOCAL_PX * 0.05 / 1.5, epsilon = 1e-9);
        mspds.push(evaluate_shift(&dataset, shift, &[Metric::Mspd]).overall);
    }
    // 640 px wide: 13.33 px counts as it is: wrong at 5 and 10 px, right
    // at 15..50 px.
    assert_eq!(mspds[0].mspd, Some(0.0));
    assert_relative_eq!(mspds[0].ar_mspd.unwrap(), 0.8, epsilon = 1e-12);
    // 1280 px wide: scaled by 640/1280 to 6.67 px: right from 10 px on.
    assert_eq!(mspds[1].mspd, Some(1.0));
    assert_relative_eq!(mspds[1].ar_mspd.unwrap(), 0.9, epsilon = 1e-12);
}
