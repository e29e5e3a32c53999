//! `gs2pose.evaluate`: BOP scores of a results CSV, as bop_toolkit computes them.

use std::path::PathBuf;
use std::str::FromStr;

use eval::{EvalOptions, Metric, Scores};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{to_py_err, IntoPyResult};

/// Scores the BOP results CSV ``csv_path`` on the targets of the dataset at
/// ``dataset_path`` (its ``test_targets_bop19.json``, or ``targets_path``).
///
/// The CSV is bop_toolkit's: ``scene_id,im_id,obj_id,score,R,t,time``, R nine
/// row-major numbers and t three, in millimetres, separated by spaces.
/// ``metrics``: any of ``ad`` (ADD, ADD-S for symmetric objects, at 0.1·d),
/// ``rete`` (``re5``: rotation < 5°, ``re5_te1cm``: and translation < 1 cm),
/// ``mssd`` (``mssd`` at 0.2·d, ``ar_mssd``), ``mspd`` (``mspd`` at 10 px,
/// ``ar_mspd``), ``vsd`` (``ar_vsd``; skipped where the split has no depth
/// images); ``ar`` (AR_BOP19) is filled when all three averages are.
///
/// Returns what ``gs2pose eval --json`` writes, with integer object ids:
/// ``{"overall": scores, "objects": {obj_id: scores}}``, scores being
/// ``{"n": ground-truth instances, name: recall in [0, 1], ...}`` for the
/// computed names only.
#[pyfunction]
#[pyo3(signature = (dataset_path, csv_path, *, metrics = vec!["ad".to_owned(), "rete".to_owned(), "mssd".to_owned(), "mspd".to_owned(), "vsd".to_owned()], split = "test", targets_path = None))]
pub fn evaluate<'py>(
    py: Python<'py>,
    dataset_path: PathBuf,
    csv_path: PathBuf,
    metrics: Vec<String>,
    split: &str,
    targets_path: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let metrics = metrics
        .iter()
        .map(|name| Metric::from_str(name))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| to_py_err(&e))?;
    let report = py
        .detach(|| {
            let dataset = bop::Dataset::open(&dataset_path)?;
            let split = dataset.split(split)?;
            let targets = match &targets_path {
                Some(path) => eval::read_targets(path)?,
                None => dataset.targets_bop19()?,
            };
            let results = bop::read_results(&csv_path)?;
            eval::evaluate(
                &dataset,
                &split,
                &results,
                &targets,
                &EvalOptions::bop19(&metrics),
            )
        })
        .py()?;

    let objects = PyDict::new(py);
    for (obj_id, scores) in &report.objects {
        objects.set_item(obj_id, scores_dict(py, scores)?)?;
    }
    let out = PyDict::new(py);
    out.set_item("overall", scores_dict(py, &report.overall)?)?;
    out.set_item("objects", objects)?;
    Ok(out)
}

fn scores_dict<'py>(py: Python<'py>, scores: &Scores) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("n", scores.n)?;
    for (name, value) in scores.recalls() {
        if let Some(value) = value {
            dict.set_item(name, value)?;
        }
    }
    Ok(dict)
}
