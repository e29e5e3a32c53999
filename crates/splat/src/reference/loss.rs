//! The refiner's image losses with their gradients, in f64, as the oracle
//! for any faster implementation:
//! `λ·L1(colour) + (1 − λ)·(1 − SSIM(colour)) + β·L1(depth)`.
//!
//! SSIM is computed as the 3DGS training code does (`utils/loss_utils.py`):
//! per channel, an 11 × 11 Gaussian window with σ = 1.5, 'same' size with
//! zero padding, C1 = 0.01², C2 = 0.03², averaged over pixels and channels.

use super::{ImageGradients, RasterImages};

/// Weights and masks of [`loss`].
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

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LossError {
    #[error("observed `{field}` has {len} pixels, the render has {expected}")]
    SizeMismatch {
        field: &'static str,
        len: usize,
        expected: usize,
    },
}

/// Evaluates the combined loss of `rendered` against `observed` and its
/// gradient with respect to the rendered images. The rendered depth is the
/// alpha-weighted sum the renderer outputs; masks are constants.
pub fn loss(
    rendered: &RasterImages,
    observed: &Observation,
    config: &LossConfig,
) -> Result<(LossTerms, ImageGradients), LossError> {
    let n = rendered.rgb.len();
    let check = |field, len| {
        if len == n {
            Ok(())
        } else {
            Err(LossError::SizeMismatch {
                field,
                len,
                expected: n,
            })
        }
    };
    check("rgb", observed.rgb.len())?;
    if let Some(mask) = observed.mask {
        check("mask", mask.len())?;
    }
    if let Some(depth) = observed.depth {
        check("depth", depth.len())?;
    }
    if let Some(unknown) = observed.unknown {
        check("unknown", unknown.len())?;
    }

    let known = |p: usize| observed.unknown.is_none_or(|u| !u[p]);
    let in_mask = |p: usize| known(p) && observed.mask.is_none_or(|m| m[p]);
    let observed_rgb: Vec<[f64; 3]> = observed.rgb.iter().map(|c| c.map(f64::from)).collect();
    let mut grads = ImageGradients::zeros(rendered.width, rendered.height);

    let colour_counted: Vec<bool> = (0..n)
        .map(|p| {
            in_mask(p)
                && config
                    .min_rendered_alpha
                    .is_none_or(|a| rendered.alpha[p] > a)
        })
        .collect();
    let l1 = l1_loss(
        rendered.rgb.as_flattened(),
        observed_rgb.as_flattened(),
        3,
        &colour_counted,
        config.l1_weight,
        grads.rgb.as_flattened_mut(),
    );

    let ssim_counted: Vec<bool> = (0..n).map(known).collect();
    let (ssim_value, v_ssim) = masked_ssim(
        &rendered.rgb,
        &observed_rgb,
        rendered.width as usize,
        rendered.height as usize,
        &ssim_counted,
    );
    let dssim_weight = 1.0 - config.l1_weight;
    for (g, v) in grads.rgb.iter_mut().zip(&v_ssim) {
        for ch in 0..3 {
            g[ch] -= dssim_weight * v[ch];
        }
    }

    let depth_l1 = match observed.depth {
        None => 0.0,
        Some(depth) => {
            let observed_depth: Vec<f64> = depth.iter().map(|&d| f64::from(d)).collect();
            let valid: Vec<bool> = (0..n)
                .map(|p| in_mask(p) && observed_depth[p] > 0.0)
                .collect();
            l1_loss(
                &rendered.depth,
                &observed_depth,
                1,
                &valid,
                config.depth_weight,
                &mut grads.depth,
            )
        }
    };

    let dssim = 1.0 - ssim_value;
    let total = config.l1_weight * l1 + dssim_weight * dssim + config.depth_weight * depth_l1;
    Ok((
        LossTerms {
            total,
            l1,
            dssim,
            depth_l1,
        },
        grads,
    ))
}

/// Mean absolute difference over the counted pixels (`channels` values
/// each); adds `weight ×` its gradient to `grad`. 0 when no pixel counts.
fn l1_loss(
    rendered: &[f64],
    observed: &[f64],
    channels: usize,
    counted: &[bool],
    weight: f64,
    grad: &mut [f64],
) -> f64 {
    let count = counted.iter().filter(|&&c| c).count() * channels;
    if count == 0 {
        return 0.0;
    }
    let mut sum = 0.0;
    for (p, _) in counted.iter().enumerate().filter(|(_, &c)| c) {
        for i in p * channels..(p + 1) * channels {
            let diff = rendered[i] - observed[i];
            sum += diff.abs();
            // The subgradient 0 at diff = 0, as torch's abs.
            grad[i] += weight * if diff == 0.0 { 0.0 } else { diff.signum() } / count as f64;
        }
    }
    sum / count as f64
}

const SSIM_C1: f64 = 0.01 * 0.01;
const SSIM_C2: f64 = 0.03 * 0.03;
const WINDOW_RADIUS: usize = 5;
const WINDOW_SIGMA: f64 = 1.5;

