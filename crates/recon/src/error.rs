//! What reconstruction refuses, and why.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ReconError {
    #[error("no training views: every view was held out or none was given")]
    NoViews,
    #[error("view {view}: `{field}` has {len} pixels, the {width}x{height} camera has {expected}")]
    ViewSize { view: usize, field: &'static str, len: usize, expected: usize, width: u32, height: u32 },
    #[error("view {view}: the mask is empty (the object is not in the crop)")]
    EmptyMask { view: usize },
    #[error("view {view}: cam_from_obj has a non-finite entry")]
    NonFinitePose { view: usize },
    #[error("view {view}: `{field}` is not finite at pixel {pixel}")]
    NonFinite { view: usize, field: &'static str, pixel: usize },
    #[error("split {split} has no ground-truth instance of object {obj_id} in front of its camera")]
    NoInstances { obj_id: u32, split: String },
    #[error("the initial model is empty")]
    EmptyModel,
    #[error("option `{field}`: {problem}")]
    InvalidOption { field: &'static str, problem: String },
    #[error("frame list {}: {source}", path.display())]
    FrameListRead { path: PathBuf, source: std::io::Error },
    #[error("frame list {}: not a JSON list of {{\"scene_id\", \"im_id\"}} entries: {source}", path.display())]
    FrameListJson { path: PathBuf, source: serde_json::Error },
    #[error("frame list {}: lists no frame{}", path.display(), obj_id.map(|id| format!(" of object {id}")).unwrap_or_default())]
    FrameListEmpty { path: PathBuf, obj_id: Option<u32> },
    #[error("listed frame (scene {scene_id}, image {im_id}) is not in the dataset: {source}")]
    ListedFrameMissing { scene_id: u32, im_id: u32, source: bop::BopError },
    #[error("held-out frame (scene {scene_id}, image {im_id}) gives no view of object {obj_id}: its visib_fract is below {visib_min} or the object is outside the image")]
    HeldOutFrameUnusable { scene_id: u32, im_id: u32, obj_id: u32, visib_min: f64 },
    #[error("listed frame (scene {scene_id}, image {im_id}) has no ground truth of object {obj_id} in {}", path.display())]
    ListedFrameWithoutObject { scene_id: u32, im_id: u32, obj_id: u32, path: PathBuf },
    #[error(transparent)]
    Render(#[from] render::RenderError),
    #[error(transparent)]
    Backward(#[from] render::BackwardError),
    #[error(transparent)]
    Loss(#[from] render::loss::LossError),
    #[error(transparent)]
    Splat(#[from] splat::SplatError),
    #[error(transparent)]
    Lie(#[from] lie::LieError),
    #[error(transparent)]
    Bop(#[from] bop::BopError),
    #[error(transparent)]
    Synth(#[from] synth::SynthError),
    #[error("writing {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("writing image {path}: {source}")]
    Image { path: PathBuf, source: image::ImageError },
    #[error("writing JSON {path}: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
}

pub type Result<T, E = ReconError> = std::result::Result<T, E>;
