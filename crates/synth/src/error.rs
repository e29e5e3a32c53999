//! The one error type of this crate; every variant names the file or the
//! setting it is about.

use std::path::PathBuf;

/// Anything that can go wrong generating a dataset or computing masks.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// Reading a BOP file failed (the message names the file).
    #[error(transparent)]
    Bop(#[from] bop::BopError),

    #[error("{}: model of object {obj_id} not found", path.display())]
    MissingModel { obj_id: u32, path: PathBuf },

    #[error("{}: the mesh has no triangles", path.display())]
    EmptyMesh { path: PathBuf },

    #[error("{}: object {obj_id} is not listed", models_info.display())]
    UnknownObject { obj_id: u32, models_info: PathBuf },

    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{}: cannot write image: {source}", path.display())]
    Image { path: PathBuf, source: image::ImageError },

    #[error("{}: cannot encode JSON: {source}", path.display())]
    Json { path: PathBuf, source: serde_json::Error },

    /// A frame's instance has masks but no statistics (its box).
    #[error("{}: no entry for instance {gt_index} of image {im_id}", path.display())]
    MissingGtInfo { path: PathBuf, im_id: u32, gt_index: usize },

    #[error("{}: {source}", rgb.display())]
    Overlay { rgb: PathBuf, source: crate::vis::MaskSizeMismatch },

    /// A crop's JPEG round trip ([`crate::randomise::jpeg_reencode`]) failed.
    #[error("re-encoding a crop as JPEG: {source}")]
    Jpeg { source: image::ImageError },

    /// A setting of [`crate::SynthConfig`] (or a CLI flag) out of its range.
    #[error("invalid setting `{field}`: {reason}")]
    InvalidConfig { field: &'static str, reason: String },
}

pub type Result<T, E = SynthError> = std::result::Result<T, E>;

impl SynthError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SynthError::Io { path: path.into(), source }
    }
}
