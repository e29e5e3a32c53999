//! How well a pose's silhouette explains a target's mask: the window the
//! fits render into, the observation averaged down to it, and the scores
//! ([`FitWindow::overlap`], [`FitWindow::colour_distance`]) that rank the
//! coarse hypotheses, align them and accept or reject ICP and realignments.

use lie::{Camera, Intrinsics};
use splat::{RenderOutput, RenderSettings};

use crate::error::{PipelineError, Result};
use crate::estimator::TargetImage;

/// Rendered depth within this of the observed one counts as agreeing in the
/// fit score, metres.
const FIT_DEPTH_TOLERANCE_M: f32 = 0.01;

/// The fit window is rendered with its longer side at most this many
/// pixels: blocks of `stride × stride` frame pixels are one render pixel.
/// A target's eight hypotheses cost 40 renders of it; a large object's
/// window at frame resolution (up to ≈ 400² on LM-O) has six times the
/// pixels to sort and rasterize of a 160² one, while the silhouette's area
/// and centroid, what the fits measure, come out within 1 % and half a
/// pixel from its blocks (`a_large_mask_is_scored_in_blocks_…`).
const MAX_FIT_SIDE: usize = 160;

/// Where the fit scores render: the mask's bounding box grown by half its
/// size on each side, clipped to the frame, in blocks of `stride` frame
/// pixels; and the observation averaged over each block as the render is
/// (`RenderSettings::pixel_scale`).
pub(crate) struct FitWindow {
    x0: usize,
    y0: usize,
    stride: usize,
    pub camera: Camera,
    /// At least half the block's frame pixels are masked (a tie counts, as
    /// alpha ≥ 0.5 does).
    mask: Vec<bool>,
    /// Outside the mask, and most of the block may be hidden by another
    /// object ([`TargetImage::may_hide`]): counted by no score.
    hidden: Vec<bool>,
    /// The mean colour of the block's masked pixels (zero where none).
    rgb: Vec<[f32; 3]>,
    /// The mean observed depth (metres) of the block's pixels on its side of
    /// the mask; 0 where there is none.
    depth_m: Option<Vec<f32>>,
}

