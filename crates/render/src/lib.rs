//! The wgpu splatting renderer: compute kernels that render a
//! [`splat::GaussianModel`] exactly as `docs/renderer.md` specifies (the CPU
//! reference in `splat::reference` is the oracle).
//!
//! ```text
//! let ctx = GpuContext::new()?;
//! let mut renderer = Renderer::new(&ctx);
//! let model = GpuModel::upload(&ctx, &gaussians)?;
//! let frame = renderer.render(&ctx, &model, &cam_from_obj, &camera, &RenderSettings::default())?;
//! let images: RenderOutput = frame.read(&ctx)?;
//! ```

pub mod backward;
pub mod binning;
mod buffers;
pub mod context;
pub mod error;
pub mod forward;
pub mod loss;
pub mod model;
pub mod scan;
pub mod shaders;
pub mod sort;
pub mod profile;

pub use backward::{
    Backward, BACKWARD_CHUNK_LEN, BackwardError, BackwardOptions, BackwardVariant, FloatAtomics, GpuGradients, GpuImageGradients, PixelGradient,
};
pub use buffers::{read_back, Span};
pub use scan::params_buffer;
pub use context::{GpuContext, GpuFeatures};
pub use error::{RenderError, Result};
pub use forward::{chunk_workgroups, GpuFrame, Projected, Renderer, TileSize, CHUNK_LEN};
pub use binning::{BinningError, GpuBinning};
pub use model::GpuModel;
