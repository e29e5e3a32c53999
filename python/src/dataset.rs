//! `gs2pose.BopDataset`: a BOP dataset split, its frames, ground truth and
//! BOP19 targets.
//!
//! Units: the `bop` crate works in metres; Python gets BOP's own unit,
//! millimetres, for depth and translations, so that numbers match the files
//! and bop_toolkit.

use std::path::PathBuf;

use lie::Se3;
use numpy::{PyArray2, PyArray3};
use pyo3::prelude::*;

use crate::arrays::{matrix_mm, matrix_to_numpy, to_numpy, MM_PER_M};
use crate::errors::IntoPyResult;

/// One split (e.g. ``test``) of a BOP dataset folder.
///
/// Iterating yields every `Frame` of the split, scene by scene in id order
/// (a scene's JSON files are read when the iteration reaches it).
/// Units are BOP's: depth and translations in millimetres.
#[pyclass(frozen, module = "gs2pose", name = "BopDataset")]
pub struct PyBopDataset {
    dataset: bop::Dataset,
    split: bop::Split,
}

#[pymethods]
impl PyBopDataset {
    /// Opens ``path`` (it must hold ``models/``) and its split folder ``split``.
    #[new]
    #[pyo3(signature = (path, split = "test"))]
    fn new(py: Python<'_>, path: PathBuf, split: &str) -> PyResult<Self> {
        py.detach(|| {
            let dataset = bop::Dataset::open(&path)?;
            let split = dataset.split(split)?;
            Ok::<_, bop::BopError>(Self { dataset, split })
        })
        .py()
    }

    /// The dataset folder.
    #[getter]
    fn path(&self) -> PathBuf {
        self.dataset.root().to_path_buf()
    }

    /// The split's folder name.
    #[getter]
    fn split(&self) -> &str {
        self.split.name()
    }

    /// The split's scene ids, ascending.
    #[getter]
    fn scene_ids(&self) -> Vec<u32> {
        self.split.scene_ids().to_vec()
    }

    /// The BOP19 targets of ``test_targets_bop19.json``.
    fn targets(&self, py: Python<'_>) -> PyResult<Vec<PyTarget>> {
        let targets = py.detach(|| self.dataset.targets_bop19()).py()?;
        Ok(targets.into_iter().map(PyTarget::from).collect())
    }

    /// The frame ``im_id`` of scene ``scene_id`` (reads the scene's JSON
    /// files on each call; iterate for many frames).
    fn frame(&self, py: Python<'_>, scene_id: u32, im_id: u32) -> PyResult<PyFrame> {
        py.detach(|| {
            let scene = self.split.scene(scene_id)?;
            scene.frame(im_id).cloned()
        })
        .py()
        .map(|frame| PyFrame { frame })
    }

    fn __iter__(&self) -> FrameIterator {
        FrameIterator {
            split: self.split.clone(),
            next_scene: 0,
            pending: Vec::new().into_iter(),
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "BopDataset({:?}, split={:?})",
            self.dataset.root().display().to_string(),
            self.split.name()
        )
    }
}

/// Iterator over the frames of a `BopDataset`, scene by scene.
#[pyclass(module = "gs2pose")]
pub struct FrameIterator {
    split: bop::Split,
    /// Index into `split.scene_ids()` of the next scene to read.
    next_scene: usize,
    /// The rest of the current scene's frames.
    pending: std::vec::IntoIter<bop::Frame>,
}

#[pymethods]
impl FrameIterator {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PyFrame>> {
        loop {
            if let Some(frame) = self.pending.next() {
                return Ok(Some(PyFrame { frame }));
            }
            let Some(&scene_id) = self.split.scene_ids().get(self.next_scene) else {
                return Ok(None);
            };
            self.next_scene += 1;
            let scene = py.detach(|| self.split.scene(scene_id)).py()?;
            self.pending = scene.frames().to_vec().into_iter();
        }
    }
}

/// One image of a BOP scene: its camera and ground truth; the images are
/// read from disk by `rgb()` and `depth()`.
#[pyclass(frozen, module = "gs2pose", name = "Frame")]
pub struct PyFrame {
    frame: bop::Frame,
}

