//! `gs2pose.Estimator`: one target through the GS2POSE pipeline. `refine`
//! starts from a given pose; `estimate` starts from the coarse stage's
//! hypotheses (`pipeline::Init::Coarse`: the model's template bank, a
//! Pose-Unet, or both). Both then run GS-ICP (with depth) and the
//! GS-refiner.
//!
//! Units: the `pipeline` crate works in metres; Python passes BOP's
//! millimetres for the model, depth and translations, as `BopDataset` hands
//! them out.

use std::path::PathBuf;

use image::RgbImage;
use lie::{Camera, Intrinsics, Matrix3};
use pipeline::{
    CoarseSource, CoarseSources, Estimate, EstimateArgs, Estimator, Init, ObjectModel, PipelineOptions, Stage, Stages,
    TargetImage, TemplateInit,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use render::GpuContext;

use crate::arrays::{
    f32_array, f64_matrix, is_array_of, matrix_mm, matrix_to_numpy, pose_from_mm, typed_array, Dim,
    MM_PER_M,
};
use crate::errors::{argument_error, IntoPyResult};
use crate::model::PyGaussianModel;
use crate::posenet::PyPoseNet;

/// The GPU context and the refiner's kernels, made once; reuse one
/// Estimator for every target.
///
/// The adapter is chosen as for ``Renderer`` (``WGPU_BACKEND``,
/// ``WGPU_ADAPTER_NAME``).
#[pyclass(module = "gs2pose", name = "Estimator")]
pub struct PyEstimator {
    estimator: Estimator,
    /// The model of the last call, keyed by its `PyGaussianModel` id and
    /// object id: converting it to metres, uploading it and building its ray
    /// casting tree is done once for many targets of one object.
    loaded: Option<(u64, u32, ObjectModel)>,
    /// The template banks of the models seen, by object id (cached beside
    /// the model's file when it was loaded from one).
    templates: TemplateInit,
}

#[pymethods]
impl PyEstimator {
    #[new]
    fn new(py: Python<'_>) -> PyResult<Self> {
        let estimator = py.detach(|| GpuContext::new().map(Estimator::new)).py()?;
        Ok(Self {
            estimator,
            loaded: None,
            templates: TemplateInit::default(),
        })
    }

    /// The GPU in use: "name (backend, driver driver_info)".
    #[getter]
    fn adapter(&self) -> String {
        self.estimator.ctx().describe()
    }

    /// Refines the pose of ``model`` in one image, starting from ``init``.
    ///
    /// ``model``: the object's 3DGS model in millimetres (as BOP and
    /// ``gs2pose reconstruct`` write them).
    /// ``rgb``: (H, W, 3) uint8, or float32 in [0, 1], in the model's colour
    /// space (sRGB for models reconstructed from BOP images).
    /// ``mask``: (H, W) bool, or uint8 with nonzero inside: the object's
    /// pixels; must not be empty.
    /// ``K``: 3×3 intrinsics in pixels (OpenCV convention).
    /// ``init``: 4×4 start pose, p_cam = R·p_obj + t, t in mm.
    /// ``depth``: (H, W) float32 in mm, 0 where there is no measurement;
    /// None for RGB only (GS-ICP is then skipped).
    /// ``occluders``: (H, W) bool or uint8, the other objects' masks in the
    /// image: the object may be hidden behind them, so the silhouette fits
    /// (``align``, the choice between ICP starts) and the refiner's
    /// silhouette term do not count them.
    /// ``refine_occluders``: also leave the occluders' pixels out of the
    /// refiner's loss (what ``gs2pose run --refine-occluders`` does). Off by
    /// default: on the demo's 16 real targets it lowered R<5° (0.50 → 0.38).
    /// ``stages``: "none" or a comma list of ``align`` (fit the start's
    /// translation to the mask's silhouette), ``icp``, ``camera``,
    /// ``object``, ``light``, ``realign`` (``align`` after the refiner).
    /// ``iters``: the refiner's whole schedule (60 iterations by default, as ``gs2pose run``)
    /// scaled to this many, each phase keeping its share; phases of stages
    /// that are off do not run.
    /// ``crop_side``: the longer side in pixels of the crop the refiner
    /// renders (larger crops are downscaled).
    /// ``filter_downscale``: render a downscaled crop as the frame's pixels
    /// averaged down (``Renderer.render``'s ``pixel_scale``), as ``gs2pose
    /// run --filter-downscale true`` does; on by default.
    /// ``native_render_side``: a downscaled crop whose window is at most this
    /// many pixels on its longer side is rendered at the frame's resolution
    /// and binned into the crop as the observation is (``gs2pose run
    /// --native-render-side``; 512 by default, 0: never).
    /// ``silhouette_weight``: weight of the refiner's silhouette term, the
    /// render's sharpened alpha against each crop pixel's share of the mask
    /// (``gs2pose run --silhouette-weight``; 8 by default, 0: none).
    /// ``obj_id``: names the object in error messages.
    ///
    /// Returns a dict: ``cam_from_obj`` (4, 4) float64, t in mm; ``score``,
    /// the fit of the answer to the mask, 0 to 1 (the IoU of its silhouette
    /// with the mask, a pixel of both counting only where the rendered depth
    /// is within 1 cm of the given one, if given); ``stages``, one dict
    /// per stage, the initial pose first: ``stage`` (init, align, icp,
    /// camera, object, light, realign), ``cam_from_obj`` after it, ``loss`` (ICP: RMSE in
    /// mm; align, realign: 1 − the fit score; refiner: the lowest loss of the stage) or None, ``iterations``,
    /// ``seconds`` (wall time; a refiner stage's is the sum of its
    /// iterations) or None, ``note`` (why a stage was skipped or rejected)
    /// or None; ``refine_seconds``, the refiner's wall time,
    /// None when it did not run; ``coarse``, None, and ``starts``, [] (see
    /// ``estimate``).
    /// ValueError for bad input. The GIL is released while it runs.
    #[pyo3(signature = (model, rgb, mask, K, init, depth=None, *, occluders=None, refine_occluders=false, stages="icp,camera,object,light", iters=None, crop_side=128, filter_downscale=true, native_render_side=refine::MAX_NATIVE_RENDER_SIDE, silhouette_weight=pipeline::SILHOUETTE_WEIGHT, obj_id=0))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn refine<'py>(
        &mut self,
        py: Python<'py>,
        model: &Bound<'py, PyGaussianModel>,
        rgb: &Bound<'py, PyAny>,
        mask: &Bound<'py, PyAny>,
        K: &Bound<'py, PyAny>,
        init: &Bound<'py, PyAny>,
        depth: Option<&Bound<'py, PyAny>>,
        occluders: Option<&Bound<'py, PyAny>>,
        refine_occluders: bool,
        stages: &str,
        iters: Option<u32>,
        crop_side: u32,
        filter_downscale: bool,
        native_render_side: u32,
        silhouette_weight: f64,
        obj_id: u32,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = TargetArgs::new(rgb, mask, K, depth, occluders)?;
        let init = pose_from_mm("init", init)?;
        let options =
            pipeline_options(stages, iters, crop_side, refine_occluders, filter_downscale, native_render_side, silhouette_weight)?;
        let model = model.get();
        let estimate = py
            .detach(|| self.run(model, obj_id, &target.image(), Init::Pose(init), &options))
            .py()?;
        estimate_dict(py, &estimate)
    }

    /// Estimates the pose of object ``obj_id`` (its ``model``) in one
    /// image: the coarse stage's hypotheses, aligned to ``mask`` and scored
    /// by their silhouette fit, then the stages of ``refine`` from the
    /// ``refined_starts`` best, keeping the best final fit.
    ///
    /// ``coarse``: where the hypotheses come from: ``"templates"`` (views
    /// rendered from ``model``, no trained net; the bank is built at the
    /// first call for an object, in a minute or two on a CPU, and cached
    /// beside the model's file as ``obj_XXXXXX.templates`` when the model
    /// was loaded from one), ``"posenet"`` (``posenet``, a ``PoseNet``
    /// with a head for ``obj_id``: its NOCS image + PnP/RANSAC), or
    /// ``"both"``. Each source gives up to ``starts`` (1 to 64) distinct
    /// hypotheses; the stages after ``align`` run from the
    /// ``refined_starts`` best-fitting of them (1 to 64), and the answer is
    /// the one whose final pose fits the mask best; where the best ranked
    /// leads the second by ``confident_lead`` or more (``None``: never) it
    /// is refined alone. With ``race_iterations`` the refined starts race:
    /// each runs that many refiner iterations, then only those that fit
    /// within ``race_margin`` of the best run on (``None``, the default:
    /// each runs to the end). The other arguments
    /// are those of ``refine``. By
    /// default the coarse translation is first fitted to the mask's
    /// silhouette (``align``), and again after the refiner (``realign``);
    /// ``stages="none"`` returns the best-fitting hypothesis.
    ///
    /// Returns the dict of ``refine``, the chosen hypothesis being the
    /// ``init`` stage, with ``starts``, when there were several: per
    /// hypothesis ``init`` and ``aligned`` (4x4, mm) and ``fit``.
    /// NoPoseError when no source yields a pose, ValueError for bad input
    /// or an object the net does not know. The GIL is released while it
    /// runs.
    #[pyo3(signature = (model, rgb, mask, K, depth=None, *, obj_id, coarse="templates", posenet=None, occluders=None, refine_occluders=false, stages="align,icp,camera,object,light,realign", iters=None, crop_side=128, filter_downscale=true, native_render_side=refine::MAX_NATIVE_RENDER_SIDE, silhouette_weight=pipeline::SILHOUETTE_WEIGHT, starts=8, refined_starts=pipeline::REFINED_STARTS, confident_lead=Some(pipeline::CONFIDENT_LEAD), race_iterations=pipeline::RACE.map(|race| race.iterations), race_margin=pipeline::RACE_MARGIN))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn estimate<'py>(
        &mut self,
        py: Python<'py>,
        model: &Bound<'py, PyGaussianModel>,
        rgb: &Bound<'py, PyAny>,
        mask: &Bound<'py, PyAny>,
        K: &Bound<'py, PyAny>,
        depth: Option<&Bound<'py, PyAny>>,
        obj_id: u32,
        coarse: &str,
        posenet: Option<&Bound<'py, PyPoseNet>>,
        occluders: Option<&Bound<'py, PyAny>>,
        refine_occluders: bool,
        stages: &str,
        iters: Option<u32>,
        crop_side: u32,
        filter_downscale: bool,
        native_render_side: u32,
        silhouette_weight: f64,
        starts: usize,
        refined_starts: usize,
        confident_lead: Option<f64>,
        race_iterations: Option<u32>,
        race_margin: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = TargetArgs::new(rgb, mask, K, depth, occluders)?;
        let mut options =
            pipeline_options(stages, iters, crop_side, refine_occluders, filter_downscale, native_render_side, silhouette_weight)?;
        for (name, value) in [("starts", starts), ("refined_starts", refined_starts)] {
            if !(1..=64).contains(&value) {
                return Err(PyValueError::new_err(format!("{name} must be 1 to 64, got {value}")));
            }
        }
        options.refined_starts = refined_starts;
        if let Some(lead) = confident_lead.filter(|lead| !(lead.is_finite() && *lead >= 0.0)) {
            return Err(PyValueError::new_err(format!("confident_lead must be a finite number ≥ 0 or None, got {lead}")));
        }
        options.confident_lead = confident_lead;
        if !(race_margin.is_finite() && race_margin >= 0.0) {
            return Err(PyValueError::new_err(format!("race_margin must be a finite number ≥ 0, got {race_margin}")));
        }
        options.race = race_iterations.map(|iterations| pipeline::Race { iterations, margin: race_margin });
        let source: CoarseSource = coarse.parse().map_err(|e| PyValueError::new_err(format!("coarse: {e}")))?;
        let mut net = match (source, posenet) {
            (CoarseSource::Templates, _) => None,
            (_, Some(net)) => {
                let mut net = net.try_borrow_mut()?;
                net.note_provenance_once(py);
                Some(net)
            }
            (_, None) => {
                return Err(PyValueError::new_err(format!("coarse=\"{coarse}\" needs posenet=PoseNet")))
            }
        };
        let model = model.get();
        let net = net.as_mut().map(|n| &mut n.coarse);
        let estimate = py
            .detach(|| {
                // `self.run`'s steps, for the borrow of `self.templates` beside `self.estimator`.
                let object = self.object(model, obj_id)?;
                let sources = CoarseSources {
                    templates: (source != CoarseSource::Posenet).then_some(&mut self.templates),
                    posenet: net,
                    starts,
                    notes: &mut |_| {},
                };
                let estimate = self.estimator.estimate(&object, &target.image(), Init::Coarse(sources), &options);
                self.loaded = Some((model.id, obj_id, object));
                estimate
            })
            .py()?;
        estimate_dict(py, &estimate)
    }

    fn __repr__(&self) -> String {
        format!("Estimator({})", self.estimator.ctx().describe())
    }
}

