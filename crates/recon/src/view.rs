//! One observed view of the object: a crop, its camera and its pose.

use lie::{Camera, Se3};

use crate::error::{ReconError, Result};
use bop::FrameId;

/// An observed crop of the object. Every image is `camera.width × camera.height`,
/// row-major, origin top-left.
#[derive(Clone, Debug)]
pub struct View {
    /// The crop's camera (a full camera shifted with [`Camera::crop`]).
    pub camera: Camera,
    /// `p_cam = R·p_obj + t`, translation in metres.
    pub cam_from_obj: Se3,
    /// sRGB colour in [0, 1]; pixels off the mask are ignored (set to the
    /// render background, black, before the loss sees them).
    pub rgb: Vec<[f32; 3]>,
    /// The object's visible pixels.
    pub mask: Vec<bool>,
    /// Camera-z depth in metres, ≤ 0 where unknown; `None`: no depth term.
    pub depth: Option<Vec<f32>>,
    /// The BOP frame it was cut from; `None` for rendered views.
    pub frame: Option<FrameId>,
}

impl View {
    pub fn pixels(&self) -> usize {
        self.camera.width as usize * self.camera.height as usize
    }

    /// Checks the shapes, the pose and the values; `index` names the view in errors.
    pub fn validate(&self, index: usize) -> Result<()> {
        let expected = self.pixels();
        let size = |field, len| {
            if len == expected {
                Ok(())
            } else {
                Err(ReconError::ViewSize {
                    view: index,
                    field,
                    len,
                    expected,
                    width: self.camera.width,
                    height: self.camera.height,
                })
            }
        };
        size("rgb", self.rgb.len())?;
        size("mask", self.mask.len())?;
        if let Some(depth) = &self.depth {
            size("depth", depth.len())?;
        }
        if !self.cam_from_obj.matrix().iter().all(|v| v.is_finite()) {
            return Err(ReconError::NonFinitePose { view: index });
        }
        if let Some(pixel) = self.rgb.iter().position(|c| c.iter().any(|v| !v.is_finite())) {
            return Err(ReconError::NonFinite { view: index, field: "rgb", pixel });
        }
        if let Some(pixel) = self.depth.iter().flatten().position(|d| !d.is_finite()) {
            return Err(ReconError::NonFinite { view: index, field: "depth", pixel });
        }
        if !self.mask.iter().any(|&m| m) {
            return Err(ReconError::EmptyMask { view: index });
        }
        Ok(())
    }

    /// The colour the loss compares with: the observation on the mask, the
    /// render background (black) off it.
    pub(crate) fn masked_rgb(&self) -> Vec<[f32; 3]> {
        self.rgb.iter().zip(&self.mask).map(|(&c, &m)| if m { c } else { [0.0; 3] }).collect()
    }

    /// Depth on the mask only (0 = no depth elsewhere).
    pub(crate) fn masked_depth(&self) -> Option<Vec<f32>> {
        let depth = self.depth.as_ref()?;
        Some(depth.iter().zip(&self.mask).map(|(&d, &m)| if m { d } else { 0.0 }).collect())
    }
}

/// Splits `views` into (training, held-out): with `held_out_every = k > 0`
/// every k-th view (indices 0, k, 2k, …) is held out; 0 holds out none.
pub fn split_held_out(views: Vec<View>, held_out_every: usize) -> (Vec<View>, Vec<View>) {
    if held_out_every == 0 {
        return (views, Vec::new());
    }
    let (held_out, train): (Vec<_>, Vec<_>) =
        views.into_iter().enumerate().partition(|(i, _)| i % held_out_every == 0);
    (train.into_iter().map(|(_, v)| v).collect(), held_out.into_iter().map(|(_, v)| v).collect())
}
