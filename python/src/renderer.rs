//! `gs2pose.Renderer`: the wgpu splatting renderer on the first GPU wgpu
//! finds (lavapipe on a machine without one).

use lie::{Camera, Intrinsics, Matrix3, Matrix4, Se3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use render::{GpuContext, GpuFrame, GpuModel};
use splat::{RenderOutput, RenderSettings};

use crate::arrays::{f64_matrix, to_numpy};
use crate::errors::{argument_error, IntoPyResult};
use crate::model::PyGaussianModel;

/// A GPU device with the compiled splatting kernels.
///
/// The adapter is the one wgpu picks, as the ``WGPU_BACKEND`` and
/// ``WGPU_ADAPTER_NAME`` environment variables say (on Linux without a GPU,
/// set ``WGPU_BACKEND=vulkan`` and install Mesa's lavapipe). Creating one
/// takes a while (device and kernels); reuse it for every render.
#[pyclass(module = "gs2pose", name = "Renderer")]
pub struct PyRenderer {
    ctx: GpuContext,
    renderer: render::Renderer,
    /// The model of the last render and its id, so that rendering one model
    /// at many poses uploads it once.
    uploaded: Option<(u64, GpuModel)>,
}

#[pymethods]
impl PyRenderer {
    #[new]
    fn new(py: Python<'_>) -> PyResult<Self> {
        let ctx = py.detach(GpuContext::new).py()?;
        let renderer = py.detach(|| render::Renderer::new(&ctx));
        Ok(Self {
            ctx,
            renderer,
            uploaded: None,
        })
    }

    /// The GPU in use: "name (backend, driver driver_info)".
    #[getter]
    fn adapter(&self) -> String {
        self.ctx.describe()
    }

    /// Renders ``model`` seen by a pinhole camera.
    ///
    /// ``K``: 3×3 intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels
    /// (OpenCV: x right, y down, pixel centres at integers).
    /// ``cam_from_obj``: 4×4 pose, p_cam = R·p_obj + t, t in model units;
    /// R must be a rotation to 1e-4 (max |RᵀR − I|), last row 0 0 0 1. A
    /// (B, 4, 4) stack of poses renders them all in one batch, each image
    /// equal to its pose's own render, and returns a list of B results.
    /// ``size``: (width, height) of the camera's image in pixels.
    /// ``crop``: (x0, y0, w, h), render only this window of that image
    /// (it may extend past the borders); the output is then h×w.
    /// ``background``: RGB added behind the Gaussians, in [0, 1].
    /// ``near``: Gaussians with camera z at or below this are dropped.
    /// ``sh_degree``: evaluate SH up to this degree (default: the model's).
    /// ``nocs_box``: (min, max) object-frame corners that NOCS colours are
    /// normalised to (default: the box of the model's means).
    /// ``pixel_scale``: native pixels per rendered pixel, a number or
    /// (x, y), each ≥ 1. Above 1 the render stands for an image of native
    /// pixels averaged down (the low-pass shrinks to 0.3/s² px², a box
    /// filter is added, opacities are scaled to keep each splat's
    /// integral), as when a frame is compared at a lower resolution: with
    /// K and size scaled by 1/s, the result approximates the native render
    /// box-averaged, where the default render's silhouettes grow.
    ///
    /// Returns float32 arrays: ``rgb`` (H, W, 3) = colour + transmittance ·
    /// background, ``alpha`` (H, W) accumulated opacity, ``depth`` (H, W)
    /// the expected camera z of the visible surface in model units
    /// (Σ wᵢ·zᵢ / alpha where alpha > 0, 0 where alpha == 0),
    /// ``nocs`` (H, W, 3) the alpha-weighted NOCS colour, no background.
    #[pyo3(signature = (model, K, cam_from_obj, size, *, crop=None, background=[0.0; 3], near=0.01, sh_degree=None, nocs_box=None, pixel_scale=None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        model: &Bound<'py, PyGaussianModel>,
        K: &Bound<'py, PyAny>,
        cam_from_obj: &Bound<'py, PyAny>,
        size: (u32, u32),
        crop: Option<(i64, i64, u32, u32)>,
        background: [f32; 3],
        near: f64,
        sh_degree: Option<u32>,
        nocs_box: Option<([f32; 3], [f32; 3])>,
        pixel_scale: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let pixel_scale = match pixel_scale {
            None => [1.0; 2],
            Some(value) => match value.extract::<f64>() {
                Ok(s) => [s; 2],
                Err(_) => value
                    .extract::<(f64, f64)>()
                    .map(|(x, y)| [x, y])
                    .map_err(|_| {
                        PyValueError::new_err("pixel_scale must be a number or an (x, y) pair")
                    })?,
            },
        };
        let k: Matrix3<f64> = f64_matrix("K", K)?;
        let intrinsics = Intrinsics::from_matrix(&k).map_err(|e| argument_error("K", &e))?;
        let (poses, batched) = poses(cam_from_obj)?;
        let (width, height) = size;
        let mut camera = Camera::new(intrinsics, width, height);
        if let Some((x0, y0, w, h)) = crop {
            camera = camera
                .crop(x0, y0, w, h)
                .map_err(|e| argument_error("crop", &e))?;
        }
        let settings = RenderSettings {
            background,
            near,
            nocs_box,
            sh_degree,
            pixel_scale,
        };
        let model = model.get();
        let outputs = py
            .detach(|| self.render_model(model, &poses, &camera, &settings))
            .py()?;
        let mut images = outputs.into_iter().map(|output| images_dict(py, output));
        if batched {
            Ok(images.collect::<PyResult<Vec<_>>>()?.into_pyobject(py)?.into_any().unbind())
        } else {
            Ok(images.next().expect("one pose, one image")?.into_any().unbind())
        }
    }

    fn __repr__(&self) -> String {
        format!("Renderer({})", self.ctx.describe())
    }
}

