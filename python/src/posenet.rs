//! `gs2pose.PoseNet`: the Pose-Unet of the coarse stage (an ONNX file with
//! the `gs2pose.*` metadata), wrapping `pipeline::CoarseInit`, which runs it
//! and PnP + RANSAC on its NOCS image.

use std::path::PathBuf;

use coarse::TrainingSource;
use pipeline::CoarseInit;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{to_numpy, Dim, MM_PER_M};
use crate::errors::IntoPyResult;
use crate::estimate::{mask_pixels, rgb8, rgb_image};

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
///
/// What it learned from is in ``training_data``, ``training_command``,
/// ``training_source`` and ``training_frames``: a net that saw real
/// annotated frames must not be scored on them. ``Estimator.estimate``
/// writes ``gs2pose run``'s line about it to stderr the first time it
/// uses the net.
#[pyclass(module = "gs2pose", name = "PoseNet")]
pub struct PyPoseNet {
    pub(crate) coarse: CoarseInit,
    path: PathBuf,
    /// Once per net, not per target: `estimate` runs once per object.
    provenance_noted: bool,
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
        Ok(Self { coarse, path, provenance_noted: false })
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

    /// The ``gs2pose.training_data`` metadata as stored: JSON of the
    /// ``manifest.json`` of each crop folder the net was trained from
    /// (``"source": "models"`` for crops of the object models,
    /// ``"dataset"`` for crops of real annotated frames, listed in its
    /// ``frames_used``), or ``"unknown"``; None for a model exported
    /// without it.
    #[getter]
    fn training_data(&self) -> Option<String> {
        self.coarse.net.training_data().map(str::to_owned)
    }

    /// The ``gs2pose.training_command`` metadata: the command line that
    /// trained the net, or ``"unknown"``; None for a model exported without
    /// it.
    #[getter]
    fn training_command(&self) -> Option<String> {
        self.coarse.net.training_command().map(str::to_owned)
    }

    /// What ``training_data`` tells: ``"models"`` (crops of the object
    /// models only), ``"real_frames"`` (some crops came from real annotated
    /// frames: scores on those frames are not valid) or ``"unknown"`` (no
    /// or unreadable ``training_data``, or a crop folder without a
    /// manifest: it may have seen real frames).
    #[getter]
    fn training_source(&self) -> &'static str {
        match self.coarse.net.training_source() {
            TrainingSource::ModelsOnly => "models",
            TrainingSource::RealFrames { .. } => "real_frames",
            TrainingSource::Unknown => "unknown",
        }
    }

    /// How many real annotated frames the net was trained on when
    /// ``training_source`` is ``"real_frames"``, else None.
    #[getter]
    fn training_frames(&self) -> Option<usize> {
        match self.coarse.net.training_source() {
            TrainingSource::RealFrames { frames } => Some(frames),
            _ => None,
        }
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

    /// The net's raw output on one frame: what ``Estimator.estimate`` turns
    /// into a pose, for looking at or for a PnP of one's own.
    ///
    /// ``rgb`` is the frame (H, W, 3), uint8 or float32 in [0, 1]; ``mask``
    /// the object's (H, W) bool or uint8 (nonzero inside); ``bbox`` the
    /// object's box ``(x, y, width, height)`` in frame pixels, by default
    /// the mask's tight box as ``estimate`` uses. The net sees a square
    /// crop centred on the box, its metadata's ``crop_scale`` times the
    /// box's longer side, resampled to ``input_size``.
    ///
    /// Returns a dict: ``nocs`` (S, S, 3) float32, each pixel's point in
    /// the object's ``nocs_box`` normalised to [0, 1]³ (meaningless off the
    /// object); ``confidence`` (S, S) float32 in [0, 1], or None when the
    /// export has no confidence output; ``mask`` (S, S) bool, the mask
    /// resampled onto the crop; ``crop_to_frame`` ``(x0, y0, scale)``: crop
    /// pixel (i, j)'s centre is frame pixel ``(x0 + scale·i, y0 + scale·j)``.
    /// ValueError for an unknown ``obj_id``, an empty mask without a
    /// ``bbox``, a box of no area, or arrays of the wrong shape.
    #[pyo3(signature = (rgb, mask, *, obj_id, bbox=None))]
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        rgb: &Bound<'py, PyAny>,
        mask: &Bound<'py, PyAny>,
        obj_id: u32,
        bbox: Option<(i32, i32, i32, i32)>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (pixels, height, width) = rgb_image(rgb)?;
        let inside = mask_pixels("mask", mask, &[Dim::Is(height), Dim::Is(width)])?;
        let frame = rgb8(&pixels, width, height)?;
        let mask = bop::Mask {
            width: frame.width(),
            height: frame.height(),
            inside,
        };
        let bbox = match bbox {
            Some((x, y, w, h)) if w > 0 && h > 0 => bop::BBox {
                x,
                y,
                width: w,
                height: h,
            },
            Some(b) => {
                return Err(PyValueError::new_err(format!(
                    "bbox {b:?} has no area (width and height must be positive)"
                )))
            }
            None => mask.bbox().ok_or_else(|| {
                PyValueError::new_err(
                    "the mask is empty: give a bbox, or a mask with the object in it",
                )
            })?,
        };
        let net = &mut self.coarse.net;
        let prediction = py
            .detach(|| net.predict(&frame, &mask, &bbox, obj_id))
            .py()?;
        let side = prediction.nocs.width as usize;
        let nocs = prediction.nocs.nocs.iter().flatten().copied().collect();
        let out = PyDict::new(py);
        out.set_item("nocs", to_numpy(py, (side, side, 3), nocs)?)?;
        match prediction.nocs.confidence {
            Some(confidence) => {
                out.set_item("confidence", to_numpy(py, (side, side), confidence)?)?
            }
            None => out.set_item("confidence", py.None())?,
        }
        out.set_item("mask", to_numpy(py, (side, side), prediction.mask.inside)?)?;
        let window = prediction.nocs.window;
        out.set_item("crop_to_frame", (window.x0, window.y0, window.scale))?;
        Ok(out)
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

impl PyPoseNet {
    /// `CoarseInit::provenance_note` on the first call, as `gs2pose run`
    /// prints it before a run.
    pub(crate) fn note_provenance_once(&mut self, py: Python<'_>) {
        if !self.provenance_noted {
            self.provenance_noted = true;
            write_stderr(py, &self.coarse.provenance_note());
        }
    }
}

/// A line on Python's `sys.stderr` rather than the process's: that is what a
/// notebook shows and what `contextlib.redirect_stderr` and pytest capture.
/// A log line must not fail the work it describes, so a missing or broken
/// `sys.stderr` (pythonw) is ignored.
pub(crate) fn write_stderr(py: Python<'_>, line: &str) {
    let _ = py
        .import("sys")
        .and_then(|sys| sys.getattr("stderr"))
        .and_then(|stderr| stderr.call_method1("write", (format!("{line}\n"),)));
}

/// The ONNX Runtime library of the ``onnxruntime`` package this interpreter
/// imports (a virtual environment's, say, where ``python3`` on ``PATH`` may
/// be another Python); None when it has none.
fn interpreter_runtime_library(py: Python<'_>) -> Option<PathBuf> {
    let file: PathBuf = py
        .import("onnxruntime")
        .ok()?
        .getattr("__file__")
        .ok()?
        .extract()
        .ok()?;
    coarse::runtime_library_in(file.parent()?).ok()
}
