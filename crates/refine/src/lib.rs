//! GS-refiner: render-and-compare refinement of an object pose on SE(3), the
//! pose refiner of GS2POSE (`shared/paper/gs2pose.tex`, "Pose Refiner").
//!
//! ```text
//! let mut refiner = Refiner::new(&ctx);                      // once per GPU context
//! let result = refiner.refine(&ctx, &observed, &gpu_model, &host_model, cam_from_obj, &RefineOptions::default())?;
//! result.cam_from_obj                                         // metres
//! ```
//!
//! Each iteration renders the model into a crop around the object
//! ([`CropWindow`]), evaluates `λ·L1 + (1−λ)·D-SSIM + β·L1_depth + σ·silhouette` on the GPU
//! (`render::loss`, the reference's masks and weights, σ the silhouette
//! term's against each crop pixel's share of the mask, docs/renderer.md) of the exposed render
//! `scale·rgb + offset` (a learned per-image affine), backpropagates it to
//! the pose twist and takes an Adam step on that twist, applied as
//! `exp(Δτ)·T` (camera refiner) or `T·exp(Δτ)` (object refiner).
//!
//! # The reference schedule as phases
//!
//! The authors' code runs 175 iterations in stages starting at 0/45/140/160
//! with rotation/translation learning rates 0.001/0.005 → 0.05/0.01 →
//! 0.001/0.01 → 0.01/0.01, exposure lr 0.01 and SH `f_rest` lr 0.001 in the
//! GS-light stage. [`RefineOptions::default`] maps them onto four phases:
//!
//! | iterations | phase | perturbation | lr φ (rad) | lr ρ (m) | SH |
//! |---|---|---|---|---|---|
//! | 0–44 (45) | camera refiner | left, `exp(τ)·T` | 0.001 | 0.005 | frozen |
//! | 45–139 (95) | object refiner | right, `T·exp(τ)` | 0.05 | 0.01 | frozen |
//! | 140–159 (20) | object refiner (fine) | right | 0.001 | 0.01 | frozen |
//! | 160–174 (15) | GS-light with the object refiner | right | 0.01 | 0.01 | `f_rest` lr 0.001, DC frozen |
//!
//! The first block's low rotation rate makes it the translation stage (the
//! paper: the camera refiner fixes translation); the large rotation rate of
//! the second makes it the rotation stage; the paper runs GS-light "during
//! the object refiner", hence the last block.
//! [`RefineOptions::with_light_schedule`]`(`[`LightSchedule::ObjectPhases`]`)`
//! lets the SH learn through all three object blocks instead (for scenes
//! lit unlike the model), `f_rest` at 0.01: at the reference's rate and share a
//! short run's SH barely move (a phase that learns the SH reports as
//! [`StageKind::Light`]). Adam's moments restart with
//! every phase (a twist means something else under the other
//! perturbation); the exposure's persist. A phase ends early once an update
//! has ‖Δτ‖ < `min_step` (1e-4). The switches in [`Stages`] drop phases for
//! the ablation: `camera: false` skips the left phases, `object: false`
//! freezes the pose in the right ones (a light phase then learns only the
//! SH), `light: false` freezes the SH. GS-ICP runs before the refiner, in
//! the `pipeline` crate.
//!
//! # Runs that take turns
//!
//! [`Refiner::refine`] is [`Refiner::start`] (the crop cut, the observation
//! uploaded), [`Refiner::advance`] (iterations up to a count) and
//! [`Refiner::finish`] (the rest, and the pose of lowest loss) in one.
//! Several runs may take turns on one refiner, each keeping its own
//! optimisers, mask and GS-light colours, and end where each would alone
//! (`tests/light.rs`): the pipeline races its refined starts through the
//! first iterations and lets only those still in front go on.
//!
//! # The crop
//!
//! A window larger than [`RefineOptions::max_crop_side`] is compared at that
//! size: the observation is binned into it ([`CropWindow::binning`]), and so
//! is a render made at the frame's resolution while the window is at most
//! [`RefineOptions::max_native_render_side`] pixels across (the GPU's
//! `render::GpuBinning`, the transposed binning in the backward). Render and
//! observation are then the same function of the pose; a per-splat filter
//! at the coarse size (`RenderSettings::pixel_scale`, the fallback for larger
//! windows) widens each splat before compositing and grows the silhouette,
//! which left the RGB-only convergence test 1.9–4.8 mm off.
//!
//! # Guard, outliers, units
//!
//! The result is the pose of lowest loss seen, the initial pose included,
//! so a diverging run never returns a pose worse (by the loss) than its
//! start. Once, after phase [`OutlierRejection::after_phase`], masked pixels
//! whose colour residual is above a high quantile (and an absolute floor),
//! or whose observed depth lies well in front of the render, leave the mask
//! (occluders the mask does not know); the observation is re-uploaded and the
//! best loss so far re-scored under the new mask. Poses are `cam_from_obj`
//! in metres, depth in metres; colours in the model's colour space.

mod adam;
pub mod crop;
pub mod error;
pub mod options;
pub mod refiner;
pub mod trace;

pub use crop::{CropWindow, ObservedFrame};
pub use error::{RefineError, Result};
pub use options::{LightOptions, MAX_NATIVE_RENDER_SIDE, LightSchedule, OutlierRejection, Perturbation, Phase, PlannedPhase, RefineOptions, StageKind, Stages, StepAdaptation};
pub use refiner::{IterationRecord, RefineResult, RefineRun, Refiner};
pub use trace::{Trace, TraceFrame};
