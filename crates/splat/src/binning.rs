//! Binning an image into a coarser grid: each coarse pixel is the mean of
//! the fine pixels whose centres fall inside it. A refiner's downscaled crop
//! bins the observed frame this way; binning a render made at the frame's
//! resolution the same way makes render and observation the same function
//! of the scene, which no per-splat filter at the coarse resolution does
//! exactly (a splat widened before compositing grows the silhouette).
//!
//! Fine column `x` (of `F`) falls into coarse column
//! `⌊(2x + 1)·C / 2F⌋` (of `C ≤ F`): the coarse pixel its centre lies in,
//! in integers so that this module, the GPU kernels
//! (`shaders/bin_common.wgsl`) and the crop agree on every boundary. With
//! `C ≤ F` every coarse pixel gets at least one fine pixel.

use std::ops::Range;

use crate::gradients::ImageGradients;
use crate::render_output::RenderOutput;

/// A fine `fine[0] × fine[1]` grid binned into a coarse `coarse[0] ×
/// coarse[1]` one (width, height).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Binning {
    fine: [u32; 2],
    coarse: [u32; 2],
}

impl Binning {
    /// Each coarse side must be 1 to the fine side (else an error saying which).
    pub fn new(fine: [u32; 2], coarse: [u32; 2]) -> Result<Self, String> {
        for axis in 0..2 {
            if coarse[axis] == 0 || coarse[axis] > fine[axis] {
                return Err(format!(
                    "cannot bin {}x{} pixels into {}x{}: each coarse side must be 1 to the fine side",
                    fine[0], fine[1], coarse[0], coarse[1]
                ));
            }
        }
        Ok(Self { fine, coarse })
    }

    pub fn fine(&self) -> [u32; 2] {
        self.fine
    }

    pub fn coarse(&self) -> [u32; 2] {
        self.coarse
    }

    /// Whether some coarse pixel averages more than one fine pixel.
    pub fn downscales(&self) -> bool {
        self.fine != self.coarse
    }

    /// The coarse column (`axis` 0) or row (1) that fine index `i` falls into.
    pub fn coarse_of(&self, axis: usize, i: u32) -> u32 {
        let (f, c) = (u64::from(self.fine[axis]), u64::from(self.coarse[axis]));
        ((2 * u64::from(i) + 1) * c / (2 * f)) as u32
    }

    /// The fine columns (`axis` 0) or rows (1) of coarse index `c`.
    pub fn fine_range(&self, axis: usize, c: u32) -> Range<u32> {
        self.first_fine(axis, c)..self.first_fine(axis, c + 1)
    }

    /// The smallest fine `i` with `(2i + 1)·C ≥ 2cF`; `F` for `c = C`.
    fn first_fine(&self, axis: usize, c: u32) -> u32 {
        let (f, n) = (u64::from(self.fine[axis]), u64::from(self.coarse[axis]));
        let twice = 2 * u64::from(c) * f;
        if twice <= n {
            return 0;
        }
        (twice - n).div_ceil(2 * n) as u32
    }

    /// Fine pixels in coarse pixel (cx, cy).
    fn count(&self, cx: u32, cy: u32) -> u32 {
        self.fine_range(0, cx).len() as u32 * self.fine_range(1, cy).len() as u32
    }

    /// The coarse render: every image the mean over its bin (`last_contributor`
    /// the largest, what the bin's longest walk reached). The CPU mirror of
    /// `shaders/bin_pixels.wgsl`.
    pub fn bin(&self, fine: &RenderOutput) -> RenderOutput {
        let [cw, ch] = self.coarse;
        let n = cw as usize * ch as usize;
        let mut out = RenderOutput {
            width: cw,
            height: ch,
            rgb: vec![[0.0; 3]; n],
            depth: vec![0.0; n],
            alpha: vec![0.0; n],
            nocs: vec![[0.0; 3]; n],
            final_transmittance: vec![0.0; n],
            last_contributor: vec![0; n],
        };
        for cy in 0..ch {
            for cx in 0..cw {
                let c = (cy * cw + cx) as usize;
                let mut sum = [0.0f64; 9];
                for y in self.fine_range(1, cy) {
                    for x in self.fine_range(0, cx) {
                        let p = (y * fine.width + x) as usize;
                        let values = [fine.rgb[p], [fine.depth[p], fine.alpha[p], fine.final_transmittance[p]], fine.nocs[p]];
                        for (s, v) in sum.iter_mut().zip(values.iter().flatten()) {
                            *s += f64::from(*v);
                        }
                        out.last_contributor[c] = out.last_contributor[c].max(fine.last_contributor[p]);
                    }
                }
                let mean = sum.map(|s| (s / f64::from(self.count(cx, cy))) as f32);
                out.rgb[c] = [mean[0], mean[1], mean[2]];
                (out.depth[c], out.alpha[c], out.final_transmittance[c]) = (mean[3], mean[4], mean[5]);
                out.nocs[c] = [mean[6], mean[7], mean[8]];
            }
        }
        out
    }

