//! BOP dataset I/O: models, cameras, ground truth, images, test targets,
//! and the results CSV.
//!
//! Units: BOP files are in millimetres; everything this crate returns is in
//! **metres** (mesh vertices, diameters and extents, pose translations,
//! depth images), and the results CSV writer converts back to millimetres.
//! Poses are `cam_from_obj: Se3`, `p_cam = R·p_obj + t` (BOP's
//! `cam_R_m2c`/`cam_t_m2c`).
//!
//! ```no_run
//! # fn main() -> bop::Result<()> {
//! let dataset = bop::Dataset::open("data/lmo")?;
//! let models_info = dataset.models_info()?;
//! for scene in dataset.split("test")?.scenes() {
//!     for frame in scene?.frames() {
//!         let rgb = frame.rgb()?;
//!         for gt in &frame.gt {
//!             let diameter_m = models_info[&gt.obj_id].diameter_m;
//!             # let _ = (&rgb, diameter_m);
//!         }
//!     }
//! }
//! # Ok(()) }
//! ```

mod dataset;
mod error;
mod images;
mod json;
mod mesh;
mod models_info;
mod results;
mod scene;

pub use dataset::{read_targets, Dataset, DatasetCamera, Split, Target};
pub use error::{BopError, Result};
pub use images::{sample_rgb_bilinear, rgb8_from_unit, unit_rgb, DepthMap, Mask};
pub use json::{read_json, ROTATION_TOLERANCE};
pub use mesh::Mesh;
pub use models_info::{read_models_info, ContinuousSymmetry, ModelInfo};
pub use results::{read_results, read_results_lenient, write_results, BadResultRow, ResultRow, ResultsWriter};
pub use scene::{BBox, Frame, FrameId, GtInfo, GtInstance, Scene};