impl PyEstimator {
    fn run(
        &mut self,
        model: &PyGaussianModel,
        obj_id: u32,
        image: &TargetImage,
        init: Init,
        options: &PipelineOptions,
    ) -> pipeline::Result<Estimate> {
        let object = self.object(model, obj_id)?;
        let estimate = self.estimator.estimate(&object, image, init, options);
        self.loaded = Some((model.id, obj_id, object));
        estimate
    }

    /// `model` in metres on the GPU: the last call's when it is the same
    /// (give it back to `self.loaded`), else converted and uploaded.
    fn object(&mut self, model: &PyGaussianModel, obj_id: u32) -> pipeline::Result<ObjectModel> {
        match self.loaded.take() {
            Some((id, loaded_obj_id, object)) if id == model.id && loaded_obj_id == obj_id => Ok(object),
            _ => ObjectModel::from_host(
                self.estimator.ctx(),
                obj_id,
                model.path.clone().unwrap_or_else(|| PathBuf::from("<GaussianModel>")),
                model.model.clone().rescaled((1.0 / MM_PER_M) as f32),
            ),
        }
    }
}

/// The image arguments of one target, checked and in the library's units.
struct TargetArgs {
    /// [0, 1], row-major.
    rgb: Vec<[f32; 3]>,
    mask: bop::Mask,
    occluders: Option<Vec<bool>>,
    depth_m: Option<Vec<f32>>,
    camera: Camera,
}

