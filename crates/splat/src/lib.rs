//! The 3D Gaussian Splatting object model, the types a render and its loss
//! exchange with their callers, and (with the `reference` feature) the CPU
//! reference rasterizer that the GPU renderer is tested against.

pub mod adam;
pub mod binning;
pub mod error;
pub mod gradients;
pub mod init;
pub mod loss;
pub mod model;
pub mod ply;
#[cfg(feature = "reference")]
pub mod reference;
pub mod render_output;
pub mod render_settings;
pub mod sh;
pub mod ssim;

pub use error::{PlyProblem, SplatError};
pub use init::{sample_mesh_surface, InitOptions, SurfaceSamples};
pub use model::GaussianModel;
pub use render_output::RenderOutput;
pub use render_settings::RenderSettings;
