//! The optimisation loop: render a training view, the loss, its backward
//! and the Adam step, all on the GPU; adaptive density control and opacity
//! resets on the host, with a round trip of the model and the moments.

use std::time::Instant;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use render::loss::{Exposure, GpuLoss, GpuObservation, RenderedPixels};
use render::{Backward, BackwardOptions, GpuContext, GpuFrame, GpuGradients, GpuModel, Renderer};
use splat::loss::{LossConfig, Observation};
use splat::{GaussianModel, RenderSettings};

use crate::adam::{AdamConfig, AdamState, RowRates};
use crate::alpha::{AlphaMask, AlphaTarget};
use crate::densify::{densify_and_prune, reset_opacity, DensifyCounts, DensifyOptions, DensifyStats};
use crate::error::{ReconError, Result};
use crate::gpu_adam::{AdamKernel, GpuMoments, GroupStep};
use crate::view::View;

/// Per-group learning rates (3DGS defaults). The position rate is multiplied
/// by the scene extent and decays exponentially from `position_init` to
/// `position_final` over the run.
#[derive(Clone, Debug, PartialEq)]
pub struct LearningRates {
    pub position_init: f32,
    pub position_final: f32,
    pub sh_dc: f32,
    pub sh_rest: f32,
    pub opacity: f32,
    pub scaling: f32,
    pub rotation: f32,
}

impl Default for LearningRates {
    fn default() -> Self {
        Self {
            position_init: 1.6e-4,
            position_final: 1.6e-6,
            sh_dc: 2.5e-3,
            sh_rest: 2.5e-3 / 20.0,
            opacity: 0.05,
            scaling: 5e-3,
            rotation: 1e-3,
        }
    }
}

impl LearningRates {
    /// The position rate at `iteration` of `iterations`, per unit of extent.
    pub fn position_at(&self, iteration: usize, iterations: usize) -> f32 {
        let t = if iterations <= 1 { 0.0 } else { iteration as f32 / (iterations - 1) as f32 };
        ((1.0 - t) * self.position_init.ln() + t * self.position_final.ln()).exp()
    }
}

/// A reset puts every opacity at 0.01 (logit −4.6); Adam at the opacity rate
/// (0.05) needs on the order of a hundred updates of a Gaussian to bring it
/// back, and a Gaussian is seen in about half the views. Scaled down to a few
/// hundred iterations, INRIA's every-10 % resets left no time for that: the
/// LM-O models of 400 iterations ended with a median opacity of 0.07, which
/// made every pixel of a render walk its whole tile list.
pub const MIN_ITERATIONS_BETWEEN_RESETS: usize = 500;

/// When densification, opacity resets and SH degree steps happen (iterations).
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    pub densify_from: usize,
    pub densify_until: usize,
    pub densify_every: usize,
    /// 0: never.
    pub opacity_reset_every: usize,
    /// The active SH degree grows by one every this many iterations (0: start at the model's degree).
    pub sh_degree_every: usize,
}

impl Schedule {
    /// INRIA's 30k-iteration schedule (densify 500..15000 every 100, opacity
    /// reset every 3000, SH degree up every 1000) scaled to `iterations`,
    /// except that opacity resets stay [`MIN_ITERATIONS_BETWEEN_RESETS`]
    /// apart: short runs get fewer resets (none under 1,000 iterations).
    pub fn scaled_to(iterations: usize) -> Self {
        let at = |fraction: f64| ((iterations as f64 * fraction).round() as usize).max(1);
        Self {
            densify_from: at(500.0 / 30_000.0),
            densify_until: at(0.5),
            densify_every: at(100.0 / 30_000.0).max(10),
            opacity_reset_every: at(0.1).max(MIN_ITERATIONS_BETWEEN_RESETS),
            sh_degree_every: at(1000.0 / 30_000.0).max(1),
        }
    }

