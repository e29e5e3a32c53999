//! `gs2pose.PoseNet`: the Pose-Unet of the coarse stage (an ONNX file with
//! the `gs2pose.*` metadata), wrapping `pipeline::CoarseInit`, which runs it
//! and PnP + RANSAC on its NOCS image.

use std::path::PathBuf;

use pipeline::CoarseInit;
use pyo3::prelude::*;

use crate::arrays::MM_PER_M;
use crate::errors::IntoPyResult;

type Corner = (f64, f64, f64);

/// The Pose-Unet of the coarse stage: from a crop around the object's mask
/// it predicts a NOCS image (each pixel's point in the object's box), which
/// PnP + RANSAC turns into a pose. One net has a head per object it was
/// trained on (``object_ids``).
///
/// Load it with ``PoseNet.load(path)`` and pass it to
/// ``Estimator.estimate``. ONNX Runtime is loaded on first use from
/// ``ORT_DYLIB_PATH``, else from the ``onnxruntime`` package of the running
/// interpreter, else from the one ``python3`` imports (``pip install
/// onnxruntime==1.31.1``).
#[pyclass(module = "gs2pose", name = "PoseNet")]
pub struct PyPoseNet {
    pub(crate) coarse: CoarseInit,
    path: PathBuf,
}

#[pymethods]
impl PyPoseNet {
    /// Reads the ONNX file at ``path`` and checks its inputs, outputs and
    /// metadata. FileNotFoundError when there is no such file, ValueError
    /// when it is not a Pose-Unet export, RuntimeError when ONNX Runtime
    /// cannot be found or started.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        if let Some(library) = interpreter_runtime_library(py) {
            coarse::prefer_runtime_library(library);
        }
        let coarse = py.detach(|| CoarseInit::load(&path)).py()?;
        Ok(Self { coarse, path })
    }

    /// The ONNX file it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// BOP ids of the objects the net has a head for.
    #[getter]
    fn object_ids(&self) -> Vec<u32> {
        self.coarse.net.object_ids().to_vec()
    }

    /// Side in pixels of the square crop the net reads.
    #[getter]
    fn input_size(&self) -> u32 {
        self.coarse.net.input_size()
    }

    /// The box, (min, max) corners in the object's frame in mm, that the
    /// net's NOCS values of ``obj_id`` are normalised to; pass it as
    /// ``Renderer.render(..., nocs_box=...)`` to render what the net should
    /// predict. None for an object the net does not know.
    fn nocs_box(&self, obj_id: u32) -> Option<(Corner, Corner)> {
        let mm = |v: &nalgebra::Vector3<f64>| (v.x * MM_PER_M, v.y * MM_PER_M, v.z * MM_PER_M);
        self.coarse
            .net
            .nocs_box(obj_id)
            .map(|b| (mm(&b.min_m), mm(&b.max_m)))
    }

    fn __repr__(&self) -> String {
        format!(
            "PoseNet({}, objects {:?}, {}×{} input)",
            self.path.display(),
            self.coarse.net.object_ids(),
            self.coarse.net.input_size(),
            self.coarse.net.input_size()
        )
    }
}

/// The ONNX Runtime library of the ``onnxruntime`` package this interpreter
/// imports (a virtual environment's, say, where ``python3`` on ``PATH`` may
/// be another Python); None when it has none.
fn interpreter_runtime_library(py: Python<'_>) -> Option<PathBuf> {
    let file: PathBuf = py.import("onnxruntime").ok()?.getattr("__file__").ok()?.extract().ok()?;
    coarse::runtime_library_in(file.parent()?).ok()
}
