//! What a render is asked for: the options the CPU reference and the GPU
//! renderer share, and the low-pass filter that their `pixel_scale` implies.

/// Options shared by the CPU reference and the GPU renderer.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Colour added behind the Gaussians: `rgb = C + T·background`.
    pub background: [f32; 3],
    /// Gaussians with camera-frame z ≤ `near` (model units) are culled.
    pub near: f64,
    /// Object-frame box (min, max) that NOCS colours are normalised into;
    /// `None`: the axis-aligned box of the model's means.
    pub nocs_box: Option<([f32; 3], [f32; 3])>,
    /// Evaluate SH up to this degree at most; `None`: the model's degree.
    pub sh_degree: Option<u32>,
    /// Native image pixels per render pixel along x and y (≥ 1). At 1 (the
    /// default) a plain render. Above 1 the render stands for the
    /// native-resolution render box-averaged down, as a refiner's crop
    /// averages the observed pixels: without this a downscaled render's
    /// silhouette grows (the 0.3 px² low-pass is a larger share of each
    /// pixel) and pulls the pose back from the camera. See [`low_pass`].
    pub pixel_scale: [f64; 2],
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            background: [0.0; 3],
            near: 0.01,
            nocs_box: None,
            sh_degree: None,
            pixel_scale: [1.0; 2],
        }
    }
}

/// Low-pass dilation added to the 2D covariance's diagonal (native pixels²), as INRIA.
const DILATION: f64 = 0.3;

/// What the projection adds to each 2D covariance's diagonal, in render
/// pixels² per axis (`docs/renderer.md`, step 5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass {
    /// INRIA's 0.3 native px², in render pixels: `0.3/s²`.
    pub native: [f64; 2],
    /// What the conic uses: `native` plus the variance of averaging s × s
    /// native samples into one render pixel, `(1 − 1/s²)/12`. Equal to
    /// `native` at s = 1.
    pub total: [f64; 2],
}

impl LowPass {
    /// Whether a box filter is added, and with it the opacity scale.
    pub fn filters(&self) -> bool {
        self.total != self.native
    }
}

/// The low-pass of a render whose pixel spans `pixel_scale` native pixels
/// (each ≥ 1, else an error naming the value). Each Gaussian's opacity is
/// then scaled by `sqrt(det(Σ2 + native)/det(Σ2 + total))` (Mip-Splatting's
/// 2D filter), so that it keeps the integral it has in the native image: a
/// splat smaller than a render pixel is spread over it and dimmed, not
/// inflated.
pub fn low_pass(pixel_scale: [f64; 2]) -> Result<LowPass, String> {
    if !pixel_scale.iter().all(|s| s.is_finite() && *s >= 1.0) {
        return Err(format!(
            "pixel_scale must be finite and ≥ 1 (native pixels per render pixel), got {pixel_scale:?}"
        ));
    }
    let native = pixel_scale.map(|s| DILATION / (s * s));
    let total = std::array::from_fn(|a| {
        let s = pixel_scale[a];
        native[a] + (1.0 - 1.0 / (s * s)) / 12.0
    });
    Ok(LowPass { native, total })
}