    /// Whether opacities are reset after `step` (1-based) iterations: every
    /// `opacity_reset_every` while densification runs.
    pub fn resets_opacity_after(&self, step: usize) -> bool {
        step <= self.densify_until && self.opacity_reset_every > 0 && step.is_multiple_of(self.opacity_reset_every)
    }
}

/// Everything [`reconstruct`] can be told.
#[derive(Clone, Debug, PartialEq)]
pub struct ReconOptions {
    pub iterations: usize,
    pub lr: LearningRates,
    pub adam: AdamConfig,
    /// λ of `(1 − λ)·L1 + λ·D-SSIM` (3DGS: 0.2).
    pub dssim_weight: f64,
    /// Weight of the depth L1 (metres) where views have depth.
    pub depth_weight: f64,
    /// Weight of the silhouette L1 `|alpha − mask|`.
    pub alpha_weight: f32,
    /// Weight of the isotropic-scale penalty `mean |s − mean(s)|` (metres;
    /// the GS2POSE reference code uses 10); 0 turns it off.
    pub isotropic_weight: f32,
    pub densify: DensifyOptions,
    pub schedule: Schedule,
    /// Scene extent in metres for the position rate and the size thresholds;
    /// `None`: 1.1 × the largest distance of a camera centre from their mean
    /// (3DGS), or of a camera from the object for fewer than two views.
    pub scene_extent: Option<f32>,
    /// Seeds the view order and the split samples.
    pub seed: u64,
}

impl ReconOptions {
    /// The 3DGS defaults, schedule scaled to `iterations`.
    pub fn new(iterations: usize) -> Self {
        Self {
            iterations,
            lr: LearningRates::default(),
            adam: AdamConfig::default(),
            dssim_weight: 0.2,
            depth_weight: 0.1,
            alpha_weight: 0.1,
            isotropic_weight: 0.0,
            densify: DensifyOptions::default(),
            schedule: Schedule::scaled_to(iterations),
            scene_extent: None,
            seed: 0,
        }
    }

    fn validate(&self) -> Result<()> {
        let bad = |field, problem: &str| Err(ReconError::InvalidOption { field, problem: problem.into() });
        if self.iterations == 0 {
            return bad("iterations", "must be at least 1");
        }
        if !(0.0..=1.0).contains(&self.dssim_weight) {
            return bad("dssim_weight", "must be in [0, 1]");
        }
        for (field, v) in [
            ("depth_weight", self.depth_weight as f32),
            ("alpha_weight", self.alpha_weight),
            ("isotropic_weight", self.isotropic_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, "must be finite and ≥ 0");
            }
        }
        if self.schedule.densify_every == 0 {
            return bad("schedule.densify_every", "must be at least 1");
        }
        if let Some(e) = self.scene_extent {
            if !(e.is_finite() && e > 0.0) {
                return bad("scene_extent", "must be finite and > 0");
            }
        }
        Ok(())
    }
}

/// Reported after each iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    pub iteration: usize,
    pub iterations: usize,
    /// The render loss of this iteration (without the silhouette term).
    pub loss: f64,
    /// Masked PSNR (dB) of the last training view checked (every 10 iterations).
    pub psnr: Option<f64>,
    pub gaussians: usize,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ReconReport {
    pub iterations: usize,
    pub training_views: usize,
    pub initial_gaussians: usize,
    pub gaussians: usize,
    pub scene_extent_m: f32,
    pub densified: DensifyCounts,
    pub final_loss: f64,
    pub wall_seconds: f64,
    /// Of the wall time: reading back the view-space gradients for
    /// densification, and the model and moment round trips of densification
    /// and opacity resets. A read-back blocks until the GPU has finished the
    /// backward submitted before it, so this includes that wait.
    pub host_step_seconds: f64,
    pub iterations_per_second: f64,
    pub adapter: String,
}

/// A view uploaded for the loss.
struct GpuView<'a> {
    view: &'a View,
    observation: GpuObservation,
    target: AlphaTarget,
}