impl TargetArgs {
    #[allow(non_snake_case)]
    fn new(
        rgb: &Bound<'_, PyAny>,
        mask: &Bound<'_, PyAny>,
        K: &Bound<'_, PyAny>,
        depth: Option<&Bound<'_, PyAny>>,
        occluders: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (rgb, height, width) = rgb_image(rgb)?;
        let image_shape = [Dim::Is(height), Dim::Is(width)];
        let inside = mask_pixels("mask", mask, &image_shape)?;
        let occluders = occluders
            .map(|o| mask_pixels("occluders", o, &image_shape))
            .transpose()?;
        let depth_m = depth
            .map(|depth| depth_metres(depth, &image_shape))
            .transpose()?;
        let k: Matrix3<f64> = f64_matrix("K", K)?;
        let intrinsics = Intrinsics::from_matrix(&k).map_err(|e| argument_error("K", &e))?;
        let (width, height) = (image_side(width)?, image_side(height)?);
        Ok(Self {
            rgb,
            mask: bop::Mask {
                width,
                height,
                inside,
            },
            occluders,
            depth_m,
            camera: Camera::new(intrinsics, width, height),
        })
    }

    fn image(&self) -> TargetImage<'_> {
        TargetImage {
            rgb: &self.rgb,
            depth_m: self.depth_m.as_deref(),
            mask: &self.mask.inside,
            occluders: self.occluders.as_deref(),
            camera: self.camera,
        }
    }
}

