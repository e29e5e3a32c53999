//! Shared by the LM-O tests: the dataset and results made from its ground truth.

// Each test binary uses a different part of this.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use bop::{Dataset, ResultRow, Scene, Split, Target};
use eval::{evaluate, EvalOptions, Metric, Report};
use lie::Se3;

/// The LM-O copy of the test data folder; `None` (the test skips) where it
/// is missing.
#[track_caller]
pub fn lmo_root() -> Option<PathBuf> {
    testdata::require("lmo")
}

pub struct Lmo {
    pub dataset: Dataset,
    pub split: Split,
    pub targets: Vec<Target>,
}

/// LM-O opened; `None` as [`lmo_root`].
#[track_caller]
pub fn lmo() -> Option<Lmo> {
    let dataset = Dataset::open(lmo_root()?).expect("LM-O opens");
    let split = dataset.split("test").expect("LM-O has a test split");
    let targets = dataset
        .targets_bop19()
        .expect("LM-O has test_targets_bop19.json");
    Some(Lmo {
        dataset,
        split,
        targets,
    })
}

/// One row per ground-truth instance of every target object, score 1,
/// with the pose changed by `perturb(obj_id, gt_pose)`.
pub fn gt_results(lmo: &Lmo, mut perturb: impl FnMut(u32, &Se3) -> Se3) -> Vec<ResultRow> {
    let scenes: BTreeMap<u32, Scene> = lmo
        .split
        .scenes()
        .map(|s| s.map(|s| (s.scene_id, s)))
        .collect::<Result<_, _>>()
        .unwrap();
    let mut rows = Vec::new();
    for target in &lmo.targets {
        let frame = scenes[&target.scene_id].frame(target.im_id).unwrap();
        for gt in frame.gt.iter().filter(|g| g.obj_id == target.obj_id) {
            rows.push(ResultRow {
                scene_id: target.scene_id,
                im_id: target.im_id,
                obj_id: target.obj_id,
                score: 1.0,
                cam_from_obj: perturb(gt.obj_id, &gt.cam_from_obj),
                time_s: None,
            });
        }
    }
    rows
}

/// The metrics that need no depth images (LM-O's copy has none).
pub const NO_DEPTH: [Metric; 4] = [Metric::Ad, Metric::Rete, Metric::Mssd, Metric::Mspd];

pub fn run(lmo: &Lmo, results: &[ResultRow], metrics: &[Metric]) -> Report {
    evaluate(
        &lmo.dataset,
        &lmo.split,
        results,
        &lmo.targets,
        &EvalOptions::bop19(metrics),
    )
    .expect("evaluation runs")
}