/// Optimises `init` against `views` on a new GPU context.
pub fn reconstruct(
    views: &[View],
    init: GaussianModel,
    options: &ReconOptions,
    progress: impl FnMut(&Progress),
) -> Result<(GaussianModel, ReconReport)> {
    check_inputs(views, &init, options)?;
    let ctx = GpuContext::new()?;
    reconstruct_on(&ctx, views, init, options, progress)
}

fn check_inputs(views: &[View], init: &GaussianModel, options: &ReconOptions) -> Result<()> {
    options.validate()?;
    if views.is_empty() {
        return Err(ReconError::NoViews);
    }
    for (i, view) in views.iter().enumerate() {
        view.validate(i)?;
    }
    init.validate()?;
    if init.is_empty() {
        return Err(ReconError::EmptyModel);
    }
    Ok(())
}

/// [`reconstruct`] on an existing context.
pub fn reconstruct_on(
    ctx: &GpuContext,
    views: &[View],
    init: GaussianModel,
    options: &ReconOptions,
    mut progress: impl FnMut(&Progress),
) -> Result<(GaussianModel, ReconReport)> {
    check_inputs(views, &init, options)?;
    let started = Instant::now();
    let extent = options.scene_extent.unwrap_or_else(|| scene_extent(views));
    let mut renderer = Renderer::new(ctx);
    let backward = Backward::new(ctx);
    let mut loss = GpuLoss::new(ctx);
    let alpha = AlphaMask::new(ctx);
    let gpu_views = upload_views(ctx, &mut loss, views)?;
    let config = LossConfig { l1_weight: 1.0 - options.dssim_weight, depth_weight: options.depth_weight, min_rendered_alpha: None, silhouette_weight: 0.0 };

    let sh_degree = init.sh_degree;
    let mut gaussians = init.len();
    let mut optimizer = Optimizer::new(ctx, &init);
    let mut stats = DensifyStats::new(gaussians);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut order: Vec<usize> = Vec::new();
    let mut gpu_model = GpuModel::upload(ctx, &init)?;
    let mut frame = GpuFrame::new(ctx);
    let mut grads = GpuGradients::new(ctx);
    let mut report = ReconReport {
        iterations: options.iterations,
        training_views: views.len(),
        initial_gaussians: gaussians,
        scene_extent_m: extent,
        adapter: ctx.describe(),
        ..Default::default()
    };
    let schedule = &options.schedule;
    let mut active_degree = if schedule.sh_degree_every == 0 { sh_degree } else { 0 };
    let mut psnr = None;
    let mut host_seconds = 0.0;

    for iteration in 0..options.iterations {
        if schedule.sh_degree_every > 0 && iteration > 0 && iteration % schedule.sh_degree_every == 0 {
            active_degree = (active_degree + 1).min(sh_degree);
        }
        if order.is_empty() {
            order = (0..gpu_views.len()).collect();
            order.shuffle(&mut rng);
        }
        let Some(v) = order.pop() else { return Err(ReconError::NoViews) };
        let view = &gpu_views[v];
        let settings = RenderSettings { sh_degree: Some(active_degree), ..Default::default() };

        renderer.render_into(ctx, &mut frame, &gpu_model, &view.view.cam_from_obj, &view.view.camera, &settings)?;
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        loss.record(ctx, &mut encoder, RenderedPixels::of_frame(&frame)?, &view.observation, &config, &Exposure::default())?;
        alpha.record(ctx, &mut encoder, frame.pixels(), loss.image_gradients()?.buffer(), &view.target, options.alpha_weight);
        ctx.queue.submit([encoder.finish()]);
        let values = loss.read_values(ctx)?;
        let geometry = BackwardOptions { pose: false, geometry: true, sh: true, nocs_image: false };
        backward.run_into(ctx, &mut grads, &gpu_model, &frame, loss.image_gradients()?, &geometry)?;

        let densifying = iteration < schedule.densify_until;
        if densifying {
            let host_started = Instant::now();
            // Only the 2D-mean gradients are needed, but render keeps them
            // private to `GpuGradients::read`, which copies every gradient.
            let gradients = grads.read(ctx)?;
            let projected = frame.read_projected(ctx)?;
            let visible: Vec<bool> = projected.iter().map(|p| p.radius > 0).collect();
            let half = 0.5 * view.view.camera.width.max(view.view.camera.height) as f32;
            let ndc: Vec<f32> = gradients
                .per_gaussian_2d
                .iter()
                .map(|g| half * g.mean2d[0].hypot(g.mean2d[1]) as f32)
                .collect();
            stats.add(&ndc, &visible);
            host_seconds += host_started.elapsed().as_secs_f64();
        }
        let position_lr = options.lr.position_at(iteration, options.iterations) * extent;
        optimizer.step(ctx, &gpu_model, &grads, options, position_lr);

        let step = iteration + 1;
        let densify_now = densifying && step >= schedule.densify_from && step.is_multiple_of(schedule.densify_every);
        let reset_now = schedule.resets_opacity_after(step);
        if densify_now || reset_now {
            let host_started = Instant::now();
            let mut model = gpu_model.read(ctx)?;
            if densify_now {
                let d = densify_and_prune(&model, &stats, &options.densify, extent, &mut rng);
                if d.model.is_empty() {
                    return Err(ReconError::EmptyModel);
                }
                optimizer.gather(ctx, &d.rows, d.fresh_from)?;
                model = d.model;
                stats = DensifyStats::new(model.len());
                report.densified.cloned += d.counts.cloned;
                report.densified.split += d.counts.split;
                report.densified.pruned += d.counts.pruned;
            }
            if reset_now {
                reset_opacity(&mut model, 0.01);
                optimizer.opacity.reset(ctx);
            }
            gpu_model.update(ctx, &model)?;
            gaussians = model.len();
            host_seconds += host_started.elapsed().as_secs_f64();
        }
        if iteration % 10 == 0 {
            let images = frame.read(ctx)?;
            psnr = Some(crate::metrics::masked_psnr(&images.rgb, &view.view.rgb, &view.view.mask));
        }
        report.final_loss = values.terms.total;
        progress(&Progress { iteration: step, iterations: options.iterations, loss: values.terms.total, psnr, gaussians });
    }
    let model = gpu_model.read(ctx)?;
    report.gaussians = model.len();
    report.wall_seconds = started.elapsed().as_secs_f64();
    report.host_step_seconds = host_seconds;
    report.iterations_per_second = options.iterations as f64 / report.wall_seconds.max(1e-9);
    Ok((model, report))
}