/// The colour as 8-bit sRGB, what the Pose-Unet reads (exactly the caller's
/// bytes when rgb was uint8).
pub(crate) fn rgb8(rgb: &[[f32; 3]], width: usize, height: usize) -> PyResult<RgbImage> {
    bop::rgb8_from_unit(rgb, image_side(width)?, image_side(height)?)
        .ok_or_else(|| PyRuntimeError::new_err("internal: rgb buffer of the wrong size"))
}

fn image_side(n: usize) -> PyResult<u32> {
    u32::try_from(n).map_err(|_| {
        PyValueError::new_err(format!(
            "rgb has a side of {n} pixels, too long for a camera"
        ))
    })
}

/// The colour image as [0, 1] floats, with its height and width.
pub(crate) fn rgb_image(value: &Bound<'_, PyAny>) -> PyResult<(Vec<[f32; 3]>, usize, usize)> {
    let shape = [Dim::Any("H"), Dim::Any("W"), Dim::Is(3)];
    let dtypes = "uint8 or float32";
    let (flat, found) = if is_array_of::<u8>(value) {
        let (bytes, found) = typed_array::<u8>("rgb", value, &shape, dtypes)?;
        let floats = bytes.into_iter().map(|b| f32::from(b) / 255.0).collect();
        (floats, found)
    } else {
        let (floats, found) = typed_array::<f32>("rgb", value, &shape, dtypes)?;
        if !floats.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err("rgb has a non-finite value"));
        }
        (floats, found)
    };
    let pixels = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok((pixels, found[0], found[1]))
}

/// The mask as one bool per pixel: bool, or uint8 with nonzero inside (as
/// BOP's mask PNGs read).
pub(crate) fn mask_pixels(
    name: &str,
    value: &Bound<'_, PyAny>,
    shape: &[Dim],
) -> PyResult<Vec<bool>> {
    let dtypes = "bool or uint8";
    if is_array_of::<u8>(value) {
        let (bytes, _) = typed_array::<u8>(name, value, shape, dtypes)?;
        Ok(bytes.into_iter().map(|b| b != 0).collect())
    } else {
        Ok(typed_array::<bool>(name, value, shape, dtypes)?.0)
    }
}

