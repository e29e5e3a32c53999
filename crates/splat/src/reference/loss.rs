//! The refiner's image loss ([`crate::loss`]) with its gradients, in f64, as
//! the oracle for any faster implementation.

use super::RasterImages;
use crate::gradients::ImageGradients;
use crate::loss::{sharpened_alpha, LossConfig, LossTerms, Observation};
use crate::ssim::masked_ssim;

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
    if let Some(hidden) = observed.hidden {
        check("hidden", hidden.len())?;
    }
    if let Some(coverage) = observed.coverage {
        check("coverage", coverage.len())?;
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

    let known_pixels = ssim_counted.iter().filter(|&&k| k).count();
    let mut silhouette = 0.0;
    // Hidden counts outside the mask only: the mask wins where both say so.
    let hidden = |p: usize| observed.hidden.is_some_and(|h| h[p]) && !in_mask(p);
    for p in (0..n).filter(|&p| known(p) && !hidden(p)) {
        let (sharp, slope) = sharpened_alpha(rendered.alpha[p]);
        let residual = sharp - f64::from(observed.coverage_at(p));
        silhouette += residual * residual / known_pixels as f64;
        grads.alpha[p] += config.silhouette_weight * 2.0 * residual * slope / known_pixels as f64;
    }

    let dssim = 1.0 - ssim_value;
    let total = config.l1_weight * l1
        + dssim_weight * dssim
        + config.depth_weight * depth_l1
        + config.silhouette_weight * silhouette;
    Ok((
        LossTerms {
            total,
            l1,
            dssim,
            depth_l1,
            silhouette,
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
