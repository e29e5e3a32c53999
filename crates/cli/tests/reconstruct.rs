//! `gs2pose reconstruct` from the real-frame path, on a small synthetic BOP
//! dataset: named held-out frames are scored and reported by frame id and
//! never trained on; a held-out frame that gives no view is refused by name.

mod common;

use common::{fresh_dir, gs2pose, gs2pose_output, lmo_model_subset, path_arg};

#[test]
fn named_held_out_frames_are_reported_by_id_and_not_trained_on() {
    let dir = fresh_dir("reconstruct_held_out");
    let (models, dataset) = (lmo_model_subset(&dir, &[1]), dir.join("synthetic"));
    gs2pose([
        "synth", "--models", path_arg(&models), "--out", path_arg(&dataset), "--objects", "1", "--scenes", "1", "--frames", "4",
        "--seed", "3", "--width", "160", "--height", "120", "--distance-mm", "350,450", "--clutter", "0",
    ]);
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
    assert!(views[0]["silhouette_iou"].as_f64().unwrap() > 0.0, "{report}");

    std::fs::write(&list, r#"[{"scene_id": 0, "im_id": 7}]"#).unwrap();
    let failed = gs2pose_output(base.iter().copied().chain(["--out", path_arg(&dir.join("bad.ply")), "--held-out-frames", path_arg(&list)]));
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success(), "a held-out frame that does not exist was accepted");
    assert!(stderr.contains("image 7") && stderr.contains("held_out.json"), "{stderr}");
}