    /// The transpose of [`Self::bin`] on gradients: each fine pixel gets its
    /// coarse pixel's ∂L/∂ divided by the bin's pixel count. The CPU mirror
    /// of `shaders/bin_gradients.wgsl`.
    pub fn spread(&self, coarse: &ImageGradients) -> ImageGradients {
        let [fw, fh] = self.fine;
        let mut out = ImageGradients::zeros(fw, fh);
        for y in 0..fh {
            let cy = self.coarse_of(1, y);
            for x in 0..fw {
                let cx = self.coarse_of(0, x);
                let (c, p) = ((cy * self.coarse[0] + cx) as usize, (y * fw + x) as usize);
                let share = 1.0 / f64::from(self.count(cx, cy));
                out.rgb[p] = coarse.rgb[c].map(|v| v * share);
                out.depth[p] = coarse.depth[c] * share;
                out.alpha[p] = coarse.alpha[c] * share;
                out.nocs[p] = coarse.nocs[c].map(|v| v * share);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_partition_the_fine_grid_by_centre() {
        for (f, c) in [(7, 3), (200, 128), (128, 128), (5, 1), (641, 128)] {
            let b = Binning::new([f, 1], [c, 1]).unwrap();
            let mut next = 0;
            for k in 0..c {
                let range = b.fine_range(0, k);
                assert_eq!(range.start, next, "{f} → {c}, bin {k}");
                assert!(!range.is_empty(), "{f} → {c}, bin {k}");
                for i in range.clone() {
                    assert_eq!(b.coarse_of(0, i), k);
                    // The centre i + ½ lies in [k, k + 1) coarse pixels.
                    let centre = (f64::from(i) + 0.5) * f64::from(c) / f64::from(f);
                    assert!(centre >= f64::from(k) && centre < f64::from(k + 1));
                }
                next = range.end;
            }
            assert_eq!(next, f);
        }
    }

    #[test]
    fn refuses_a_coarse_side_larger_than_the_fine_or_zero() {
        assert!(Binning::new([10, 10], [11, 5]).unwrap_err().contains("10x10 pixels into 11x5"));
        assert!(Binning::new([10, 10], [5, 0]).is_err());
    }

    #[test]
    fn spread_is_the_transpose_of_bin() {
        // <bin(x), g> = <x, spread(g)> for every fine image x and coarse gradient g.
        let b = Binning::new([7, 5], [3, 2]).unwrap();
        let value = |p: usize, k: usize| ((p * 7 + k * 3) % 11) as f32 * 0.1 - 0.4;
        let n = 35;
        let fine = RenderOutput {
            width: 7,
            height: 5,
            rgb: (0..n).map(|p| [value(p, 0), value(p, 1), value(p, 2)]).collect(),
            depth: (0..n).map(|p| value(p, 3)).collect(),
            alpha: (0..n).map(|p| value(p, 4)).collect(),
            nocs: (0..n).map(|p| [value(p, 5), value(p, 6), value(p, 7)]).collect(),
            final_transmittance: vec![0.0; n],
            last_contributor: vec![0; n],
        };
        let coarse = b.bin(&fine);
        let mut g = ImageGradients::zeros(3, 2);
        for c in 0..6 {
            g.rgb[c] = [c as f64, 1.0 - c as f64, 0.5];
            g.depth[c] = 2.0 * c as f64;
            g.alpha[c] = -(c as f64);
            g.nocs[c] = [0.25, c as f64, 1.0];
        }
        let spread = b.spread(&g);
        let dot = |rgb: &[[f32; 3]], d: &[f32], a: &[f32], nocs: &[[f32; 3]], g: &ImageGradients| -> f64 {
            let mut s = 0.0;
            for p in 0..d.len() {
                for k in 0..3 {
                    s += f64::from(rgb[p][k]) * g.rgb[p][k] + f64::from(nocs[p][k]) * g.nocs[p][k];
                }
                s += f64::from(d[p]) * g.depth[p] + f64::from(a[p]) * g.alpha[p];
            }
            s
        };
        let lhs = dot(&coarse.rgb, &coarse.depth, &coarse.alpha, &coarse.nocs, &g);
        let rhs = dot(&fine.rgb, &fine.depth, &fine.alpha, &fine.nocs, &spread);
        assert!((lhs - rhs).abs() < 1e-5, "{lhs} vs {rhs}");
    }
}
