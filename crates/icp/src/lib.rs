//! GS-ICP (GS2POSE, subsection "GS-ICP"): corrects the depth — and, with
//! [`Dof::Full`], the whole pose — of a coarse `cam_from_obj` by registering
//! the 3DGS model to the observed depth.
//!
//! - P_source: one ray per mask pixel (on a regular grid) from the camera
//!   centre into the model; [`GaussianRaycaster`] holds a BVH over the
//!   Gaussians in the object frame, built once per model, and answers rays
//!   for any pose ([`HitRule`] says which Gaussian a ray hits).
//! - P_target: the depth inside the mask, back-projected through K,
//!   voxel-down-sampled, cleaned of outliers, with normals ([`TargetCloud`]).
//! - [`register`]: coarse-to-fine, trimmed, Tukey-weighted point-to-plane
//!   ICP; returns the pose with the inlier fraction and the residual, so the
//!   caller can reject a failed registration, or an [`IcpError`] when the
//!   frame is not registrable (empty mask, no depth, NaN pose, …).
//!
//! Units: metres everywhere (model, depth, poses); poses are
//! `cam_from_obj: Se3` with `p_cam = R·p_obj + t`.
//!
//! ```no_run
//! # fn main() -> Result<(), icp::IcpError> {
//! # let (model, camera, depth_m, mask, coarse): (splat::GaussianModel, lie::Camera, Vec<f32>, Vec<bool>, lie::Se3) = todo!();
//! let raycaster = icp::GaussianRaycaster::new(&model, icp::HitRule::default())?;
//! let observation = icp::Observation::new(camera, &depth_m, &mask)?;
//! let result = icp::register(&raycaster, &observation, &coarse, &icp::IcpOptions::default())?;
//! if result.inlier_fraction > 0.5 {
//!     let refined = result.cam_from_obj;
//!     # let _ = refined;
//! }
//! # Ok(()) }
//! ```

mod error;
mod observation;
mod raycast;
mod register;
mod target;

pub use error::IcpError;
pub use observation::Observation;
pub use raycast::{mask_pixels, GaussianRaycaster, HitRule, SourceCloud};
pub use register::{register, register_to, Dof, IcpOptions, Registration};
pub use target::{TargetCloud, TargetOptions};
