//! Held-out evaluation: masked PSNR, SSIM, silhouette IoU, and the PNG grid
//! of observed vs rendered views.

use std::path::Path;

use render::{GpuContext, GpuModel, Renderer};
use splat::{GaussianModel, RenderSettings};

use crate::error::{ReconError, Result};
use bop::FrameId;
use crate::view::View;

/// Rendered alpha above this counts as the object's silhouette.
const SILHOUETTE_ALPHA: f32 = 0.5;

/// The scores of one view.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ViewScores {
    /// PSNR (dB) over the observed mask's pixels, colours in [0, 1].
    pub masked_psnr: f64,
    /// SSIM of the whole crop against the masked observation (black off the mask).
    pub ssim: f64,
    /// IoU of rendered alpha > 0.5 with the observed mask.
    pub silhouette_iou: f64,
    /// The BOP frame of the view (absent for rendered views and for means).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<FrameId>,
}

/// The scores of a set of views and their means.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Evaluation {
    pub mean: ViewScores,
    pub views: Vec<ViewScores>,
}

/// PSNR of `rendered` against `observed` over the pixels of `mask`
/// (infinite when they agree exactly there; 0 dB for an empty mask).
pub fn masked_psnr(rendered: &[[f32; 3]], observed: &[[f32; 3]], mask: &[bool]) -> f64 {
    let (sum, count) = rendered.iter().zip(observed).zip(mask).filter(|(_, &m)| m).fold((0.0, 0usize), |(s, n), ((r, o), _)| {
        (s + (0..3).map(|c| f64::from(r[c] - o[c]).powi(2)).sum::<f64>(), n + 3)
    });
    if count == 0 {
        return 0.0;
    }
    -10.0 * (sum / count as f64).log10()
}

/// IoU of two silhouettes (1 when both are empty).
pub fn silhouette_iou(a: &[bool], b: &[bool]) -> f64 {
    let inter = a.iter().zip(b).filter(|(&x, &y)| x && y).count();
    let union = a.iter().zip(b).filter(|(&x, &y)| x || y).count();
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// Renders `model` in every view; returns the scores and the renders.
pub fn evaluate(ctx: &GpuContext, model: &GaussianModel, views: &[View]) -> Result<(Evaluation, Vec<Vec<[f32; 3]>>)> {
    let mut renderer = Renderer::new(ctx);
    let gpu_model = GpuModel::upload(ctx, model)?;
    let mut scores = Vec::with_capacity(views.len());
    let mut renders = Vec::with_capacity(views.len());
    for (i, view) in views.iter().enumerate() {
        view.validate(i)?;
        let frame = renderer.render(ctx, &gpu_model, &view.cam_from_obj, &view.camera, &RenderSettings::default())?;
        let out = frame.read(ctx)?;
        let observed = view.masked_rgb();
        let widen = |img: &[[f32; 3]]| -> Vec<[f64; 3]> { img.iter().map(|c| c.map(f64::from)).collect() };
        let (w, h) = (view.camera.width as usize, view.camera.height as usize);
        let (ssim, _) = splat::ssim::ssim(&widen(&out.rgb), &widen(&observed), w, h);
        let silhouette: Vec<bool> = out.alpha.iter().map(|&a| a > SILHOUETTE_ALPHA).collect();
        scores.push(ViewScores {
            masked_psnr: masked_psnr(&out.rgb, &view.rgb, &view.mask),
            ssim,
            silhouette_iou: silhouette_iou(&silhouette, &view.mask),
            frame: view.frame,
        });
        renders.push(out.rgb);
    }
    let n = scores.len().max(1) as f64;
    let mean = ViewScores {
        masked_psnr: scores.iter().map(|s| s.masked_psnr).sum::<f64>() / n,
        ssim: scores.iter().map(|s| s.ssim).sum::<f64>() / n,
        silhouette_iou: scores.iter().map(|s| s.silhouette_iou).sum::<f64>() / n,
        frame: None,
    };
    Ok((Evaluation { mean, views: scores }, renders))
}

/// A PNG with one row per view: the masked observation, then the render.
/// Views of different sizes are placed top-left in cells of the largest size.
pub fn write_grid(path: &Path, views: &[View], renders: &[Vec<[f32; 3]>]) -> Result<()> {
    let cell_w = views.iter().map(|v| v.camera.width).max().unwrap_or(1);
    let cell_h = views.iter().map(|v| v.camera.height).max().unwrap_or(1);
    let mut grid = image::RgbImage::new(2 * cell_w, cell_h * views.len().max(1) as u32);
    let to_u8 = |c: [f32; 3]| image::Rgb(c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
    for (row, (view, render)) in views.iter().zip(renders).enumerate() {
        let observed = view.masked_rgb();
        for (column, image) in [&observed, render].into_iter().enumerate() {
            for (p, &c) in image.iter().enumerate() {
                let (x, y) = (p as u32 % view.camera.width, p as u32 / view.camera.width);
                grid.put_pixel(column as u32 * cell_w + x, row as u32 * cell_h + y, to_u8(c));
            }
        }
    }
    grid.save(path).map_err(|source| ReconError::Image { path: path.into(), source })
}

/// Writes any report as pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|source| ReconError::Json { path: path.into(), source })?;
    std::fs::write(path, text).map_err(|source| ReconError::Io { path: path.into(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psnr_counts_only_masked_pixels() {
        let rendered = [[0.5; 3], [0.0; 3]];
        let observed = [[0.6; 3], [1.0; 3]];
        // MSE 0.01 on the one masked pixel: 20 dB.
        let psnr = masked_psnr(&rendered, &observed, &[true, false]);
        assert!((psnr - 20.0).abs() < 1e-4, "{psnr}");
    }

    #[test]
    fn iou_of_overlapping_silhouettes() {
        assert!((silhouette_iou(&[true, true, false, false], &[false, true, true, false]) - 1.0 / 3.0).abs() < 1e-12);
    }
}
