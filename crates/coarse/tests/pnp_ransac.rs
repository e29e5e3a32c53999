//! PnP + RANSAC on exact NOCS images of a real LM-O model.

mod common;

use coarse::{estimate_coarse, select_correspondences, CoarseError, CoarseOptions, CorrespondenceOptions, RansacOptions};
use common::{ape_scene, corrupt, pose_error};

/// No filtering: RANSAC alone must reject the corrupted pixels.
fn unfiltered() -> CoarseOptions {
    CoarseOptions {
        correspondences: CorrespondenceOptions { min_confidence: 0.0, min_brightness: 0.0, max_gradient: None, max_correspondences: 4000 },
        ransac: RansacOptions { inlier_threshold_px: 3.0, ..RansacOptions::default() },
    }
}

#[test]
fn clean_nocs_gives_the_exact_pose() {
    let Some(scene) = ape_scene() else { return };
    assert!(scene.mask.count() > 2000, "the object covers {} pixels", scene.mask.count());
    let pose = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &unfiltered()).expect("pose");
    let (rot_deg, trans_m) = pose_error(&pose.best.cam_from_obj, &scene.cam_from_obj);
    assert!(rot_deg < 1e-4 && trans_m < 1e-6, "error {rot_deg}° {trans_m} m");
    assert!(pose.best.inlier_ratio > 0.999, "inlier ratio {}", pose.best.inlier_ratio);
    assert!(pose.best.reprojection_rms_px < 1e-3, "rms {} px", pose.best.reprojection_rms_px);
}

#[test]
fn half_outliers_are_rejected() {
    let Some(mut scene) = ape_scene() else { return };
    let corrupted = corrupt(&mut scene, 0.5, 7);
    let total = scene.mask.count();
    assert!((corrupted as f64 / total as f64 - 0.5).abs() < 0.05);
    let pose = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &unfiltered()).expect("pose");
    let (rot_deg, trans_m) = pose_error(&pose.best.cam_from_obj, &scene.cam_from_obj);
    assert!(rot_deg < 1.0 && trans_m < 0.002, "error {rot_deg}° {trans_m} m");
    // Random NOCS values almost never reproject within 3 px, so the inliers
    // are the clean half.
    assert!((pose.best.inlier_ratio - 0.5).abs() < 0.05, "inlier ratio {}", pose.best.inlier_ratio);
    // The few random values that land within the threshold by chance keep
    // the RMS above zero.
    assert!(pose.best.reprojection_rms_px < 0.5, "rms {} px", pose.best.reprojection_rms_px);
}

/// The defaults (wider inlier threshold, gradient filter only) on the same
/// half-corrupted image.
#[test]
fn half_outliers_are_rejected_with_the_defaults() {
    let Some(mut scene) = ape_scene() else { return };
    corrupt(&mut scene, 0.5, 7);
    let pose = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &CoarseOptions::default()).expect("pose");
    let (rot_deg, trans_m) = pose_error(&pose.best.cam_from_obj, &scene.cam_from_obj);
    assert!(rot_deg < 1.0 && trans_m < 0.002, "error {rot_deg}° {trans_m} m");
    // 8 px lets a few more random values in than 3 px, not many.
    assert!(pose.best.inlier_ratio > 0.4 && pose.best.inlier_ratio < 0.6, "inlier ratio {}", pose.best.inlier_ratio);
}

#[test]
fn the_reference_filters_keep_enough_clean_pixels() {
    let Some(scene) = ape_scene() else { return };
    let all = CorrespondenceOptions { max_correspondences: usize::MAX, ..unfiltered().correspondences };
    let filtered = CorrespondenceOptions { max_correspondences: usize::MAX, ..CorrespondenceOptions::reference() };
    let count = |options| select_correspondences(&scene.nocs, &scene.mask, &scene.model_box, &options).expect("correspondences").len();
    let (kept, total) = (count(filtered), count(all));
    assert_eq!(total, scene.mask.count());
    // The defaults' gradient filter drops the silhouette only.
    let defaults = count(CorrespondenceOptions { max_correspondences: usize::MAX, ..CorrespondenceOptions::default() });
    assert!(defaults > kept && defaults > total * 3 / 4, "defaults keep {defaults}, the reference filters {kept}, of {total}");
    // Brightness drops the dark part of the box, the gradient the silhouette.
    assert!(kept > 100 && kept < total * 9 / 10, "{kept} of {total} kept");
    let reference = CoarseOptions { correspondences: CorrespondenceOptions::reference(), ..unfiltered() };
    let pose = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &reference).expect("pose");
    let (rot_deg, trans_m) = pose_error(&pose.best.cam_from_obj, &scene.cam_from_obj);
    assert!(rot_deg < 1e-3 && trans_m < 1e-5, "error {rot_deg}° {trans_m} m");
}

#[test]
fn the_same_seed_gives_the_same_pose() {
    let Some(mut scene) = ape_scene() else { return };
    corrupt(&mut scene, 0.6, 3);
    let options = unfiltered();
    let a = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &options).expect("pose");
    let b = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &options).expect("pose");
    assert_eq!(a, b);
}

#[test]
fn alternatives_are_distinct_from_the_best() {
    let Some(mut scene) = ape_scene() else { return };
    corrupt(&mut scene, 0.5, 11);
    let mut options = unfiltered();
    options.ransac.num_hypotheses = 4;
    options.ransac.min_inliers = 10;
    let pose = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &options).expect("pose");
    assert!(pose.alternatives.len() <= 3);
    for alt in &pose.alternatives {
        assert!(alt.inlier_count <= pose.best.inlier_count);
        let (rot_deg, trans_m) = pose_error(&alt.cam_from_obj, &pose.best.cam_from_obj);
        assert!(rot_deg >= 1e-6 || trans_m >= 1e-9, "an alternative repeats the best pose");
    }
}

#[test]
fn an_empty_mask_is_an_error() {
    let Some(mut scene) = ape_scene() else { return };
    scene.mask.inside.iter_mut().for_each(|m| *m = false);
    let err = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &unfiltered()).unwrap_err();
    assert!(matches!(err, CoarseError::EmptyMask), "{err}");
}

#[test]
fn too_few_pixels_is_an_error() {
    let Some(mut scene) = ape_scene() else { return };
    let first: Vec<usize> = scene.mask.inside.iter().enumerate().filter(|(_, &m)| m).map(|(i, _)| i).take(3).collect();
    scene.mask.inside.iter_mut().for_each(|m| *m = false);
    first.iter().for_each(|&i| scene.mask.inside[i] = true);
    let err = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &unfiltered()).unwrap_err();
    assert!(matches!(err, CoarseError::TooFewCorrespondences { found: 3, .. }), "{err}");
}

#[test]
fn pure_noise_fails_ransac() {
    let Some(mut scene) = ape_scene() else { return };
    corrupt(&mut scene, 1.0, 5);
    let mut options = unfiltered();
    options.ransac.min_inliers = 200;
    options.ransac.max_iterations = 200;
    let err = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &options).unwrap_err();
    assert!(matches!(err, CoarseError::RansacFailed { .. }), "{err}");
}

#[test]
fn a_mask_of_the_wrong_size_is_an_error() {
    let Some(mut scene) = ape_scene() else { return };
    scene.mask.width -= 1;
    let err = estimate_coarse(&scene.nocs, &scene.mask, &scene.intrinsics, &scene.model_box, &unfiltered()).unwrap_err();
    assert!(matches!(err, CoarseError::ShapeMismatch { what: "mask", .. }), "{err}");
}
