//! 2D-3D correspondences from a NOCS image: which pixels to trust.
//!
//! The reference implementation keeps pixels whose 8-bit NOCS brightness is
//! ≥ 120 and whose Sobel gradient is < 40: dark NOCS values are where the net
//! blends into the black background, and steep gradients sit on edges and
//! self-occlusion boundaries where a pixel mixes two surfaces
//! ([`CorrespondenceOptions::reference`]). Our NOCS is the point in the
//! object's box, `(p − min)/size`, so a dark value is also the whole corner
//! of the object nearest `min`: the brightness filter drops about half of
//! the object, on one side. The defaults keep the gradient filter only
//! (measured in `crates/coarse/tests/lmo_heldout.rs`).

use nalgebra::Vector3;

use crate::error::{CoarseError, Result};
use crate::nocs::{NocsBox, NocsImage};

/// Which NOCS pixels become correspondences. Brightness and gradient are on
/// the [0, 1] scale of the NOCS values (the reference's 8-bit 120 and 40 are
/// 120/255 and 40/255), both of the per-pixel mean of the three channels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrespondenceOptions {
    /// Pixels with lower confidence are dropped (ignored when the image has none).
    pub min_confidence: f32,
    /// Pixels with a darker mean NOCS value are dropped; 0 keeps all.
    pub min_brightness: f32,
    /// Pixels whose 3×3 Sobel gradient magnitude of the mean NOCS value is at
    /// least this are dropped; `None` keeps all.
    pub max_gradient: Option<f32>,
    /// At most this many correspondences, taken evenly over the survivors, to
    /// bound the RANSAC cost on large crops.
    pub max_correspondences: usize,
}

impl CorrespondenceOptions {
    /// The reference code's filters: confidence ≥ 0.5, brightness ≥ 120/255,
    /// gradient < 40/255.
    pub fn reference() -> Self {
        Self { min_confidence: 0.5, min_brightness: 120.0 / 255.0, ..Self::default() }
    }
}

impl Default for CorrespondenceOptions {
    /// The gradient filter alone. On the 25 held-out real LM-O frames (179
    /// targets, the shipped net) the reference filters give a median
    /// rotation error of 20.7° and ADD(-S) 11 %; without the brightness
    /// filter 13.5° / 17 %, and the confidence filter then changes little
    /// (13.2° / 21 %, with the wider RANSAC threshold 12.7° / 26 %).
    fn default() -> Self {
        Self { min_confidence: 0.0, min_brightness: 0.0, max_gradient: Some(40.0 / 255.0), max_correspondences: 4000 }
    }
}

/// One pixel and the object point the NOCS image says it shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    /// Frame pixel coordinates (u, v) of the pixel centre.
    pub pixel: [f64; 2],
    /// Object-frame point, metres.
    pub p_obj_m: Vector3<f64>,
}

/// The correspondences of `nocs` inside `mask` (same size as the NOCS image)
/// that pass the filters of `options`.
pub fn select_correspondences(nocs: &NocsImage, mask: &bop::Mask, model_box: &NocsBox, options: &CorrespondenceOptions) -> Result<Vec<Correspondence>> {
    nocs.check()?;
    if (mask.width, mask.height) != (nocs.width, nocs.height) {
        return Err(CoarseError::ShapeMismatch { what: "mask", expected: format!("{}x{} (the NOCS image)", nocs.width, nocs.height), got: format!("{}x{}", mask.width, mask.height) });
    }
    if mask.inside.len() != nocs.nocs.len() {
        return Err(CoarseError::ShapeMismatch { what: "mask pixels", expected: nocs.nocs.len().to_string(), got: mask.inside.len().to_string() });
    }
    if !mask.inside.iter().any(|&m| m) {
        return Err(CoarseError::EmptyMask);
    }
    let (w, h) = (nocs.width as usize, nocs.height as usize);
    let brightness: Vec<f32> = nocs.nocs.iter().map(|c| (c[0] + c[1] + c[2]) / 3.0).collect();
    let keep = |idx: usize| -> bool {
        let c = nocs.nocs[idx];
        if !mask.inside[idx] || !c.iter().all(|v| v.is_finite()) || brightness[idx] < options.min_brightness {
            return false;
        }
        // A NaN confidence fails this test too.
        let confident = |conf: &Vec<f32>| conf[idx] >= options.min_confidence;
        if nocs.confidence.as_ref().is_some_and(|conf| !confident(conf)) {
            return false;
        }
        options.max_gradient.is_none_or(|max| sobel_magnitude(&brightness, w, h, idx % w, idx / w) < max)
    };
    let kept: Vec<usize> = (0..w * h).filter(|&i| keep(i)).collect();
    let stride = kept.len().div_ceil(options.max_correspondences.max(1)).max(1);
    Ok(kept
        .into_iter()
        .step_by(stride)
        .map(|idx| Correspondence {
            pixel: nocs.window.frame_from_crop((idx % w) as f64, (idx / w) as f64),
            p_obj_m: model_box.object_point(nocs.nocs[idx]),
        })
        .collect())
}

/// |∇| of the 3×3 Sobel operator (unnormalised, as OpenCV's), with the border
/// replicated.
fn sobel_magnitude(img: &[f32], w: usize, h: usize, x: usize, y: usize) -> f32 {
    let at = |dx: isize, dy: isize| {
        let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
        let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
        img[yy * w + xx]
    };
    let gx = (at(1, -1) + 2.0 * at(1, 0) + at(1, 1)) - (at(-1, -1) + 2.0 * at(-1, 0) + at(-1, 1));
    let gy = (at(-1, 1) + 2.0 * at(0, 1) + at(1, 1)) - (at(-1, -1) + 2.0 * at(0, -1) + at(1, -1));
    gx.hypot(gy)
}