#[pymethods]
impl PyFrame {
    #[getter]
    fn scene_id(&self) -> u32 {
        self.frame.scene_id
    }

    #[getter]
    fn im_id(&self) -> u32 {
        self.frame.im_id
    }

    /// (3, 3) float64 intrinsics ``cam_K`` in pixels.
    #[getter]
    #[allow(non_snake_case)]
    fn K<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_to_numpy(py, &self.frame.intrinsics.matrix())
    }

    /// (width, height) of the images in pixels (from ``camera.json``, else
    /// from the colour image's header).
    #[getter]
    fn size(&self) -> PyResult<(u32, u32)> {
        let camera = self.frame.camera().py()?;
        Ok((camera.width, camera.height))
    }

    /// The ground-truth instances, in ``scene_gt.json`` order (the index
    /// is the one in BOP's mask file names).
    #[getter]
    fn gt(&self) -> Vec<PyGtInstance> {
        self.frame
            .gt
            .iter()
            .map(|gt| PyGtInstance {
                obj_id: gt.obj_id,
                cam_from_obj_m: gt.cam_from_obj,
                visib_fract: gt.info.map(|info| info.visib_fract),
            })
            .collect()
    }

    /// The colour image, (H, W, 3) uint8 sRGB (a grey image is repeated
    /// in all channels).
    fn rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let image = py.detach(|| self.frame.rgb()).py()?;
        let (w, h) = image.dimensions();
        to_numpy(py, (h as usize, w as usize, 3), image.into_raw())
    }

    /// The depth image, (H, W) float32 in millimetres; 0 where there is no
    /// measurement. FileNotFoundError when the split has no ``depth/``.
    fn depth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let depth = py.detach(|| self.frame.depth_m()).py()?;
        let depth_mm = depth
            .depth_m
            .iter()
            .map(|&d| (f64::from(d) * MM_PER_M) as f32)
            .collect();
        to_numpy(py, (depth.height as usize, depth.width as usize), depth_mm)
    }

    fn __repr__(&self) -> String {
        format!(
            "Frame(scene_id={}, im_id={}, {} GT instances)",
            self.frame.scene_id,
            self.frame.im_id,
            self.frame.gt.len()
        )
    }
}

/// One annotated object of a frame.
#[pyclass(frozen, module = "gs2pose", name = "GtInstance")]
pub struct PyGtInstance {
    /// BOP object id.
    #[pyo3(get)]
    obj_id: u32,
    cam_from_obj_m: Se3,
    /// ``visib_fract`` of ``scene_gt_info.json``, None without that file.
    #[pyo3(get)]
    visib_fract: Option<f64>,
}

#[pymethods]
impl PyGtInstance {
    /// (4, 4) float64 pose ``cam_R_m2c`` / ``cam_t_m2c``, t in millimetres.
    #[getter]
    fn cam_from_obj<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_to_numpy(py, &matrix_mm(&self.cam_from_obj_m))
    }

    fn __repr__(&self) -> String {
        let t = self.cam_from_obj_m.translation * MM_PER_M;
        format!(
            "GtInstance(obj_id={}, t_mm=[{:.1}, {:.1}, {:.1}])",
            self.obj_id, t.x, t.y, t.z
        )
    }
}

/// One BOP19 target: find ``inst_count`` instances of object ``obj_id``
/// in image ``im_id`` of scene ``scene_id``.
#[pyclass(frozen, get_all, module = "gs2pose", name = "Target")]
pub struct PyTarget {
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    inst_count: u32,
}

impl From<bop::Target> for PyTarget {
    fn from(t: bop::Target) -> Self {
        Self {
            scene_id: t.scene_id,
            im_id: t.im_id,
            obj_id: t.obj_id,
            inst_count: t.inst_count,
        }
    }
}

#[pymethods]
impl PyTarget {
    fn __repr__(&self) -> String {
        format!(
            "Target(scene_id={}, im_id={}, obj_id={}, inst_count={})",
            self.scene_id, self.im_id, self.obj_id, self.inst_count
        )
    }
}
