//! NOCS images and what their values mean: normalised object coordinates in
//! the object's axis-aligned box, on a pixel grid that may be a resampled
//! crop of the camera frame.

use nalgebra::Vector3;

use crate::error::{CoarseError, Result};

/// The box NOCS values are normalised to, object frame, metres:
/// `p = min_m + n·(max_m − min_m)` for `n ∈ [0, 1]³` (the renderer's step 12
/// inverted, with `splat::RenderSettings::nocs_box`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NocsBox {
    pub min_m: Vector3<f64>,
    pub max_m: Vector3<f64>,
}

impl NocsBox {
    /// Checks that the box is finite and has positive extent on every axis.
    pub fn new(min_m: Vector3<f64>, max_m: Vector3<f64>) -> Result<Self> {
        let size = max_m - min_m;
        if !(min_m.iter().chain(max_m.iter()).all(|v| v.is_finite()) && size.iter().all(|&s| s > 0.0)) {
            return Err(CoarseError::InvalidBox(format!("min {min_m:?} max {max_m:?} must be finite with max > min")));
        }
        Ok(Self { min_m, max_m })
    }

    /// The BOP model box (`models_info.json`).
    pub fn from_model_info(info: &bop::ModelInfo) -> Result<Self> {
        Self::new(info.min_m, info.min_m + info.size_m)
    }

    /// Object-frame point of a NOCS value.
    pub fn object_point(&self, nocs: [f32; 3]) -> Vector3<f64> {
        let n = Vector3::new(f64::from(nocs[0]), f64::from(nocs[1]), f64::from(nocs[2]));
        self.min_m + n.component_mul(&(self.max_m - self.min_m))
    }

    /// NOCS value of an object-frame point (the renderer's normalisation).
    pub fn nocs(&self, p_obj_m: &Vector3<f64>) -> [f32; 3] {
        let n = (p_obj_m - self.min_m).component_div(&(self.max_m - self.min_m));
        [n.x as f32, n.y as f32, n.z as f32]
    }
}

/// Where the pixels of a (resampled) crop lie in the camera frame: the centre
/// of crop pixel `(i, j)` is frame point `(x0 + scale·i, y0 + scale·j)`, in the
/// frame's convention (pixel centres at integer coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropWindow {
    pub x0: f64,
    pub y0: f64,
    /// Frame pixels per crop pixel.
    pub scale: f64,
}

impl CropWindow {
    /// The full frame itself: crop pixel = frame pixel.
    pub const IDENTITY: Self = Self { x0: 0.0, y0: 0.0, scale: 1.0 };

    /// A square window of `side_px` frame pixels whose top-left edge is at
    /// frame pixel `(left, top)` (an edge, so pixel `left` is its first
    /// column), resampled to `size` × `size` crop pixels.
    pub fn square(left: f64, top: f64, side_px: f64, size: u32) -> Self {
        let scale = side_px / f64::from(size);
        // Crop pixel i covers frame [left − ½ + i·s, left − ½ + (i+1)·s].
        Self { x0: left - 0.5 + 0.5 * scale, y0: top - 0.5 + 0.5 * scale, scale }
    }

    /// The square window the Pose-Unet sees for an object box (`bbox`, frame
    /// pixels): centred on the box, `crop_scale` times its larger side (at
    /// least 1 pixel), resampled to `size`²; its training crops are cut
    /// with it too.
    pub fn around_box(bbox: &bop::BBox, crop_scale: f64, size: u32) -> Self {
        let side = crop_scale * f64::from(bbox.width.max(bbox.height).max(1));
        let centre_x = f64::from(bbox.x) + 0.5 * f64::from(bbox.width);
        let centre_y = f64::from(bbox.y) + 0.5 * f64::from(bbox.height);
        Self::square(centre_x - 0.5 * side, centre_y - 0.5 * side, side, size)
    }

    /// Frame pixel coordinates of crop pixel `(i, j)`'s centre.
    pub fn frame_from_crop(&self, i: f64, j: f64) -> [f64; 2] {
        [self.x0 + self.scale * i, self.y0 + self.scale * j]
    }
}

/// A NOCS image: per pixel a normalised object coordinate, and optionally the
/// network's confidence in it, row-major from the top-left.
#[derive(Clone, Debug, PartialEq)]
pub struct NocsImage {
    pub width: u32,
    pub height: u32,
    /// Values in [0, 1]³ on the object (anything off it).
    pub nocs: Vec<[f32; 3]>,
    /// Probability in [0, 1] that the NOCS value is right, when the net has one.
    pub confidence: Option<Vec<f32>>,
    /// Where these pixels are in the camera frame.
    pub window: CropWindow,
}

impl NocsImage {
    pub(crate) fn check(&self) -> Result<()> {
        let n = self.width as usize * self.height as usize;
        let mismatch = |what, got: usize| CoarseError::ShapeMismatch { what, expected: format!("{n} values ({}x{})", self.width, self.height), got: got.to_string() };
        if self.nocs.len() != n {
            return Err(mismatch("NOCS image", self.nocs.len()));
        }
        match &self.confidence {
            Some(c) if c.len() != n => Err(mismatch("NOCS confidence", c.len())),
            _ => Ok(()),
        }
    }
}