impl PyRenderer {
    fn render_model(
        &mut self,
        model: &PyGaussianModel,
        poses: &[Se3],
        camera: &Camera,
        settings: &RenderSettings,
    ) -> render::Result<Vec<RenderOutput>> {
        let gpu_model = match self.uploaded.take() {
            Some((id, gpu_model)) if id == model.id => gpu_model,
            _ => GpuModel::upload(&self.ctx, &model.model)?,
        };
        let mut frame = GpuFrame::new(&self.ctx);
        let rendered = self
            .renderer
            .render_views_into(&self.ctx, &mut frame, &gpu_model, poses, camera, settings);
        self.uploaded = Some((model.id, gpu_model));
        rendered?;
        frame.read_views(&self.ctx)
    }
}

/// `cam_from_obj` as the poses it holds, and whether it was a (B, 4, 4) stack.
fn poses(value: &Bound<'_, PyAny>) -> PyResult<(Vec<Se3>, bool)> {
    let pose = |name: &str, value: &Bound<'_, PyAny>| {
        let matrix: Matrix4<f64> = f64_matrix(name, value)?;
        Se3::from_matrix(&matrix).map_err(|e| argument_error(name, &e))
    };
    let array = value.py().import("numpy")?.call_method1("asarray", (value,));
    let stacked = array.as_ref().is_ok_and(|a| a.getattr("ndim").and_then(|n| n.extract::<usize>()).is_ok_and(|n| n == 3));
    if !stacked {
        return Ok((vec![pose("cam_from_obj", value)?], false));
    }
    let array = array?;
    let poses = array
        .try_iter()?
        .enumerate()
        .map(|(b, item)| pose(&format!("cam_from_obj[{b}]"), &item?))
        .collect::<PyResult<Vec<_>>>()?;
    if poses.is_empty() {
        return Err(PyValueError::new_err("cam_from_obj is an empty stack of poses"));
    }
    Ok((poses, true))
}

fn images_dict(py: Python<'_>, output: RenderOutput) -> PyResult<Bound<'_, PyDict>> {
    let (h, w) = (output.height as usize, output.width as usize);
    let depth: Vec<f32> = output
        .depth
        .iter()
        .zip(&output.alpha)
        .map(|(&d, &a)| if a > 0.0 { d / a } else { 0.0 })
        .collect();
    let images = PyDict::new(py);
    images.set_item("rgb", to_numpy(py, (h, w, 3), output.rgb.into_flattened())?)?;
    images.set_item("alpha", to_numpy(py, (h, w), output.alpha)?)?;
    images.set_item("depth", to_numpy(py, (h, w), depth)?)?;
    images.set_item(
        "nocs",
        to_numpy(py, (h, w, 3), output.nocs.into_flattened())?,
    )?;
    Ok(images)
}
