//! End to end through the binary on a CI-sized synthetic dataset: `synth`,
//! then `run` (GS-ICP from GT + 10°/25 mm, and no stage at all), then
//! `eval` of both CSVs: the registered poses pass ADD(-S), the starts fail.

use std::path::Path;

mod common;

use common::{fresh_dir, gs2pose, path_arg as s, two_frame_ape};

fn overall(json: &Path) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    assert!(v["objects"]["1"].is_object(), "{v}");
    v["overall"].clone()
}

#[test]
fn run_then_eval_on_a_synthetic_dataset() {
    let dir = fresh_dir("run_eval");
    let Some((data, gs)) = two_frame_ape(&dir, 3) else { return };

    let mut scores = Vec::new();
    for stages in ["icp", "none"] {
        let csv = dir.join(format!("{stages}.csv"));
        let vis = dir.join(format!("vis_{stages}"));
        gs2pose([
            "run", "--dataset", s(&data), "--models", s(&gs), "--init", "gt-noise:10,25,1", "--stages", stages, "--out", s(&csv),
            "--vis", s(&vis), "--log", s(&dir.join(format!("{stages}.jsonl"))),
        ]);
        let pngs = std::fs::read_dir(&vis).unwrap().count();
        assert_eq!(pngs, 2, "one overlay per image");
        let json = dir.join(format!("{stages}.json"));
        let table = gs2pose(["eval", "--dataset", s(&data), "--results", s(&csv), "--json", s(&json)]);
        eprintln!("--stages {stages}:\n{table}");
        scores.push(overall(&json));
    }
    let (icp, none) = (&scores[0], &scores[1]);
    assert_eq!(icp["n"], none["n"]);
    assert!(icp["n"].as_u64().unwrap() >= 2);
    assert_eq!(icp["ad"], 1.0, "GS-ICP registers every instance: {icp}");
    assert_eq!(icp["re5_te1cm"], 1.0, "{icp}");
    assert_eq!(none["ad"], 0.0, "starts 25 mm off fail ADD at 0.1·d (10.3 mm): {none}");
    assert_eq!(none["re5"], 0.0, "starts 10° off fail R < 5°: {none}");
    // Synthetic frames have depth: VSD and with it the BOP19 average recall exist.
    let ar = |v: &serde_json::Value| v["ar"].as_f64().unwrap();
    assert!(ar(icp) > ar(none) + 0.3, "AR {} vs {}", ar(icp), ar(none));
}
