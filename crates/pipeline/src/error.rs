//! Why a target, a model or a run failed. A failed target is recorded by
//! the dataset run and the run goes on; the other variants stop it.

use std::path::PathBuf;

/// Anything the pipeline can fail with.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("3DGS model of object {obj_id} at {}: {source}", path.display())]
    Model { obj_id: u32, path: PathBuf, source: splat::SplatError },
    #[error("3DGS model of object {obj_id}: no file {} (expected obj_{obj_id:06}.ply in the models directory)", path.display())]
    MissingModel { obj_id: u32, path: PathBuf },
    #[error("3DGS model of object {obj_id} at {}: {reason}", path.display())]
    UnusableModel { obj_id: u32, path: PathBuf, reason: String },
    #[error("GPU: {0}")]
    Render(#[from] render::RenderError),
    #[error(transparent)]
    Refine(#[from] refine::RefineError),
    #[error(transparent)]
    Bop(#[from] bop::BopError),
    #[error(transparent)]
    Synth(#[from] synth::SynthError),
    #[error("coarse pose: {0}")]
    Coarse(#[from] coarse::CoarseError),
    #[error("{}: {reason}", path.display())]
    BadFile { path: PathBuf, reason: String },
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("invalid input: {0}")]
    Invalid(String),
    #[error("no initial pose for this target: {0}")]
    NoInit(String),
    #[error("no mask for this target: {0}")]
    NoMask(String),
}

pub type Result<T, E = PipelineError> = std::result::Result<T, E>;

impl PipelineError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}