impl FitWindow {
    pub fn around_mask(image: &TargetImage) -> Result<Self> {
        let (width, height) = (image.camera.width as usize, image.camera.height as usize);
        let (mut x0, mut y0, mut x1, mut y1) = (width, height, 0, 0);
        for (i, _) in image.mask.iter().enumerate().filter(|(_, &m)| m) {
            let (x, y) = (i % width, i / width);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
        if x1 <= x0 || y1 <= y0 {
            return Err(PipelineError::Invalid("silhouette window: the mask is empty".into()));
        }
        let (grow_x, grow_y) = ((x1 - x0) / 2, (y1 - y0) / 2);
        let (x0, y0) = (x0.saturating_sub(grow_x), y0.saturating_sub(grow_y));
        let (x1, y1) = ((x1 + grow_x).min(width), (y1 + grow_y).min(height));
        let stride = (x1 - x0).max(y1 - y0).div_ceil(MAX_FIT_SIDE).max(1);
        let (w, h) = ((x1 - x0).div_ceil(stride), (y1 - y0).div_ceil(stride));
        let k = image.camera.intrinsics;
        let s = stride as f64;
        // Pixel centres are integers: block b spans frame pixels
        // [x0 + b·s, x0 + (b+1)·s), centre x0 + b·s + (s − 1)/2.
        let intrinsics = Intrinsics::new(k.fx / s, k.fy / s, (k.cx - x0 as f64 - (s - 1.0) / 2.0) / s, (k.cy - y0 as f64 - (s - 1.0) / 2.0) / s)
            .map_err(|e| PipelineError::Invalid(format!("silhouette window: {e}")))?;
        let n = w * h;
        let (mut count, mut masked, mut hidden) = (vec![0u32; n], vec![0u32; n], vec![0u32; n]);
        let mut rgb_sum = vec![[0.0f64; 3]; n];
        for y in y0..y1 {
            for x in x0..x1 {
                let (b, p) = (((y - y0) / stride) * w + (x - x0) / stride, y * width + x);
                count[b] += 1;
                if image.mask[p] {
                    masked[b] += 1;
                    for (sum, &c) in rgb_sum[b].iter_mut().zip(&image.rgb[p]) {
                        *sum += f64::from(c);
                    }
                }
                hidden[b] += u32::from(image.may_hide(p));
            }
        }
        let mask: Vec<bool> = (0..n).map(|b| 2 * masked[b] >= count[b]).collect();
        let hidden = (0..n).map(|b| !mask[b] && 2 * hidden[b] > count[b]).collect();
        let rgb = (0..n).map(|b| rgb_sum[b].map(|v| (v / f64::from(masked[b].max(1))) as f32)).collect();
        let depth_m = image.depth_m.map(|depth| {
            let (mut sum, mut valid) = (vec![0.0f64; n], vec![0u32; n]);
            for y in y0..y1 {
                for x in x0..x1 {
                    let (b, p) = (((y - y0) / stride) * w + (x - x0) / stride, y * width + x);
                    if depth[p] > 0.0 && image.mask[p] == mask[b] {
                        sum[b] += f64::from(depth[p]);
                        valid[b] += 1;
                    }
                }
            }
            (0..n).map(|b| if valid[b] > 0 { (sum[b] / f64::from(valid[b])) as f32 } else { 0.0 }).collect()
        });
        Ok(Self { x0, y0, stride, camera: Camera::new(intrinsics, w as u32, h as u32), mask, hidden, rgb, depth_m })
    }

    /// What renders into this window: blocks of frame pixels averaged.
    pub fn render_settings(&self) -> RenderSettings {
        RenderSettings { pixel_scale: [self.stride as f64; 2], ..RenderSettings::default() }
    }

    /// The IoU of the silhouette (alpha ≥ 0.5) with the mask, where a pixel
    /// of both counts only if its rendered depth is within
    /// [`FIT_DEPTH_TOLERANCE_M`] of the observed one (or nothing was
    /// observed there, or `with_depth` is false). Hidden pixels count for
    /// neither side.
    pub fn overlap(&self, rendered: &RenderOutput, with_depth: bool) -> f64 {
        let depth = self.depth_m.as_deref().filter(|_| with_depth);
        let (mut both, mut either) = (0usize, 0usize);
        for (k, &alpha) in rendered.alpha.iter().enumerate() {
            if self.hidden[k] {
                continue;
            }
            let (ours, theirs) = (alpha >= 0.5, self.mask[k]);
            either += usize::from(ours || theirs);
            if ours && theirs {
                let observed = depth.map_or(0.0, |d| d[k]);
                both += usize::from(observed <= 0.0 || (rendered.depth[k] / alpha - observed).abs() < FIT_DEPTH_TOLERANCE_M);
            }
        }
        both as f64 / either.max(1) as f64
    }

    /// The mean absolute difference, in standard deviations, of the rendered
    /// and the observed colours over the pixels of both the mask and the
    /// silhouette, each channel normalised by its mean and deviation there
    /// (a change of exposure or white balance moves neither); 1 where they
    /// share fewer than 16 pixels.
    pub fn colour_distance(&self, rendered: &RenderOutput) -> f64 {
        let pairs: Vec<([f32; 3], [f32; 3])> = rendered
            .alpha
            .iter()
            .enumerate()
            .filter(|&(k, &alpha)| alpha >= 0.5 && self.mask[k])
            .map(|(k, &alpha)| (rendered.rgb[k].map(|c| c / alpha), self.rgb[k]))
            .collect();
        if pairs.len() < 16 {
            return 1.0;
        }
        let n = pairs.len() as f64;
        let mut sum = 0.0;
        for c in 0..3 {
            let stats = |pick: &dyn Fn(&([f32; 3], [f32; 3])) -> f32| {
                let mean = pairs.iter().map(|p| f64::from(pick(p))).sum::<f64>() / n;
                let std = (pairs.iter().map(|p| (f64::from(pick(p)) - mean).powi(2)).sum::<f64>() / n).sqrt().max(0.02);
                (mean, std)
            };
            let (rm, rs) = stats(&|p| p.0[c]);
            let (om, os) = stats(&|p| p.1[c]);
            sum += pairs.iter().map(|p| ((f64::from(p.0[c]) - rm) / rs - (f64::from(p.1[c]) - om) / os).abs()).sum::<f64>() / n;
        }
        sum / 3.0
    }

    /// The area (frame pixels) and centroid (frame pixel coordinates) of
    /// the mask and of the silhouette (alpha ≥ 0.5) where nothing may hide
    /// it, each `None` where empty at the window's resolution (a mask
    /// thinner than a block).
    pub fn areas_and_centroids(&self, rendered: &RenderOutput) -> [Option<(f64, [f64; 2])>; 2] {
        let moments = |inside: &dyn Fn(usize) -> bool| {
            let (mut area, mut su, mut sv) = (0.0, 0.0, 0.0);
            for k in (0..self.mask.len()).filter(|&k| inside(k)) {
                let [u, v] = self.centre(k);
                area += 1.0;
                su += u;
                sv += v;
            }
            let block = (self.stride * self.stride) as f64;
            (area > 0.0).then(|| (area * block, [su / area, sv / area]))
        };
        [moments(&|k| self.mask[k]), moments(&|k| rendered.alpha[k] >= 0.5 && !self.hidden[k])]
    }

    /// The frame coordinates of render pixel `k`'s centre.
    fn centre(&self, k: usize) -> [f64; 2] {
        let w = self.camera.width as usize;
        let s = self.stride as f64;
        [self.x0 as f64 + (k % w) as f64 * s + (s - 1.0) / 2.0, self.y0 as f64 + (k / w) as f64 * s + (s - 1.0) / 2.0]
    }
}