fn upload_views<'a>(ctx: &GpuContext, loss: &mut GpuLoss, views: &'a [View]) -> Result<Vec<GpuView<'a>>> {
    views
        .iter()
        .map(|view| {
            let rgb = view.masked_rgb();
            let depth = view.masked_depth();
            let observation = Observation { rgb: &rgb, depth: depth.as_deref(), mask: None, unknown: None, hidden: None, coverage: None };
            let observation = loss.upload_observation(ctx, view.camera.width, view.camera.height, &observation)?;
            Ok(GpuView { view, observation, target: AlphaTarget::upload(ctx, &view.mask) })
        })
        .collect()
}

/// 3DGS's extent: 1.1 × the largest distance of a camera centre from the
/// centres' mean; for a single view, 1.1 × its distance from the object.
pub fn scene_extent(views: &[View]) -> f32 {
    let centres: Vec<_> = views.iter().map(|v| v.cam_from_obj.inverse().transform(&lie::Vector3::zeros())).collect();
    let mean = centres.iter().fold(lie::Vector3::zeros(), |a, c| a + c) / centres.len().max(1) as f64;
    let spread = centres.iter().map(|c| (c - mean).norm()).fold(0.0, f64::max);
    let radius = if centres.len() < 2 || spread == 0.0 { centres.iter().map(|c| c.norm()).fold(0.0, f64::max) } else { spread };
    (1.1 * radius) as f32
}

