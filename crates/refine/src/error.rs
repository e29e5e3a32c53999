//! What the refiner refuses, and what fails under it.

use std::path::PathBuf;

/// Errors of [`crate::Refiner::refine`] and the trace.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    #[error("initial pose cam_from_obj has a non-finite entry")]
    NonFiniteInit,
    #[error("the model has no Gaussians")]
    EmptyModel,
    #[error("host model has {host} Gaussians (SH degree {host_degree}), the GPU model {gpu} (SH degree {gpu_degree})")]
    ModelMismatch { host: usize, gpu: u32, host_degree: u32, gpu_degree: u32 },
    #[error("observed `{field}` has {len} pixels, the {width}x{height} camera has {expected}")]
    SizeMismatch { field: &'static str, len: usize, expected: usize, width: u32, height: u32 },
    #[error("the object mask has no pixel inside the crop")]
    EmptyMask,
    #[error("model box corner is {z_m} m in front of the camera at the initial pose (needs > {near_m} m)")]
    BehindCamera { z_m: f64, near_m: f64 },
    #[error("the crop [{x0}, {x1}) x [{y0}, {y1}) around the object lies outside the {width}x{height} image")]
    CropOutsideImage { x0: i64, x1: i64, y0: i64, y1: i64, width: u32, height: u32 },
    #[error("crop window: {0}")]
    Crop(String),
    #[error("option `{field}` = {value} is out of range")]
    InvalidOption { field: &'static str, value: f64 },
    #[error("the trace is empty: set `trace_iterations` before refining")]
    EmptyTrace,
    #[error("camera: {0}")]
    Camera(#[from] lie::LieError),
    #[error(transparent)]
    Render(#[from] render::RenderError),
    #[error("loss: {0}")]
    Loss(#[from] render::loss::LossError),
    #[error("binning the render: {0}")]
    Binning(#[from] render::BinningError),
    #[error("backward: {0}")]
    Backward(#[from] render::BackwardError),
    #[error("writing trace {path}: {source}")]
    TraceImage { path: PathBuf, source: image::ImageError },
}

pub type Result<T, E = RefineError> = std::result::Result<T, E>;
