//! The coarse pose stage of GS2POSE: Pose-Unet predicts a NOCS image of the
//! object crop; every trusted pixel is a 2D-3D correspondence (pixel ↔ point
//! in the object's box); PnP inside RANSAC turns them into `cam_from_obj`.
//!
//! Units: metres for object points and translations, pixels for image
//! coordinates (OpenCV pinhole, pixel centres at integers).
//!
//! ```text
//! PoseNet::predict(frame, mask, bbox, obj_id) ──▶ NocsPrediction { nocs, mask }
//! estimate_coarse(&nocs, &mask, &intrinsics, &model_box, &options) ──▶ CoarsePose
//! TemplateBank::hypotheses(&observation, &intrinsics, &options)   ──▶ Vec<TemplateHypothesis>
//! ```
//!
//! The second path needs no trained net: a bank of rendered views of the
//! object model ([`templates`]).

mod correspondences;
mod error;
mod nocs;
mod pnp;
mod posenet;
pub mod templates;

pub use correspondences::{select_correspondences, Correspondence, CorrespondenceOptions};
pub use error::{CoarseError, Result};
pub use nocs::{CropWindow, NocsBox, NocsImage};
pub use templates::{MatchOptions, TemplateBank, TemplateHypothesis, TemplateObservation, TemplateOptions};
pub use pnp::{solve_pnp_ransac, PoseHypothesis, RansacOptions, RansacResult};
pub use posenet::{
    find_runtime_library, prefer_runtime_library, runtime_library_in, NocsPrediction, PoseNet, TrainingSource, FORMAT_VERSION, META_CROP_SCALE, META_FORMAT, META_INPUT_SIZE, META_NOCS_BOXES, META_OBJECT_IDS, META_RGB_MEAN,
    META_RGB_STD, META_TRAINING_COMMAND, META_TRAINING_DATA,
};

/// Options of [`estimate_coarse`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CoarseOptions {
    pub correspondences: CorrespondenceOptions,
    pub ransac: RansacOptions,
}

/// The coarse pose and how it was found.
#[derive(Clone, Debug, PartialEq)]
pub struct CoarsePose {
    /// The best hypothesis, refined on its inliers.
    pub best: PoseHypothesis,
    /// Distinct runners-up, best first (`ransac.num_hypotheses − 1` at most).
    pub alternatives: Vec<PoseHypothesis>,
    /// Correspondences that passed the filters.
    pub correspondences: usize,
    pub ransac_iterations: usize,
}

impl CoarsePose {
    /// The best pose and the runners-up, best first.
    pub fn poses(&self) -> Vec<lie::Se3> {
        std::iter::once(&self.best).chain(&self.alternatives).map(|h| h.cam_from_obj).collect()
    }
}

/// The pipeline's one call: pose of the object whose NOCS image (normalised
/// to `model_box`) is `nocs`, inside `mask` (same pixels as `nocs`), seen by a
/// camera with the frame intrinsics `intrinsics`.
pub fn estimate_coarse(nocs: &NocsImage, mask: &bop::Mask, intrinsics: &lie::Intrinsics, model_box: &NocsBox, options: &CoarseOptions) -> Result<CoarsePose> {
    let correspondences = select_correspondences(nocs, mask, model_box, &options.correspondences)?;
    let RansacResult { mut hypotheses, iterations } = solve_pnp_ransac(&correspondences, intrinsics, &options.ransac)?;
    let best = hypotheses.remove(0);
    Ok(CoarsePose { best, alternatives: hypotheses, correspondences: correspondences.len(), ransac_iterations: iterations })
}
