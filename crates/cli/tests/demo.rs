//! `gs2pose demo`, the README's main command, on what `assets/` ships: both
//! of its passes score at least the README's tables less one target (of 16)
//! in each column, so a change that loses accuracy on real frames fails here.
//! About 8 minutes on lavapipe (2 cores).

use std::path::{Path, PathBuf};

mod common;

use common::{fresh_dir, gs2pose, path_arg as s};

/// The README's tables (the full pipeline at the defaults since
/// `--confident-lead`, three refined starts where the ranking is not clear;
/// the refiner alone at those of 0f1cbe3):
/// ADD(-S), R<5°, R<5° & t<1 cm, MSSD, MSPD.
const FULL_PIPELINE: [(&str, f64); 5] = [("ad", 1.0), ("re5", 0.875), ("re5_te1cm", 0.750), ("mssd", 0.938), ("mspd", 0.938)];
const REFINER_ALONE: [(&str, f64); 5] = [("ad", 1.0), ("re5", 0.812), ("re5_te1cm", 0.688), ("mssd", 1.0), ("mspd", 1.0)];

fn overall(json: &Path) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    v["overall"].clone()
}

#[test]
fn the_demo_scores_the_readmes_tables_within_one_target() {
    let out = fresh_dir("demo");
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets");
    gs2pose(["demo", "--assets", s(&assets), "--out", s(&out)]);
    for (name, table) in [("pipeline_coarse", FULL_PIPELINE), ("refine_gt_noise", REFINER_ALONE)] {
        let scores = overall(&out.join(format!("{name}_scores.json")));
        assert_eq!(scores["n"], 16, "{name}: {scores}");
        for (metric, readme) in table {
            let got = scores[metric].as_f64().unwrap();
            assert!(got >= readme - 1.0 / 16.0 - 1e-3, "{name}: {metric} {got:.3}, the README says {readme:.3}: {scores}");
        }
        let pngs = std::fs::read_dir(out.join(format!("vis_{name}"))).unwrap().count();
        assert_eq!(pngs, 2, "{name}: one overlay per image");
    }
}