/// The Adam moments of every parameter group, on the GPU beside the
/// model's parameter buffers.
struct Optimizer {
    kernel: AdamKernel,
    means: GpuMoments,
    log_scales: GpuMoments,
    rotations: GpuMoments,
    opacity: GpuMoments,
    sh: GpuMoments,
}

impl Optimizer {
    fn new(ctx: &GpuContext, model: &GaussianModel) -> Self {
        let n = model.len();
        let zeros = |width| GpuMoments::upload(ctx, &AdamState::new(width, n));
        Self {
            kernel: AdamKernel::new(ctx),
            means: zeros(3),
            log_scales: zeros(3),
            rotations: zeros(4),
            opacity: zeros(1),
            sh: zeros(3 * model.sh_coeffs_per_gaussian()),
        }
    }

    /// [`AdamState::gather`] of every group, through the host.
    fn gather(&mut self, ctx: &GpuContext, rows: &[usize], fresh_from: usize) -> Result<()> {
        for moments in [&mut self.means, &mut self.log_scales, &mut self.rotations, &mut self.opacity, &mut self.sh] {
            let mut state = moments.read(ctx)?;
            state.gather(rows, fresh_from);
            *moments = GpuMoments::upload(ctx, &state);
        }
        Ok(())
    }

    /// Records and submits one step of every group on `model`'s parameters
    /// from the gradients the backward left in `grads`.
    fn step(&mut self, ctx: &GpuContext, model: &GpuModel, grads: &GpuGradients, options: &ReconOptions, position_lr: f32) {
        let Self { kernel, means, log_scales, rotations, opacity, sh } = self;
        let [p_means, p_log_scales, p_rotations, p_opacity, p_sh] = model.buffers();
        let lr = &options.lr;
        let group = |params, grads, rates, isotropic_weight| GroupStep { params, grads, rates, isotropic_weight };
        let steps = [
            (means, group(p_means, grads.means(), RowRates::uniform(position_lr), 0.0)),
            (log_scales, group(p_log_scales, grads.log_scales(), RowRates::uniform(lr.scaling), options.isotropic_weight)),
            (rotations, group(p_rotations, grads.rotations(), RowRates::uniform(lr.rotation), 0.0)),
            (opacity, group(p_opacity, grads.opacity_logits(), RowRates::uniform(lr.opacity), 0.0)),
            // A row is the Gaussian's coefficients, coefficient-major RGB: DC first.
            (sh, group(p_sh, grads.sh(), RowRates { lead: lr.sh_dc, rest: lr.sh_rest, lead_len: 3 }, 0.0)),
        ];
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        for (moments, step) in steps {
            kernel.record(ctx, &mut encoder, &options.adam, moments, &step);
        }
        ctx.queue.submit([encoder.finish()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_rate_decays_from_init_to_final() {
        let lr = LearningRates::default();
        assert!((lr.position_at(0, 100) - 1.6e-4).abs() < 1e-10);
        assert!((lr.position_at(99, 100) - 1.6e-6).abs() < 1e-11);
        // Exponential: the midpoint is the geometric mean.
        assert!((lr.position_at(50, 101) - 1.6e-5).abs() < 1e-9);
    }

    /// The steps after which the training loop resets opacities.
    fn resets(iterations: usize) -> Vec<usize> {
        let s = Schedule::scaled_to(iterations);
        (1..=iterations).filter(|&step| s.resets_opacity_after(step)).collect()
    }

    #[test]
    fn short_runs_skip_resets_and_long_runs_keep_inrias() {
        assert_eq!(resets(400), Vec::<usize>::new());
        assert_eq!(resets(3000), vec![500, 1000, 1500]);
        assert_eq!(resets(30_000), (1..=5).map(|k| k * 3000).collect::<Vec<_>>());
        for iterations in [400, 1000, 3000, 7000, 30_000] {
            for step in resets(iterations) {
                assert!(iterations - step >= MIN_ITERATIONS_BETWEEN_RESETS, "{iterations}: reset at {step}");
            }
        }
    }
}
