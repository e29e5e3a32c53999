//! `gs2pose reconstruct` on a small synthetic BOP
//! dataset: named held-out frames are scored and reported by frame id and
//! never trained on; a held-out frame that gives no view is refused by name;
//! mesh views sample the object as its frames do (`--crop auto`).

mod common;

use std::path::{Path, PathBuf};

use common::{fresh_dir, gs2pose, gs2pose_output, lmo_model_subset, path_arg};

/// One synthetic scene of `frames` frames of LM-O's ape at 160x120, 350–450 mm away, no clutter;
/// `None` (the test skips) where the LM-O meshes are missing.
#[track_caller]
fn synthetic_ape(dir: &Path, frames: u32, seed: u64) -> Option<PathBuf> {
    let (models, dataset) = (lmo_model_subset(dir, &[1])?, dir.join("synthetic"));
    let (frames, seed) = (frames.to_string(), seed.to_string());
    gs2pose([
        "synth", "--models", path_arg(&models), "--out", path_arg(&dataset), "--objects", "1", "--scenes", "1", "--frames", &frames,
        "--seed", &seed, "--width", "160", "--height", "120", "--distance-mm", "350,450", "--clutter", "0",
    ]);
    Some(dataset)
}

#[test]
fn named_held_out_frames_are_reported_by_id_and_not_trained_on() {
    let dir = fresh_dir("reconstruct_held_out");
    let Some(dataset) = synthetic_ape(&dir, 4, 3) else { return };
    let list = dir.join("held_out.json");
    std::fs::write(&list, r#"[{"scene_id": 0, "im_id": 2}]"#).unwrap();
    let out = dir.join("obj_000001.ply");
    let base = ["reconstruct", "--dataset", path_arg(&dataset), "--obj-id", "1", "--iters", "20", "--visib-min", "0", "--init-gaussians", "500"];
    let log = gs2pose(base.iter().copied().chain(["--out", path_arg(&out), "--held-out-frames", path_arg(&list)]));
    assert!(log.contains("3 training views, 1 held out"), "{log}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap()).unwrap();
    assert_eq!(report["training"]["training_views"], 3, "{report}");
    let views = report["held_out"]["views"].as_array().unwrap();
    assert_eq!(views.len(), 1, "{report}");
    assert_eq!(views[0]["frame"], serde_json::json!({ "scene_id": 0, "im_id": 2 }), "{report}");
    // A model of the held-out frame's object, not just a score: 20
    // iterations from the mesh's samples gave IoU 0.86 (lavapipe).
    assert!(views[0]["silhouette_iou"].as_f64().unwrap() > 0.7, "{report}");

    std::fs::write(&list, r#"[{"scene_id": 0, "im_id": 7}]"#).unwrap();
    let failed = gs2pose_output(base.iter().copied().chain(["--out", path_arg(&dir.join("bad.ply")), "--held-out-frames", path_arg(&list)]));
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success(), "a held-out frame that does not exist was accepted");
    assert!(stderr.contains("image 7") && stderr.contains("held_out.json"), "{stderr}");
}

#[test]
fn mesh_views_sample_the_object_as_its_frames_do_unless_told_a_crop() {
    let dir = fresh_dir("reconstruct_mesh_sampling");
    let Some(dataset) = synthetic_ape(&dir, 3, 5) else { return };
    let mesh_views = |crop: &str| {
        let out = dir.join(format!("crop_{crop}.ply"));
        let log = gs2pose([
            "reconstruct", "--dataset", path_arg(&dataset), "--obj-id", "1", "--from-mesh", "--views", "4", "--held-out", "4",
            "--iters", "2", "--init-gaussians", "200", "--crop", crop, "--out", path_arg(&out),
        ]);
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap()).unwrap();
        (log, report["mesh_views"].clone())
    };
    // The LM-O camera at 160 px: fx 143 px, so 0.32–0.41 px/mm at 350–450 mm.
    let (log, auto) = mesh_views("auto");
    let s = auto["pixels_per_mm"].as_f64().unwrap();
    assert!((0.30..0.43).contains(&s) && log.contains("--crop auto"), "{auto} {log}");
    // 0.9 of the crop holds the ape's bounding sphere, a little wider than its 102 mm diameter.
    let crop = auto["crop_px"].as_f64().unwrap();
    assert!((1.0..1.3).contains(&(0.9 * crop / (s * 102.1))), "{auto}");
    let (_, fixed) = mesh_views("24");
    assert_eq!(fixed["crop_px"], 24, "{fixed}");
    let bad = gs2pose_output(["reconstruct", "--dataset", path_arg(&dataset), "--obj-id", "1", "--from-mesh", "--crop", "big", "--out", "x.ply"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("\"auto\""), "{bad:?}");
}
