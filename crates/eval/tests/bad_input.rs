//! Bad results, targets and datasets give errors that say what is wrong.

mod common;

use std::path::Path;

use bop::{Dataset, ResultRow, Target};
use common::{gt_results, lmo, lmo_root, run, NO_DEPTH};
use eval::{evaluate, read_targets, EvalError, EvalOptions, Metric};
use lie::{Se3, So3, Vector3};

/// LM-O and its first ground-truth row; `None` (the test skips) where LM-O
/// is missing.
#[track_caller]
fn first_row() -> Option<(common::Lmo, ResultRow)> {
    let lmo = lmo()?;
    let row = gt_results(&lmo, |_, gt| *gt)[0];
    Some((lmo, row))
}

fn eval_err(
    lmo: &common::Lmo,
    results: &[ResultRow],
    targets: &[Target],
    metrics: &[Metric],
) -> EvalError {
    evaluate(
        &lmo.dataset,
        &lmo.split,
        results,
        targets,
        &EvalOptions::bop19(metrics),
    )
    .unwrap_err()
}

#[test]
fn an_object_the_dataset_lacks() {
    let Some((lmo, row)) = first_row() else { return };
    // LM-O has no object 2 (the benchvise is not annotated).
    let err = eval_err(
        &lmo,
        &[ResultRow { obj_id: 2, ..row }],
        &lmo.targets,
        &[Metric::Ad],
    );
    assert!(
        matches!(
            err,
            EvalError::UnknownObject {
                listed_in: "results",
                obj_id: 2,
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains("object 2 is not in models_info.json"),
        "{err}"
    );
    let target = Target {
        scene_id: 2,
        im_id: 8,
        obj_id: 2,
        inst_count: 1,
    };
    let err = eval_err(&lmo, &[], &[target], &[Metric::Ad]);
    assert!(
        matches!(
            err,
            EvalError::UnknownObject {
                listed_in: "targets",
                obj_id: 2,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn non_finite_scores_and_poses() {
    let Some((lmo, row)) = first_row() else { return };
    let err = eval_err(
        &lmo,
        &[ResultRow {
            score: f64::NAN,
            ..row
        }],
        &lmo.targets,
        &[Metric::Ad],
    );
    assert!(
        matches!(err, EvalError::NonFiniteEstimate { what: "score", .. }),
        "{err}"
    );
    let nan_t = Se3::new(So3::identity(), Vector3::new(0.0, f64::NAN, 1.0));
    let err = eval_err(
        &lmo,
        &[ResultRow {
            cam_from_obj: nan_t,
            ..row
        }],
        &lmo.targets,
        &[Metric::Ad],
    );
    assert!(
        matches!(
            err,
            EvalError::NonFiniteEstimate {
                what: "translation",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_nan_pose_in_a_csv_is_refused_when_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x_lmo-test.csv");
    std::fs::write(
        &path,
        "scene_id,im_id,obj_id,score,R,t,time\n2,8,1,0.9,1 0 0 0 1 0 0 0 1,nan 0 1000,0.1\n",
    )
    .unwrap();
    let err = bop::read_results(&path).unwrap_err();
    assert!(err.to_string().contains("x_lmo-test.csv"), "{err}");
}

#[test]
fn duplicate_rows_are_separate_estimates() {
    let Some(lmo) = lmo() else { return };
    let mut results = gt_results(&lmo, |_, gt| *gt);
    // Every row twice: with inst_count 1 one of each pair is evaluated and
    // matches; the other cannot add a second match.
    results.extend(results.clone());
    let report = run(&lmo, &results, &[Metric::Ad]);
    assert_eq!(report.overall.ad, Some(1.0));
}

#[test]
fn results_outside_the_targets_are_ignored() {
    let Some((lmo, row)) = first_row() else { return };
    // An image that is no target (LM-O's targets use every 2nd-ish frame).
    let stray = ResultRow {
        im_id: 100_000,
        ..row
    };
    let report = run(&lmo, &[stray], &[Metric::Ad]);
    assert_eq!(report.overall.ad, Some(0.0));
}

#[test]
fn duplicate_targets() {
    let Some((lmo, row)) = first_row() else { return };
    let mut targets = lmo.targets.clone();
    targets.push(targets[3]);
    let err = eval_err(&lmo, &[row], &targets, &[Metric::Ad]);
    assert!(matches!(err, EvalError::DuplicateTarget { .. }), "{err}");
}

#[test]
fn a_target_the_ground_truth_does_not_have() {
    let Some((lmo, row)) = first_row() else { return };
    let scene = lmo.split.scene(2).unwrap();
    // An image and an object of LM-O that is not annotated in it.
    let (im_id, obj_id) = scene
        .frames()
        .iter()
        .find_map(|f| {
            [1, 5, 6, 8, 9, 10, 11, 12]
                .into_iter()
                .find(|o| f.gt.iter().all(|g| g.obj_id != *o))
                .map(|o| (f.im_id, o))
        })
        .expect("some LM-O image lacks some object");
    let target = Target {
        scene_id: 2,
        im_id,
        obj_id,
        inst_count: 1,
    };
    let err = eval_err(&lmo, &[row], &[target], &[Metric::Ad]);
    assert!(matches!(err, EvalError::TargetWithoutGt { .. }), "{err}");
    // An image the scene does not have at all.
    let target = Target {
        scene_id: 2,
        im_id: 100_000,
        obj_id: 1,
        inst_count: 1,
    };
    let err = eval_err(&lmo, &[row], &[target], &[Metric::Ad]);
    assert!(err.to_string().contains("image 100000"), "{err}");
}

#[test]
fn vsd_is_skipped_on_a_split_without_depth_images() {
    let Some((lmo, row)) = first_row() else { return };
    let report = run(&lmo, &[row], &[Metric::Vsd, Metric::Mssd]);
    assert_eq!(
        report.missing_depth,
        Some(lmo.dataset.root().join("test/000002/depth"))
    );
    assert_eq!((report.overall.ar_vsd, report.overall.ar), (None, None));
    assert!(report.overall.ar_mssd.is_some());
}

#[test]
fn vsd_with_an_empty_depth_folder_is_skipped_naming_the_first_missing_image() {
    // LM-O with an empty depth/ folder: VSD is scored on the images that
    // have depth, here none, and the report names the first one missing
    // (`crates/cli/tests/faults.rs` has a split with some depth images).
    let Some(lmo_dir) = lmo_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    for file in [
        "models",
        "models_eval",
        "camera.json",
        "test_targets_bop19.json",
    ] {
        std::os::unix::fs::symlink(lmo_dir.join(file), root.join(file)).unwrap();
    }
    let scene = Path::new("test/000002");
    std::fs::create_dir_all(root.join(scene).join("depth")).unwrap();
    for file in ["scene_camera.json", "scene_gt.json", "scene_gt_info.json"] {
        std::os::unix::fs::symlink(lmo_dir.join(scene).join(file), root.join(scene).join(file))
            .unwrap();
    }
    let dataset = Dataset::open(root).unwrap();
    let split = dataset.split("test").unwrap();
    let targets = dataset.targets_bop19().unwrap();
    let report = evaluate(
        &dataset,
        &split,
        &[],
        &targets,
        &EvalOptions::bop19(&[Metric::Vsd, Metric::Mssd]),
    )
    .unwrap();
    // Images are evaluated in order of their id.
    let first_im_id = targets.iter().map(|t| t.im_id).min().unwrap();
    let first_image = root.join(scene).join(format!("depth/{first_im_id:06}.png"));
    assert_eq!(report.missing_depth, Some(first_image.clone()));
    assert_eq!((report.overall.ar_vsd, report.overall.ar), (None, None));
    assert_eq!(report.overall.ar_mssd, Some(0.0), "no estimate: MSSD is scored, all misses");
    let table = report.to_string();
    assert!(table.contains("VSD skipped") && table.contains(&first_image.display().to_string()), "{table}");
}

#[test]
fn ground_truth_without_scene_gt_info() {
    // LM-O without scene_gt_info.json: the valid instances cannot be chosen.
    let Some(lmo) = lmo_root() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    for folder in ["models", "models_eval"] {
        std::os::unix::fs::symlink(lmo.join(folder), root.join(folder)).unwrap();
    }
    std::fs::copy(lmo.join("camera.json"), root.join("camera.json")).unwrap();
    let scene = Path::new("test/000002");
    std::fs::create_dir_all(root.join(scene)).unwrap();
    for file in ["scene_camera.json", "scene_gt.json"] {
        std::fs::copy(lmo.join(scene).join(file), root.join(scene).join(file)).unwrap();
    }
    let dataset = Dataset::open(root).unwrap();
    let split = dataset.split("test").unwrap();
    let targets = read_targets(&lmo.join("test_targets_bop19.json")).unwrap();
    let err = evaluate(
        &dataset,
        &split,
        &[],
        &targets,
        &EvalOptions::bop19(&NO_DEPTH),
    )
    .unwrap_err();
    assert!(
        matches!(err, EvalError::MissingGtInfo { scene_id: 2, .. }),
        "{err}"
    );
}

#[test]
fn malformed_targets_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("targets.json");
    std::fs::write(&path, r#"[{"scene_id": 2, "im_id": 8, "obj_id": 1}]"#).unwrap();
    let err = read_targets(&path).unwrap_err();
    assert!(matches!(err, EvalError::TargetsFile { .. }), "{err}");
    assert!(err.to_string().contains("inst_count"), "{err}");
    let err = read_targets(&dir.path().join("none.json")).unwrap_err();
    assert!(matches!(err, EvalError::Io { .. }), "{err}");
}
