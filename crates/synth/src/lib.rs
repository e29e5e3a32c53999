//! Synthetic RGB-D frames with exact ground truth, from BOP meshes.
//!
//! A CPU z-buffer rasterizer ([`rasterize`]) draws BOP object models (the
//! meshes, on purpose not the Gaussian splatting model, so that nothing
//! tests the 3DGS model against itself). On it sit:
//! - [`generate`]: whole BOP datasets (RGB, degraded depth, masks, ground
//!   truth) with LM-O-like poses, clutter, occluders, textured backgrounds
//!   and changing light, deterministic for a seed;
//! - [`compute_masks`]: `mask/`, `mask_visib/` and `scene_gt_info.json` for
//!   an existing dataset, as bop_toolkit's `calc_gt_masks`/`calc_gt_info`;
//! - [`generate_nocs_data`]: Pose-Unet training crops of such frames, each
//!   randomised ([`randomise`]: backgrounds, occluders, box jitter, mask
//!   noise, camera degradations) so that they transfer to real frames, and
//!   the [`NocsDataManifest`] that says what a folder of crops was made from;
//! - [`overlay`] / [`write_overlays`]: those masks and boxes drawn on the
//!   frames, for a person to check.
//!
//! Units: metres everywhere (poses `cam_from_obj: Se3`, `p_cam = R·p + t`,
//! depth), converted to BOP's millimetres only in the files written.

mod bop_files;
pub mod color;
mod degrade;
mod error;
mod generate;
mod gt;
mod layout;
mod masks;
mod models;
pub mod nocs_data;
mod nocs_manifest;
pub mod randomise;
mod raster;
mod shade;
mod vis;

pub use bop_files::{write_camera_json, write_scene_camera, write_scene_gt, write_scene_gt_info, write_targets, GtPose};
pub use degrade::{degrade_depth, structural_holes, DepthNoise};
pub use error::{Result, SynthError};
pub use generate::{generate, lmo_camera, SynthConfig, SynthSummary, LMO_INTRINSICS};
pub use gt::{object_gt, ObjectGt, Visibility, BOP_VISIB_DELTA_M};
pub use layout::PoseRanges;
pub use masks::{compute_masks, frame_gt, MasksSummary};
pub use models::{copy_models, load_models, model_path, models_info};
pub use nocs_data::{cut_crop, generate_nocs_data, generate_real_nocs_data, object_nocs, NocsCrop, NocsDataConfig, NocsDataSummary, RealNocsConfig};
pub use nocs_manifest::{NocsDataManifest, NocsDataSource, RandomisationSettings, MANIFEST_FILE};
pub use randomise::{CropBackground, CropRandomisation};
pub use raster::{rasterize, GBuffer, Instance, Model};
pub use shade::{shade, Light};
pub use vis::{overlay, write_overlays, MaskSizeMismatch, PALETTE};
