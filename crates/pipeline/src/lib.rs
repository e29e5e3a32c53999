//! GS2POSE end to end: for each target, an initial pose ([`Init`]: the
//! coarse stage's hypotheses from the template bank or the Pose-Unet and
//! PnP, ground truth plus exact noise, or another method's CSV), a mask ([`masks`]), GS-ICP against the depth and the GS-refiner
//! ([`Estimator`]); over a BOP split with resume ([`run_dataset`]), its options
//! as the command line spells them ([`RunCommand`]). The CLI's `gs2pose run`
//! and the Python module are thin shells over this crate.
//!
//! ```text
//! let mut estimator = Estimator::new(GpuContext::new()?);
//! let mut models = ModelLibrary::new("models_3dgs/", ModelUnits::Millimetres);
//! let model = models.get(estimator.ctx(), obj_id)?;
//! let image = TargetImage { rgb, depth_m, mask, occluders: None, camera };
//! let templates = TemplateInit::new(TemplateOptions::default(), MatchOptions::default());
//! let mut coarse = CoarseStage { templates: Some(templates), posenet: None, starts: DEFAULT_COARSE_STARTS };
//! let estimate = estimator.estimate(model, &image, Init::Coarse(coarse.sources(&mut |note| eprintln!("{note}"))), &PipelineOptions::default())?;
//! estimate.cam_from_obj                                   // metres
//! ```
//!
//! Units: metres and `cam_from_obj: Se3` inside; millimetres only in BOP
//! files and the JSON log.

pub mod args;
pub mod error;
pub mod estimator;
mod fit;
mod icp_stage;
pub mod init;
pub mod masks;
pub mod models;
pub mod run;
pub mod stages;
pub mod templates;
pub mod vis;

pub use args::{images_of, EstimateArgs, ImageKey, ImageList, ImageSelection, RunArgs, RunCommand, Shard};
pub use error::{PipelineError, Result};
pub use estimator::{Estimate, Estimator, IcpStarts, PipelineOptions, Race, RefinedStart, ScoredStart, Stage, StageRecord, TargetImage, DEPTH_WEIGHT_PER_M, CONFIDENT_LEAD, LIGHT_SCHEDULE, RACE, RACE_MARGIN, REFINED_STARTS, REFINE_ITERATIONS, SILHOUETTE_WEIGHT, TRANSLATION_LR_SCALE};
pub use init::{DEFAULT_COARSE_STARTS, Init, CoarseInit, CoarseSource, CoarseSources, CoarseStage, CsvPoses, GtNoise, InstanceKey};
pub use masks::{nearest_to_pose, CandidateMask, Detections};
pub use models::{ModelLibrary, ModelUnits, ObjectModel, ICP_HIT_RULE};
pub use run::{run_dataset, InitSource, MaskSource, RunConfig, RunProgress, RunSummary};
pub use refine::LightSchedule;
pub use stages::Stages;
pub use templates::TemplateInit;
pub use coarse::{MatchOptions, TemplateOptions};
pub use vis::{Overlay, Stroke};
