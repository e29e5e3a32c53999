//! 3DGS reconstruction of one object from posed views (step (a) of the
//! pipeline): the INRIA optimisation — Adam with per-group learning rates,
//! `(1 − λ)·L1 + λ·D-SSIM` (+ depth L1) plus a silhouette term against the
//! mask, clone/split/prune by the view-space gradient, opacity resets, SH
//! degree steps — on the GPU renderer, loss and backward of `render`.
//!
//! ```text
//! let views = mesh_views(&mesh, path, &MeshViewOptions::default())?;
//! let (train, held_out) = split_held_out(views, 8);
//! let init = init_from_mesh(&mesh, 5_000, 3, seed)?;
//! let (model, report) = reconstruct(&train, init, &ReconOptions::new(3_000), |p| ...)?;
//! model.rescaled(1000.0).save_ply("obj_000001.ply")?;   // BOP millimetres
//! ```
//!
//! Units: metres everywhere inside (poses, depth, the model); the saved PLY
//! is rescaled to the BOP model's millimetres by the caller.
//!
//! The Adam step runs on the GPU beside the backward; the host takes over
//! only for densification and opacity resets. Float atomics in the backward
//! make runs reproducible for a seed only up to summation order on the GPU.

mod adam;
mod alpha;
mod densify;
mod error;
mod frames;
mod gpu_adam;
mod mesh_views;
mod metrics;
mod shaders;
mod train;
mod view;

pub use adam::{AdamConfig, AdamState, RowRates};
pub use densify::{densify_and_prune, reset_opacity, DensifyCounts, DensifyOptions, DensifyStats, Densified};
pub use error::{ReconError, Result};
pub use bop::FrameId;
pub use frames::{frame_sampling, frame_views, frame_views_holding_out, read_frame_list, read_frame_list_all, FrameViewOptions};
pub use mesh_views::{fibonacci_sphere, init_from_mesh, init_in_box, look_at, mesh_views, MeshViewOptions, ViewSampling};
pub use metrics::{evaluate, masked_psnr, silhouette_iou, write_grid, write_json, Evaluation, ViewScores};
pub use shaders::kernels;
pub use train::{reconstruct, reconstruct_on, scene_extent, LearningRates, Progress, ReconOptions, ReconReport, Schedule};
pub use view::{split_held_out, View};
