//! `gs2pose run --coarse templates` end to end on the real frames that
//! `assets/lmo` ships: the coarse pose from the shipped models' template
//! banks alone (no trained net), every target of the chosen objects gets a
//! row, the log has each target's distinct hypotheses, `eval` scores it;
//! `--coarse posenet` without a net says what is missing.

use std::path::Path;

mod common;

use common::{fresh_dir, gs2pose, gs2pose_output, path_arg as s};

const OBJECTS: [u32; 2] = [1, 5];

#[test]
fn coarse_templates_runs_on_the_shipped_frames() {
    let dir = fresh_dir("coarse_templates");
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets");
    // A copy of the models and their banks: a bank that has to be rebuilt
    // lands here, not in assets/.
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    for obj_id in OBJECTS {
        for ext in ["ply", "templates"] {
            let name = format!("obj_{obj_id:06}.{ext}");
            if assets.join("models/lmo").join(&name).is_file() {
                std::fs::copy(assets.join("models/lmo").join(&name), models.join(&name)).unwrap();
            }
        }
    }
    let csv = dir.join("gs2pose_lmo-test.csv");
    let log = dir.join("log.jsonl");
    let dataset = assets.join("lmo");
    let objects = "1,5";
    gs2pose([
        "run", "--dataset", s(&dataset), "--models", s(&models), "--init", "coarse", "--coarse", "templates", "--coarse-starts", "4",
        "--stages", "none", "--objects", objects, "--out", s(&csv), "--log", s(&log),
    ]);
    let records: Vec<serde_json::Value> =
        std::fs::read_to_string(&log).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let targets = bop::read_targets(&dataset.join("test_targets_bop19.json")).unwrap();
    let expected = targets.iter().filter(|t| OBJECTS.contains(&t.obj_id)).count();
    assert_eq!(records.len(), expected, "one record per target");
    for record in &records {
        assert_eq!(record["status"], "ok", "{record}");
        assert_eq!(record["starts"].as_array().unwrap().len(), 4, "{record}");
        assert!(record["final"]["t_mm"][2].as_f64().unwrap() > 100.0, "in front of the camera: {record}");
    }
    assert_eq!(bop::read_results(&csv).unwrap().len(), expected);
    gs2pose(["eval", "--dataset", s(&dataset), "--results", s(&csv), "--json", s(&dir.join("scores.json"))]);
    let scores: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("scores.json")).unwrap()).unwrap();
    for obj_id in OBJECTS {
        let n = targets.iter().filter(|t| t.obj_id == obj_id).map(|t| u64::from(t.inst_count)).sum::<u64>();
        assert_eq!(scores["objects"][obj_id.to_string()]["n"], n, "{scores}");
    }

    let output = gs2pose_output([
        "run", "--dataset", s(&dataset), "--models", s(&models), "--init", "coarse", "--coarse", "posenet", "--out", s(&dir.join("x.csv")),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("--coarse posenet needs --coarse-model FILE.onnx"), "{stderr}");
}

#[test]
fn templates_builds_a_bank_beside_the_model_once() {
    let dir = fresh_dir("templates_cmd");
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/lmo/obj_000001.ply");
    std::fs::copy(shipped, models.join("obj_000001.ply")).unwrap();
    let small = ["--template-views", "20", "--template-turns", "4"];
    let args = |extra: &[&'static str]| -> Vec<String> {
        ["templates", "--models", s(&models)].iter().chain(extra).map(|a| a.to_string()).collect()
    };
    let first = gs2pose(args(&small));
    let bank = models.join("obj_000001.templates");
    assert!(first.contains("80 rotations rendered"), "{first}");
    assert!(!first.contains("XDG_RUNTIME_DIR"), "the Vulkan loader's noise should be gone: {first}");
    let made = std::fs::metadata(&bank).unwrap().modified().unwrap();
    // The same model and options: the cached bank is kept.
    let again = gs2pose(args(&small));
    assert!(!again.contains("rendered"), "{again}");
    assert_eq!(std::fs::metadata(&bank).unwrap().modified().unwrap(), made);
    // Other options: rebuilt, and said so.
    let other = gs2pose(args(&["--template-views", "10", "--template-turns", "4"]));
    assert!(other.contains("other options; rebuilding") && other.contains("40 rotations rendered"), "{other}");

    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let output = gs2pose_output(["templates", "--models", s(&empty)]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("no obj_NNNNNN.ply model in it"), "{stderr}");
}
