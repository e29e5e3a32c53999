//! The image loss of the render-and-compare refiner and of 3DGS
//! reconstruction: `λ·L1(colour) + (1 − λ)·(1 − SSIM(colour)) + β·L1(depth)
//! + σ·L2(s(alpha) − coverage)` of a render against an [`Observation`], with
//! SSIM as [`crate::ssim`] defines it and `s` [`sharpened_alpha`]. The GPU evaluates it (`render::loss`); the f64 CPU oracle is
//! `reference::loss` (the `reference` feature).

/// Weights and masks of the loss.
#[derive(Clone, Debug, PartialEq)]
pub struct LossConfig {
    /// λ: weight of the colour L1; D-SSIM gets `1 − λ`.
    pub l1_weight: f64,
    /// β: weight of the depth L1 (depth in model units).
    pub depth_weight: f64,
    /// The colour L1 only counts pixels whose rendered alpha exceeds this
    /// (`None`: every pixel).
    pub min_rendered_alpha: Option<f64>,
    /// σ: weight of the silhouette term, the mean over the known pixels of
    /// (s(rendered alpha) − observed coverage)², `s` [`sharpened_alpha`]
    /// (summed over the pixels neither unknown nor hidden). A
    /// binary mask is a level set of a soft edge, and the colour terms see
    /// only its inside (the observation is black outside): they push the
    /// render's faint edge inside the mask, so the object shrinks or backs
    /// away. The silhouette term has its minimum where the render's ½ level
    /// lies on the mask's edge, which holds the object's size against that
    /// push. 0: no term (the reference's loss).
    pub silhouette_weight: f64,
}

impl Default for LossConfig {
    /// The GS2POSE authors' refiner: `0.3·L1` on pixels with rendered
    /// opacity > 0.99, `0.7·(1 − SSIM)`, `2e-5·L1_depth`.
    fn default() -> Self {
        Self {
            l1_weight: 0.3,
            depth_weight: 2e-5,
            min_rendered_alpha: Some(0.99),
            silhouette_weight: 0.0,
        }
    }
}

/// k of [`sharpened_alpha`].
pub const SILHOUETTE_SHARPNESS: f64 = 12.0;

/// `s(α) = 1 / (1 + exp(−k·(α − ½)))` with its derivative, `k`
/// [`SILHOUETTE_SHARPNESS`]: what the silhouette term compares with the
/// mask's coverage. Why not α itself: a splatted edge is not symmetric
/// about ½, its faint halo reaches farther out than its inside falls short
/// of 1, so a pixel's α over the edge exceeds its share of a mask cut at
/// ½ and the term would shrink the object (on the donut of
/// `pipeline/tests/convergence.rs`, plain α at σ = 4 left one pose 3.1 mm
/// farther than the truth). Sharpened, the halo counts little and `s` is
/// close to the indicator α ≥ ½ that a mask is.
pub fn sharpened_alpha(alpha: f64) -> (f64, f64) {
    let s = 1.0 / (1.0 + (-SILHOUETTE_SHARPNESS * (alpha - 0.5)).exp());
    (s, SILHOUETTE_SHARPNESS * s * (1.0 - s))
}

/// The observed frame a render is compared with (row-major, same size).
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    /// Colour in [0, 1].
    pub rgb: &'a [[f32; 3]],
    /// Depth in model units, ≤ 0 where the sensor has none; `None`: no depth term.
    pub depth: Option<&'a [f32]>,
    /// The object's pixels; the colour and depth L1 count only these. `None`: all.
    pub mask: Option<&'a [bool]>,
    /// Pixels whose observation says nothing about the object (another
    /// object stands in front: the object may or may not lie behind it). No
    /// term counts them: they are out of the L1s, and the SSIM mean is over
    /// the other pixels' windows. `None`: none.
    pub unknown: Option<&'a [bool]>,
    /// Pixels outside the mask where another object stands in front, so
    /// that the object's silhouette there is unknown: the silhouette term
    /// does not count them (the colour terms do, unless they are also
    /// `unknown`). A pixel in the mask is never hidden. `None`: none.
    pub hidden: Option<&'a [bool]>,
    /// The share of each pixel inside the object's mask, in [0, 1] (a
    /// binary mask at a finer resolution, averaged into this pixel): the
    /// silhouette term's target. `None`: the mask's 0 or 1, or 1 where
    /// there is no mask.
    pub coverage: Option<&'a [f32]>,
}

impl Observation<'_> {
    /// The silhouette term's target at pixel `p` (see [`Self::coverage`]).
    pub fn coverage_at(&self, p: usize) -> f32 {
        match (self.coverage, self.mask) {
            (Some(coverage), _) => coverage[p],
            (None, Some(mask)) => f32::from(u8::from(mask[p])),
            (None, None) => 1.0,
        }
    }
}

/// The loss and its parts (unweighted).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossTerms {
    pub total: f64,
    /// Mean |rendered − observed| over the counted pixels and the 3 channels.
    pub l1: f64,
    /// `1 − SSIM`, the mean over every pixel but the unknown ones.
    pub dssim: f64,
    /// Mean |rendered depth − observed depth| over pixels with observed depth > 0.
    pub depth_l1: f64,
    /// Σ (s(rendered alpha) − coverage)² over the pixels neither unknown nor
    /// hidden, divided by the count of those not unknown.
    pub silhouette: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sharpened_alpha_is_half_at_half_near_the_indicator_and_its_slope_is_the_derivative() {
        assert_eq!(sharpened_alpha(0.5).0, 0.5);
        assert!(sharpened_alpha(0.0).0 < 3e-3 && sharpened_alpha(1.0).0 > 1.0 - 3e-3);
        // The halo's faint alpha counts far less than itself.
        assert!(sharpened_alpha(0.1).0 < 0.1 / 10.0);
        for alpha in [0.0, 0.2, 0.45, 0.5, 0.7, 1.0] {
            let h = 1e-6;
            let fd = (sharpened_alpha(alpha + h).0 - sharpened_alpha(alpha - h).0) / (2.0 * h);
            assert!((sharpened_alpha(alpha).1 - fd).abs() < 1e-7, "{alpha}");
        }
    }
}
