//! The plain CPU reference rasterizer: f64, readable, and the test oracle for
//! the GPU renderer. It computes exactly what `docs/renderer.md` specifies.
//! It is built with the crate's `reference` feature only: production code
//! renders on the GPU, and the crates whose tests and benches compare with
//! this oracle enable the feature in their dev-dependencies. The types it
//! shares with the GPU renderer ([`RenderSettings`], [`RenderOutput`],
//! [`crate::gradients`], [`crate::loss`]) are outside this module, so that
//! production code has them without the oracle.
//!
//! The pipeline is three steps, each public so that the GPU's intermediate
//! buffers can be compared with it: [`project`] (one [`Projection`] per
//! Gaussian), [`tile_lists`] (the visible Gaussians of each 16 × 16 tile,
//! or of the size the caller gives, in `(depth, index)` order) and [`rasterize`] (f64 images). [`render`] runs all
//! three; [`render_frame`] also keeps the intermediate results for
//! [`backward`], the reverse-mode pass. [`loss`] evaluates the refiner's loss
//! with its image gradients.

mod backward;
pub mod loss;
mod project;
mod raster;

pub use backward::{backward, backward_2d, backward_3d};
pub use project::{project, project_tiled, CullReason, ProjectedGaussian, Projection, TileRect};
pub use raster::{rasterize, tile_lists, RasterImages, TileLists, TILE_SIZE};

use lie::{Camera, Se3};

use crate::error::SplatError;
use crate::model::GaussianModel;
use crate::render_output::RenderOutput;
use crate::render_settings::{low_pass, RenderSettings};

/// Why a render (or its backward pass) refused its input.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("model: {0}")]
    InvalidModel(#[from] SplatError),
    #[error("camera has zero size ({width}x{height})")]
    EmptyCamera { width: u32, height: u32 },
    #[error("camera intrinsics unusable: {0}")]
    InvalidIntrinsics(String),
    #[error("pose cam_from_obj has a non-finite entry")]
    NonFinitePose,
    #[error("render settings: {0}")]
    InvalidSettings(String),
    #[error("Gaussian {index}: projection overflowed f64 ({what} is not finite)")]
    ProjectionOverflow { index: usize, what: &'static str },
    #[error("gradient image `{field}` has {len} pixels, expected {expected}")]
    GradientShape {
        field: &'static str,
        len: usize,
        expected: usize,
    },
    /// The frame handed to the backward pass was rendered from another model.
    #[error("frame does not fit the model: {field} is {len}, the model's is {expected}")]
    FrameMismatch {
        field: &'static str,
        len: usize,
        expected: usize,
    },
}

/// Everything one render computed, kept for the backward pass.
#[derive(Clone, Debug)]
pub struct Frame {
    pub cam_from_obj: Se3,
    pub camera: Camera,
    pub settings: RenderSettings,
    /// The SH degree actually evaluated: the model's, capped by the settings.
    pub sh_degree: u32,
    /// The NOCS box actually used (min, max), object frame.
    pub nocs_box: ([f64; 3], [f64; 3]),
    pub projections: Vec<Projection>,
    pub tiles: TileLists,
    pub images: RasterImages,
}

/// Renders `model` seen from `camera` at `cam_from_obj`.
pub fn render(
    model: &GaussianModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<RenderOutput, RenderError> {
    Ok(render_frame(model, cam_from_obj, camera, settings)?
        .images
        .to_render_output())
}

/// [`render`], keeping the projection, tile lists and f64 images for [`backward`].
pub fn render_frame(
    model: &GaussianModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<Frame, RenderError> {
    render_frame_tiled(model, cam_from_obj, camera, settings, TILE_SIZE)
}

/// [`render_frame`] with tiles of `tile_size` pixels: the images are the
/// same at any size, the tile lists and so each pixel's last contributor
/// (a position in its tile's list) are not.
pub fn render_frame_tiled(
    model: &GaussianModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
    tile_size: u32,
) -> Result<Frame, RenderError> {
    let projections = project_tiled(model, cam_from_obj, camera, settings, tile_size)?;
    let tiles = tile_lists(&projections, camera, tile_size);
    let images = rasterize(&projections, &tiles, camera, settings);
    Ok(Frame {
        cam_from_obj: *cam_from_obj,
        camera: *camera,
        settings: settings.clone(),
        sh_degree: effective_sh_degree(model, settings),
        nocs_box: nocs_box(model, settings)?,
        projections,
        tiles,
        images,
    })
}

pub(crate) fn effective_sh_degree(model: &GaussianModel, settings: &RenderSettings) -> u32 {
    settings
        .sh_degree
        .map_or(model.sh_degree, |d| d.min(model.sh_degree))
}

/// The NOCS box in f64: the settings' box, or the bounding box of the means.
/// An empty model gets the unit box (nothing is drawn with it).
pub(crate) fn nocs_box(
    model: &GaussianModel,
    settings: &RenderSettings,
) -> Result<([f64; 3], [f64; 3]), RenderError> {
    let to_f64 = |v: [f32; 3]| v.map(f64::from);
    if let Some((lo, hi)) = settings.nocs_box {
        let (lo, hi) = (to_f64(lo), to_f64(hi));
        if lo.iter().chain(&hi).any(|v| !v.is_finite()) || (0..3).any(|a| hi[a] < lo[a]) {
            return Err(RenderError::InvalidSettings(format!(
                "nocs_box must be finite with max ≥ min, got {lo:?}..{hi:?}"
            )));
        }
        return Ok((lo, hi));
    }
    Ok(model
        .bounding_box()
        .map_or(([0.0; 3], [1.0; 3]), |(lo, hi)| (to_f64(lo), to_f64(hi))))
}

/// Checks everything a render reads, so that bad input gives an error that
/// names it instead of a NaN image.
pub(crate) fn validate(
    model: &GaussianModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<(), RenderError> {
    if camera.width == 0 || camera.height == 0 {
        return Err(RenderError::EmptyCamera {
            width: camera.width,
            height: camera.height,
        });
    }
    let k = camera.intrinsics;
    if [k.fx, k.fy, k.cx, k.cy].iter().any(|v| !v.is_finite()) || k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(RenderError::InvalidIntrinsics(format!(
            "need finite values and positive focal lengths, got {k:?}"
        )));
    }
    let pose_finite = cam_from_obj
        .rotation
        .matrix()
        .iter()
        .chain(cam_from_obj.translation.iter())
        .all(|v| v.is_finite());
    if !pose_finite {
        return Err(RenderError::NonFinitePose);
    }
    if !(settings.near.is_finite() && settings.near > 0.0) {
        return Err(RenderError::InvalidSettings(format!(
            "near must be finite and > 0, got {}",
            settings.near
        )));
    }
    low_pass(settings.pixel_scale).map_err(RenderError::InvalidSettings)?;
    if settings.background.iter().any(|v| !v.is_finite()) {
        return Err(RenderError::InvalidSettings(format!(
            "background must be finite, got {:?}",
            settings.background
        )));
    }
    model.validate()?;
    Ok(())
}
