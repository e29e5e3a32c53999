//! Everything that can go wrong between a frame and a coarse pose.

use std::path::PathBuf;

/// Errors of the coarse stage; each names the input that was wrong.
#[derive(Clone, Debug, thiserror::Error)]
pub enum CoarseError {
    #[error("the object mask is empty: no pixel to take correspondences from")]
    EmptyMask,
    #[error("{found} correspondences passed the filters, at least {required} are needed")]
    TooFewCorrespondences { found: usize, required: usize },
    #[error("RANSAC found no pose with at least {required} inliers (best had {best}) after {iterations} hypotheses")]
    RansacFailed { best: usize, required: usize, iterations: usize },
    #[error("{what}: expected {expected}, got {got}")]
    ShapeMismatch { what: &'static str, expected: String, got: String },
    #[error("invalid option {field}: {reason}")]
    InvalidOption { field: &'static str, reason: String },
    #[error("invalid object box: {0}")]
    InvalidBox(String),
    #[error("ONNX model {path} does not exist")]
    ModelMissing { path: PathBuf },
    #[error("ONNX model {path} could not be loaded: {reason}")]
    ModelCorrupt { path: PathBuf, reason: String },
    #[error("ONNX model {path}: metadata key `{key}`: {reason}")]
    ModelMetadata { path: PathBuf, key: &'static str, reason: String },
    #[error("object {obj_id} is not one the model {path} was trained on (it knows {known:?})")]
    UnknownObject { path: PathBuf, obj_id: u32, known: Vec<u32> },
    #[error("ONNX Runtime library not found ({searched}); install it with `pip install onnxruntime==1.31.1` or set ORT_DYLIB_PATH to libonnxruntime.so")]
    RuntimeMissing { searched: String },
    #[error("ONNX Runtime could not be started from {path}: {reason}")]
    RuntimeLoad { path: PathBuf, reason: String },
    #[error("template bank {path}: {reason}")]
    TemplateFile { path: PathBuf, reason: String },
    #[error("inference with {path} failed: {reason}")]
    Inference { path: PathBuf, reason: String },
}

pub type Result<T> = std::result::Result<T, CoarseError>;