/// The depth image in metres; non-finite values are refused rather than
/// guessed to mean "no measurement".
fn depth_metres(value: &Bound<'_, PyAny>, shape: &[Dim]) -> PyResult<Vec<f32>> {
    let (depth_mm, _) = f32_array("depth", value, shape)?;
    if !depth_mm.iter().all(|v| v.is_finite()) {
        return Err(PyValueError::new_err(
            "depth has a non-finite value (use 0 where there is no measurement)",
        ));
    }
    let m_per_mm = (1.0 / MM_PER_M) as f32;
    Ok(depth_mm.into_iter().map(|d| d * m_per_mm).collect())
}

/// The keywords as `gs2pose run`'s flags would give them
/// (`pipeline::EstimateArgs`, the one builder of the options).
fn pipeline_options(
    stages: &str,
    iters: Option<u32>,
    crop_side: u32,
    refine_occluders: bool,
    filter_downscale: bool,
    native_render_side: u32,
    silhouette_weight: f64,
) -> PyResult<PipelineOptions> {
    let stages: Stages = stages
        .parse()
        .map_err(|e: String| PyValueError::new_err(format!("stages: {e}")))?;
    if !(silhouette_weight.is_finite() && silhouette_weight >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "silhouette_weight must be a finite number ≥ 0, got {silhouette_weight}"
        )));
    }
    if iters == Some(0) {
        return Err(PyValueError::new_err(
            "iters must be at least 1 (use stages=\"none\" to skip the refiner)",
        ));
    }
    let defaults = EstimateArgs::default();
    let args = EstimateArgs {
        stages: Some(stages),
        iters: iters.unwrap_or(defaults.iters),
        crop_side,
        refine_occluders,
        filter_downscale,
        native_render_side,
        silhouette_weight,
        ..defaults
    };
    Ok(args.options(false))
}

fn stage_name(stage: Stage) -> &'static str {
    match stage {
        Stage::Init => "init",
        Stage::Align => "align",
        Stage::Icp => "icp",
        Stage::Camera => "camera",
        Stage::Object => "object",
        Stage::Light => "light",
        Stage::Realign => "realign",
    }
}

fn estimate_dict<'py>(py: Python<'py>, estimate: &Estimate) -> PyResult<Bound<'py, PyDict>> {
    let stages = PyList::empty(py);
    for record in &estimate.stages {
        let item = PyDict::new(py);
        item.set_item("stage", stage_name(record.stage))?;
        item.set_item(
            "cam_from_obj",
            matrix_to_numpy(py, &matrix_mm(&record.cam_from_obj)),
        )?;
        // ICP's loss is its RMSE in metres; the refiner's is unitless.
        let loss = match record.stage {
            Stage::Icp => record.loss.map(|rmse_m| rmse_m * MM_PER_M),
            _ => record.loss,
        };
        item.set_item("loss", loss)?;
        item.set_item("iterations", record.iterations)?;
        item.set_item("seconds", record.seconds)?;
        item.set_item("note", record.note.as_deref())?;
        stages.append(item)?;
    }
    let result = PyDict::new(py);
    result.set_item(
        "cam_from_obj",
        matrix_to_numpy(py, &matrix_mm(&estimate.cam_from_obj)),
    )?;
    result.set_item("score", estimate.score())?;
    result.set_item("stages", stages)?;
    result.set_item("refine_seconds", estimate.refine_seconds)?;
    let starts = PyList::empty(py);
    for start in &estimate.starts {
        let item = PyDict::new(py);
        item.set_item("init", matrix_to_numpy(py, &matrix_mm(&start.init)))?;
        item.set_item("aligned", matrix_to_numpy(py, &matrix_mm(&start.aligned)))?;
        item.set_item("fit", start.fit)?;
        item.set_item("colour", start.colour)?;
        item.set_item("rank", start.rank())?;
        item.set_item("race_fit", start.race_fit)?;
        let refined = start
            .refined
            .map(|r| -> PyResult<_> {
                let refined = PyDict::new(py);
                refined.set_item("cam_from_obj", matrix_to_numpy(py, &matrix_mm(&r.cam_from_obj)))?;
                refined.set_item("fit", r.fit)?;
                refined.set_item("seconds", r.seconds)?;
                Ok(refined)
            })
            .transpose()?;
        item.set_item("refined", refined)?;
        starts.append(item)?;
    }
    result.set_item("starts", starts)?;
    Ok(result)
}
