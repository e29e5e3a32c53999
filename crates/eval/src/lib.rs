//! BOP pose evaluation that agrees with bop_toolkit: ADD(-S) at 0.1·d,
//! rotation < 5° (and translation < 1 cm), MSSD at 0.2·d, MSPD at 10 px,
//! the BOP19 average recalls of MSSD, MSPD and VSD and their mean AR, per
//! object and over all targets. [`Scores`] names the report's keys.
//!
//! ```no_run
//! # fn main() -> eval::Result<()> {
//! let dataset = bop::Dataset::open("data/lmo")?;
//! let split = dataset.split("test")?;
//! let results = bop::read_results("gs2pose_lmo-test.csv".as_ref())?;
//! let targets = dataset.targets_bop19()?;
//! let metrics = [eval::Metric::Ad, eval::Metric::Rete, eval::Metric::Mssd, eval::Metric::Mspd];
//! let report = eval::evaluate(&dataset, &split, &results, &targets, &eval::EvalOptions::bop19(&metrics))?;
//! println!("{report}");
//! report.write_json("scores.json".as_ref())?;
//! # Ok(()) }
//! ```
//!
//! Units: poses are `cam_from_obj: Se3` (p_cam = R·p + t) with translations
//! in metres, model points and depth in metres, as the `bop` crate returns
//! them; the thresholds are BOP's (15 mm, 1 cm, fractions of the diameter,
//! pixels at 640 px width) expressed in those units.
//!
//! Known differences from bop_toolkit:
//! - The `bop` crate snaps ground-truth and estimated rotations, and the
//!   discrete symmetries, to the nearest rotation matrix; bop_toolkit uses
//!   the matrices as stored. LM-O's ground truth is up to 9.4e-3 from
//!   orthonormal (max |RᵀR − I|); snapping it moves a model point by up to
//!   0.5 % of its distance from the model origin (about 0.5 mm on LM-O), so
//!   an error within that of a threshold may be judged the other way.
//! - Rotation error is the geodesic angle (via the logarithm) rather than
//!   `acos` of the trace, identical up to rounding.
//! - The MSPD scale 640 / width uses each frame's image width (from
//!   `camera.json`, else the colour image); bop_toolkit takes the split's
//!   nominal `im_size`. They differ only for datasets of mixed sizes.
//! - VSD is skipped, with a note in the report, when a target scene has no
//!   `depth/` folder; bop_toolkit fails there.
//! - VSD renders with the `synth` crate's rasterizer instead of
//!   bop_toolkit's OpenGL renderer; edge pixels may differ.

mod error;
mod evaluate;
mod matching;
mod pose_error;
mod report;
mod symmetry;
mod vsd;

pub use error::{EvalError, Result};
pub use evaluate::{evaluate, read_targets, EvalOptions, GtValidity, Metric};
pub use matching::{match_poses, top_estimates, Candidate};
pub use pose_error::{
    rotation_error_deg, sphere_projections_overlap, translation_error_m, GtPose, ModelPoints,
};
pub use report::{Report, Scores};
pub use symmetry::{symmetry_transformations, BOP19_MAX_SYM_DISC_STEP};
pub use vsd::{bop19_vsd_taus, render_depth, vsd, BOP19_VSD_DELTA_M};