/// SSIM of `a` against `b` (3DGS's `ssim`, mean over pixels and channels) and
/// its gradient with respect to `a`. Both images are `width × height`, row-major.
pub fn ssim(a: &[[f64; 3]], b: &[[f64; 3]], width: usize, height: usize) -> (f64, Vec<[f64; 3]>) {
    masked_ssim(a, b, width, height, &vec![true; width * height])
}

/// [`ssim`] with the map averaged over the `counted` pixels only (the
/// windows still see every pixel); 1 with a zero gradient when none counts.
pub fn masked_ssim(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    width: usize,
    height: usize,
    counted: &[bool],
) -> (f64, Vec<[f64; 3]>) {
    let blur = |plane: &[f64]| gaussian_blur(plane, width, height);
    let n = width * height;
    let counted_pixels = counted.iter().filter(|&&c| c).count();
    if counted_pixels == 0 {
        return (1.0, vec![[0.0; 3]; n]);
    }
    let norm = 1.0 / (3 * counted_pixels) as f64;
    let mut total = 0.0;
    let mut grad = vec![[0.0; 3]; n];
    for ch in 0..3 {
        let x: Vec<f64> = a.iter().map(|p| p[ch]).collect();
        let y: Vec<f64> = b.iter().map(|p| p[ch]).collect();
        let product =
            |u: &[f64], v: &[f64]| -> Vec<f64> { u.iter().zip(v).map(|(p, q)| p * q).collect() };
        let (mu_x, mu_y) = (blur(&x), blur(&y));
        let (e_xx, e_yy, e_xy) = (
            blur(&product(&x, &x)),
            blur(&product(&y, &y)),
            blur(&product(&x, &y)),
        );

        // dSSIM/d(mu_x), d(E[x²]), d(E[xy]) per window, before the blur's adjoint.
        let mut v_mu_x = vec![0.0; n];
        let mut v_e_xx = vec![0.0; n];
        let mut v_e_xy = vec![0.0; n];
        for p in (0..n).filter(|&p| counted[p]) {
            let (mx, my) = (mu_x[p], mu_y[p]);
            let var_x = e_xx[p] - mx * mx;
            let var_y = e_yy[p] - my * my;
            let cov = e_xy[p] - mx * my;
            let a1 = 2.0 * mx * my + SSIM_C1;
            let a2 = 2.0 * cov + SSIM_C2;
            let b1 = mx * mx + my * my + SSIM_C1;
            let b2 = var_x + var_y + SSIM_C2;
            let s = a1 * a2 / (b1 * b2);
            total += s;
            v_mu_x[p] = norm
                * ((2.0 * my * a2 - 2.0 * my * a1) / (b1 * b2)
                    - s * (2.0 * mx / b1 - 2.0 * mx / b2));
            v_e_xx[p] = norm * (-s / b2);
            v_e_xy[p] = norm * (2.0 * a1 / (b1 * b2));
        }
        // The zero-padded blur with a symmetric window is its own adjoint.
        let (g_mu, g_xx, g_xy) = (blur(&v_mu_x), blur(&v_e_xx), blur(&v_e_xy));
        for p in 0..n {
            grad[p][ch] = g_mu[p] + 2.0 * x[p] * g_xx[p] + y[p] * g_xy[p];
        }
    }
    (total * norm, grad)
}

/// The normalised 11-tap Gaussian (σ = 1.5) of the SSIM window; the 2D
/// window is its outer product.
fn window() -> [f64; 2 * WINDOW_RADIUS + 1] {
    let mut w: [f64; 2 * WINDOW_RADIUS + 1] = std::array::from_fn(|i| {
        let d = i as f64 - WINDOW_RADIUS as f64;
        (-d * d / (2.0 * WINDOW_SIGMA * WINDOW_SIGMA)).exp()
    });
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= sum);
    w
}

/// 'Same'-size 2D convolution with the SSIM window and zeros outside the
/// image (what `conv2d(padding = 5)` does), done separably.
fn gaussian_blur(plane: &[f64], width: usize, height: usize) -> Vec<f64> {
    let w = window();
    let r = WINDOW_RADIUS as isize;
    let taps = |len: usize, i: usize| {
        let i = i as isize;
        ((i - r).max(0)..(i + r + 1).min(len as isize))
            .map(move |j| (j as usize, w[(j - i + r) as usize]))
    };
    let mut rows = vec![0.0; plane.len()];
    for y in 0..height {
        for x in 0..width {
            rows[y * width + x] = taps(width, x)
                .map(|(j, wj)| wj * plane[y * width + j])
                .sum();
        }
    }
    let mut out = vec![0.0; plane.len()];
    for y in 0..height {
        for x in 0..width {
            out[y * width + x] = taps(height, y)
                .map(|(j, wj)| wj * rows[j * width + x])
                .sum();
        }
    }
    out
}
