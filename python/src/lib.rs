//! The gs2pose Python module: thin wrappers over the workspace crates with
//! numpy arrays in and out. Each submodule wraps one crate; `arrays` and
//! `errors` are the shared conversions. Calls that read files, render or
//! evaluate release the GIL.

use pyo3::prelude::*;

mod arrays;
mod dataset;
mod errors;
mod estimate;
mod evaluate;
mod model;
mod posenet;
mod renderer;
mod runner;

/// 6D object pose estimation with 3D Gaussian Splatting models.
///
/// GaussianModel: 3DGS models (INRIA PLY), Renderer: the GPU splatting
/// renderer, PoseNet: the Pose-Unet of the coarse stage (ONNX), Estimator:
/// the pose of one target, from the PoseNet's coarse pose (estimate) or a
/// given one (refine), through GS-ICP and the GS-refiner (millimetres),
/// NoPoseError: the coarse stage found no pose, BopDataset: BOP frames,
/// ground truth and targets (depth and translations in millimetres),
/// evaluate: BOP scores of a results CSV, DatasetRunner: `gs2pose run` in
/// this process over chosen images of a split (what `gs2pose.distributed`
/// runs in each worker).
///
/// The native part of the `gs2pose` package, which re-exports it
/// (python/gs2pose/__init__.py).
#[pymodule]
#[pyo3(name = "_gs2pose")]
fn gs2pose(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<model::PyGaussianModel>()?;
    m.add_class::<renderer::PyRenderer>()?;
    m.add_class::<posenet::PyPoseNet>()?;
    m.add_class::<estimate::PyEstimator>()?;
    m.add("NoPoseError", m.py().get_type::<errors::NoPoseError>())?;
    m.add_class::<dataset::PyBopDataset>()?;
    m.add_class::<dataset::PyFrame>()?;
    m.add_class::<dataset::PyGtInstance>()?;
    m.add_class::<dataset::PyTarget>()?;
    m.add_class::<dataset::FrameIterator>()?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    m.add_class::<runner::PyDatasetRunner>()?;
    m.add_function(wrap_pyfunction!(runner::run_plan, m)?)?;
    m.add_function(wrap_pyfunction!(runner::run_flags, m)?)?;
    m.add_function(wrap_pyfunction!(runner::run_help, m)?)?;
    Ok(())
}
