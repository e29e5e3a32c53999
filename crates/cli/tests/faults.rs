//! Faults a user meets on real runs, through the binary on a CI-sized
//! synthetic dataset: another method's CSV with a NaN row, a second run on
//! the same output, and a split whose depth images cover only some frames.

use std::path::{Path, PathBuf};

mod common;

use common::{fresh_dir, gs2pose, gs2pose_output, path_arg as s, two_frame_ape};

/// [`two_frame_ape`] in a fresh folder `name`.
fn dataset(name: &str) -> Option<(PathBuf, PathBuf, PathBuf)> {
    let dir = fresh_dir(name);
    let (data, gs) = two_frame_ape(&dir, 5)?;
    Some((dir, data, gs))
}

/// The ground truth of every instance as a results CSV.
fn gt_csv(data: &Path, csv: &Path) -> Vec<bop::ResultRow> {
    let dataset = bop::Dataset::open(data).unwrap();
    let split = dataset.split("test").unwrap();
    let mut rows = Vec::new();
    for scene in split.scenes() {
        for frame in scene.unwrap().frames() {
            for gt in &frame.gt {
                let (scene_id, im_id, obj_id) = (frame.scene_id, frame.im_id, gt.obj_id);
                rows.push(bop::ResultRow { scene_id, im_id, obj_id, score: 1.0, cam_from_obj: gt.cam_from_obj, time_s: None });
            }
        }
    }
    bop::write_results(csv, &rows).unwrap();
    rows
}

#[test]
fn a_nan_row_of_an_init_csv_fails_its_target_alone_and_the_exit_status_says_so() {
    let Some((dir, data, gs)) = dataset("faults_nan_row") else { return };
    let init = dir.join("other_method.csv");
    let rows = gt_csv(&data, &init);
    assert_eq!(rows.len(), 2, "one ape per frame");
    // The second image's row as another method might write it.
    let text = std::fs::read_to_string(&init).unwrap();
    let bad = rows[1];
    let kept: Vec<&str> = text.lines().filter(|l| !l.starts_with(&format!("{},{},", bad.scene_id, bad.im_id))).collect();
    let nan_row = format!("{},{},{},1,nan 0 0 0 1 0 0 0 1,0 0 600,-1", bad.scene_id, bad.im_id, bad.obj_id);
    std::fs::write(&init, kept.join("\n") + "\n" + &nan_row + "\n").unwrap();

    let out = dir.join("out.csv");
    let log = dir.join("log.jsonl");
    let output = gs2pose_output([
        "run", "--dataset", s(&data), "--models", s(&gs), "--init", &format!("csv:{}", s(&init)), "--stages", "none",
        "--out", s(&out), "--log", s(&log),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "some targets failed: exit status 3\n{stderr}");
    assert!(stderr.contains("1 instances estimated, 1 failed"), "{stderr}");
    // No terminal here: a line per image instead of the bar.
    assert!(stderr.contains("run: 1/2 images") && stderr.contains("run: 2/2 images 1 ok, 1 failed"), "{stderr}");
    assert!(stderr.contains(&format!("image {} object 1", bad.im_id)) && stderr.contains("non-finite"), "{stderr}");
    let written = bop::read_results(&out).unwrap();
    assert_eq!(written.len(), 1, "the good row's target was estimated");
    assert_eq!((written[0].scene_id, written[0].im_id), (rows[0].scene_id, rows[0].im_id));
    let records: Vec<serde_json::Value> =
        std::fs::read_to_string(&log).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let failed: Vec<&serde_json::Value> = records.iter().filter(|r| r["status"] == "failed").collect();
    assert_eq!(failed.len(), 1, "{records:?}");
    assert_eq!(failed[0]["im_id"], bad.im_id);
    let reason = failed[0]["error"].as_str().unwrap();
    assert!(reason.contains("other_method.csv") && reason.contains("line 3") && reason.contains("non-finite"), "{reason}");

    // A CSV whose ids do not parse names no target: the file is refused.
    std::fs::write(&init, "scene_id,im_id,obj_id,score,R,t,time\nx,0,1,1,1 0 0 0 1 0 0 0 1,0 0 600,-1\n").unwrap();
    let output = gs2pose_output(["run", "--dataset", s(&data), "--models", s(&gs), "--init", &format!("csv:{}", s(&init)), "--out", s(&dir.join("o2.csv"))]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("other_method.csv:2") && stderr.contains("scene_id `x`"), "{stderr}");
}

#[test]
fn a_second_run_on_the_same_output_is_refused_while_the_first_writes() {
    let Some((dir, data, gs)) = dataset("faults_lock") else { return };
    let out = dir.join("out.csv");
    // The lock is the file's: this process holding it stands for a first run.
    let first = bop::ResultsWriter::append(&out).unwrap();
    let args = ["run", "--dataset", s(&data), "--models", s(&gs), "--init", "gt-noise:0,0", "--stages", "none", "--out", s(&out)];
    let output = gs2pose_output(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("another process is writing this file"), "{stderr}");
    assert!(bop::read_results(&out).unwrap().is_empty(), "the refused run wrote nothing");
    drop(first);
    gs2pose(args);
    assert_eq!(bop::read_results(&out).unwrap().len(), 2);
    // Run again: both images are done, nothing is written twice.
    gs2pose(args);
    assert_eq!(bop::read_results(&out).unwrap().len(), 2);
}

#[test]
fn eval_scores_vsd_on_the_images_with_depth_and_the_rest_everywhere() {
    let Some((dir, data, _)) = dataset("faults_partial_depth") else { return };
    let csv = dir.join("gt.csv");
    gt_csv(&data, &csv);
    let scene_dir = std::fs::read_dir(data.join("test")).unwrap().next().unwrap().unwrap().path();
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(scene_dir.join("depth")).unwrap().map(|e| e.unwrap().path()).collect();
    pngs.sort();
    assert_eq!(pngs.len(), 2);
    std::fs::remove_file(&pngs[1]).unwrap();
    let json = dir.join("scores.json");
    let table = gs2pose(["eval", "--dataset", s(&data), "--results", s(&csv), "--json", s(&json)]);
    assert!(table.contains("VSD on 1 of 2 images") && table.contains(pngs[1].file_name().unwrap().to_str().unwrap()), "{table}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let overall = &v["overall"];
    // The ground truth itself: every metric is perfect on the targets it is computed on.
    assert_eq!(overall["n"], 2, "{overall}");
    for key in ["ad", "mssd", "mspd", "ar_vsd"] {
        assert_eq!(overall[key], 1.0, "{key}: {overall}");
    }
}
