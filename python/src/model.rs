//! `gs2pose.GaussianModel`: a 3DGS object model, read from and written to
//! INRIA PLY files, built from and read out as numpy arrays.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use splat::model::sh_coeffs_for_degree;
use splat::GaussianModel;

use crate::arrays::{f32_array, python_shape, to_numpy, Dim};
use crate::errors::IntoPyResult;

/// Tells models apart so that a `Renderer` uploads each one once. A model
/// cannot change after it is built, so equal ids mean equal parameters.
static NEXT_MODEL_ID: AtomicU64 = AtomicU64::new(0);

/// A 3D Gaussian Splatting model in its own (object) frame, in model units.
///
/// Arrays are float32, one row per Gaussian: ``means`` (N, 3),
/// ``log_scales`` (N, 3) natural-log standard deviations, ``rotations``
/// (N, 4) quaternions (w, x, y, z), not necessarily unit, ``opacity_logits``
/// (N,) with opacity = sigmoid(logit), and ``sh`` (N, K, 3) RGB spherical
/// harmonics coefficients, K = (degree + 1)² for SH degree 0 to 3, k = 0
/// being the DC term (INRIA's ``f_dc``).
///
/// A model is immutable: the properties return copies, and a changed model
/// is built anew from arrays.
#[pyclass(frozen, module = "gs2pose", name = "GaussianModel")]
pub struct PyGaussianModel {
    pub(crate) model: GaussianModel,
    pub(crate) id: u64,
    /// The file it was loaded from: where its template bank is cached.
    pub(crate) path: Option<PathBuf>,
}

impl PyGaussianModel {
    fn wrap(model: GaussianModel, path: Option<PathBuf>) -> Self {
        Self {
            model,
            id: NEXT_MODEL_ID.fetch_add(1, Ordering::Relaxed),
            path,
        }
    }
}

#[pymethods]
impl PyGaussianModel {
    /// Builds a model from float32 arrays (see the class docstring) and
    /// checks it: equal N everywhere, K one of 1, 4, 9, 16, finite values,
    /// no zero quaternion. Raises ValueError naming the bad argument.
    #[new]
    fn new(
        means: &Bound<'_, PyAny>,
        log_scales: &Bound<'_, PyAny>,
        rotations: &Bound<'_, PyAny>,
        opacity_logits: &Bound<'_, PyAny>,
        sh: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (means, means_shape) = f32_array("means", means, &[Dim::Any("N"), Dim::Is(3)])?;
        let n = means_shape[0];
        let (log_scales, log_scales_shape) =
            f32_array("log_scales", log_scales, &[Dim::Any("N"), Dim::Is(3)])?;
        let (rotations, rotations_shape) =
            f32_array("rotations", rotations, &[Dim::Any("N"), Dim::Is(4)])?;
        let (opacity_logits, opacity_shape) =
            f32_array("opacity_logits", opacity_logits, &[Dim::Any("N")])?;
        let (sh, sh_shape) = f32_array("sh", sh, &[Dim::Any("N"), Dim::Any("K"), Dim::Is(3)])?;
        for (name, shape) in [
            ("log_scales", &log_scales_shape),
            ("rotations", &rotations_shape),
            ("opacity_logits", &opacity_shape),
            ("sh", &sh_shape),
        ] {
            if shape[0] != n {
                return Err(PyValueError::new_err(format!(
                    "{name} has {} Gaussians (shape {}), means has {n}",
                    shape[0],
                    python_shape(shape)
                )));
            }
        }
        let k = sh_shape[1];
        let sh_degree = (0..=3)
            .find(|&d| sh_coeffs_for_degree(d) == k)
            .ok_or_else(|| {
                PyValueError::new_err(format!(
                    "sh has K = {k} coefficients per channel; K must be 1, 4, 9 or 16 (SH degree 0 to 3)"
                ))
            })?;
        let model = GaussianModel::new(
            triples(means),
            triples(log_scales),
            rotations
                .chunks_exact(4)
                .map(|q| [q[0], q[1], q[2], q[3]])
                .collect(),
            opacity_logits,
            sh_degree,
            triples(sh),
        )
        .py()?;
        Ok(Self::wrap(model, None))
    }

    /// Reads an INRIA 3DGS PLY file (SH degree 0 to 3).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let model = py.detach(|| GaussianModel::load_ply(&path)).py()?;
        Ok(Self::wrap(model, Some(path)))
    }

    /// Writes the model as an INRIA 3DGS PLY file (binary little-endian),
    /// readable by the standard viewers.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.model.save_ply(&path)).py()
    }

    /// (N, 3) float32: the Gaussians' centres.
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_numpy(
            py,
            (self.model.len(), 3),
            self.model.means.as_flattened().to_vec(),
        )
    }

    /// (N, 3) float32: natural log of the standard deviations along each
    /// Gaussian's own axes.
    #[getter]
    fn log_scales<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_numpy(
            py,
            (self.model.len(), 3),
            self.model.log_scales.as_flattened().to_vec(),
        )
    }

    /// (N, 4) float32: quaternions (w, x, y, z).
    #[getter]
    fn rotations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        to_numpy(
            py,
            (self.model.len(), 4),
            self.model.rotations.as_flattened().to_vec(),
        )
    }

    /// (N,) float32: opacity logits, opacity = sigmoid(logit).
    #[getter]
    fn opacity_logits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        to_numpy(py, self.model.len(), self.model.opacity_logits.clone())
    }

    /// (N, K, 3) float32: SH coefficients, K = (sh_degree + 1)².
    #[getter]
    fn sh<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let k = self.model.sh_coeffs_per_gaussian();
        to_numpy(
            py,
            (self.model.len(), k, 3),
            self.model.sh.as_flattened().to_vec(),
        )
    }

    /// SH degree, 0 to 3.
    #[getter]
    fn sh_degree(&self) -> u32 {
        self.model.sh_degree
    }

    fn __len__(&self) -> usize {
        self.model.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "GaussianModel({} Gaussians, SH degree {})",
            self.model.len(),
            self.model.sh_degree
        )
    }
}

fn triples(flat: Vec<f32>) -> Vec<[f32; 3]> {
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}
