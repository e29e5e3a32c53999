//! The image loss of the render-and-compare refiner and of 3DGS
//! reconstruction: `λ·L1(colour) + (1 − λ)·(1 − SSIM(colour)) + β·L1(depth)`
//! of a render against an [`Observation`], with SSIM as [`crate::ssim`]
//! defines it. The GPU evaluates it (`render::loss`); the f64 CPU oracle is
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
}

impl Default for LossConfig {
    /// The GS2POSE authors' refiner: `0.3·L1` on pixels with rendered
    /// opacity > 0.99, `0.7·(1 − SSIM)`, `2e-5·L1_depth`.
    fn default() -> Self {
        Self {
            l1_weight: 0.3,
            depth_weight: 2e-5,
            min_rendered_alpha: Some(0.99),
        }
    }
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
}
