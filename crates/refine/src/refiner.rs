//! The refinement loop: render the model at the current pose, compare with
//! the observed crop, backpropagate to the pose twist (and, in GS-light, to
//! the SH), take an Adam step, repeat through the phases.

use std::time::{Duration, Instant};

use lie::{Se3, Vector6};
use render::loss::{Exposure, GpuLoss, GpuObservation, LossValues, RenderedPixels};
use render::{Backward, BackwardOptions, GpuBinning, GpuContext, GpuFrame, GpuGradients, GpuModel, Renderer};
use splat::binning::Binning;
use splat::model::sh_coeffs_for_degree;
use splat::loss::Observation;
use splat::{GaussianModel, RenderSettings};

use crate::adam::{Adam, StepRates};
use crate::crop::{CroppedObservation, CropWindow, ObservedFrame};
use crate::error::{RefineError, Result};
use crate::options::{OutlierRejection, Perturbation, RefineOptions, StageKind};
use crate::trace::{Trace, TraceFrame};

/// One iteration as it was run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationRecord {
    /// Global iteration number, from 0.
    pub iteration: u32,
    pub stage: StageKind,
    /// The loss at `cam_from_obj` (before this iteration's step).
    pub loss: f64,
    /// ‖Δτ‖ of this iteration's pose update (0 when the pose did not learn).
    pub step_norm: f64,
    /// Metres.
    pub cam_from_obj: Se3,
    /// Wall time of the iteration: render, loss, backward, step (and the
    /// read-backs between them).
    pub seconds: f64,
}

/// What [`Refiner::refine`] found.
#[derive(Clone, Debug)]
pub struct RefineResult {
    /// The pose of lowest loss seen (metres); the initial pose if nothing beat it.
    pub cam_from_obj: Se3,
    /// Its loss.
    pub loss: f64,
    /// The exposure affine it was seen with.
    pub exposure: Exposure,
    pub history: Vec<IterationRecord>,
    /// The stages in the order they ran (consecutive phases of one stage once).
    pub stages_run: Vec<StageKind>,
    pub crop: CropWindow,
    /// Mask pixels (render resolution) dropped as outliers.
    pub rejected_pixels: usize,
    pub elapsed: Duration,
    /// The renders at [`RefineOptions::trace_iterations`], when any were asked for.
    pub trace: Option<Trace>,
}

impl RefineResult {
    /// Writes the trace as a PNG strip (see [`Trace::write_png`]).
    pub fn trace_png(&self, path: &std::path::Path) -> Result<()> {
        self.trace.as_ref().ok_or(RefineError::EmptyTrace)?.write_png(path)
    }
}

/// The GPU pipelines and buffers of the refiner, made once per context and
/// reused from one target to the next.
pub struct Refiner {
    gpu: Pipelines,
    /// GS-light's private copy of the model, whose SH buffer learns; the
    /// caller's model is never written.
    light_model: Option<GpuModel>,
}

/// The kernels and the buffers of one iteration.
struct Pipelines {
    renderer: Renderer,
    loss: GpuLoss,
    backward: Backward,
    frame: GpuFrame,
    grads: GpuGradients,
    binning: GpuBinning,
    /// Whether the last evaluation binned a native render (`binning` then
    /// holds the images the loss saw).
    binned: bool,
}

/// The pose and exposure the loop is at, with the exposure's optimiser.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    cam_from_obj: Se3,
    loss: f64,
    exposure: Exposure,
}

/// The exposure as Adam sees it: `scale = exp(log_scale)` stays positive.
struct ExposureParams {
    log_scale: f64,
    offset: f64,
    adam: Adam,
}

impl ExposureParams {
    fn exposure(&self) -> Exposure {
        Exposure::global(self.log_scale.exp() as f32, self.offset as f32)
    }

    fn step(&mut self, values: &LossValues, lr: f64) {
        let (v_scale, v_offset) = values.v_exposure.global();
        let gradient = [v_scale * self.log_scale.exp(), v_offset];
        if gradient.iter().all(|g| g.is_finite()) {
            let step = self.adam.step(&gradient, |_| lr);
            self.log_scale += step[0];
            self.offset += step[1];
        }
    }
}

impl Refiner {
    pub fn new(ctx: &GpuContext) -> Self {
        Self {
            gpu: Pipelines {
                renderer: Renderer::new(ctx),
                loss: GpuLoss::new(ctx),
                backward: Backward::new(ctx),
                frame: GpuFrame::new(ctx),
                grads: GpuGradients::new(ctx),
                binning: GpuBinning::new(ctx),
                binned: false,
            },
            light_model: None,
        }
    }

    /// The forward renderer the loop uses, for callers that render the same
    /// models between refinements (compiling a second one costs start-up time).
    pub fn renderer(&mut self) -> &mut Renderer {
        &mut self.gpu.renderer
    }

    /// Refines `init` (cam_from_obj, metres) against `observed`. `model` is
    /// `host` on the GPU (GS-light starts from `host`'s SH and the crop
    /// comes from its bounding box); neither is changed.
    pub fn refine(
        &mut self,
        ctx: &GpuContext,
        observed: &ObservedFrame,
        model: &GpuModel,
        host: &GaussianModel,
        init: Se3,
        options: &RefineOptions,
    ) -> Result<RefineResult> {
        let started = Instant::now();
        options.validate()?;
        if !init.matrix().iter().all(|v| v.is_finite()) {
            return Err(RefineError::NonFiniteInit);
        }
        if host.is_empty() || model.is_empty() {
            return Err(RefineError::EmptyModel);
        }
        if host.len() != model.len() as usize || host.sh_degree != model.sh_degree() {
            return Err(RefineError::ModelMismatch {
                host: host.len(),
                gpu: model.len(),
                host_degree: host.sh_degree,
                gpu_degree: model.sh_degree(),
            });
        }
        check_sizes(observed)?;
        if !observed.mask.iter().any(|&m| m) {
            return Err(RefineError::EmptyMask);
        }
        let settings = RenderSettings::default();
        let bounds = host.bounding_box().ok_or(RefineError::EmptyModel)?;
        let crop = CropWindow::around(
            &observed.camera,
            bounds,
            &init,
            options.crop_margin,
            options.max_crop_side,
            settings.near,
        )?;
        let mut target = crop.resample(observed, options.filter_downscaled, options.occluders_unknown)?;
        if !target.mask.iter().any(|&m| m) {
            return Err(RefineError::EmptyMask);
        }
        let gpu = &mut self.gpu;
        let mut observation = gpu.upload(ctx, &crop, &target)?;

        let mut exposure = ExposureParams { log_scale: 0.0, offset: 0.0, adam: Adam::new(2) };
        let mut current = Candidate { cam_from_obj: init, loss: f64::INFINITY, exposure: exposure.exposure() };
        let mut best = current;
        let mut history = Vec::new();
        let mut stages_run: Vec<StageKind> = Vec::new();
        let mut trace = (!options.trace_iterations.is_empty()).then(|| Trace {
            width: crop.camera.width,
            height: crop.camera.height,
            observed: target.rgb.clone(),
            frames: Vec::new(),
        });
        let mut rejected_pixels = 0;
        let mut iteration = 0u32;
        let mut diverged = false;

        // What GS-light has learned carries over into a following light phase.
        let mut light: Option<LightState> = None;
        'phases: for planned in options.plan() {
            if stages_run.last() != Some(&planned.stage()) {
                stages_run.push(planned.stage());
            }
            if !planned.learns_light {
                light = None;
            } else if light.is_none() {
                light = Some(start_light(ctx, &mut self.light_model, host)?);
            }
            let mut pose_adam = Adam::new(6);
            // The twist is (ρ, φ): translation first.
            let phase_rates: Vec<f64> = [planned.phase.lr_translation; 3].into_iter().chain([planned.phase.lr_rotation; 3]).collect();
            let mut rates = StepRates::new(phase_rates.clone());
            for _ in 0..planned.phase.iterations {
                let iteration_started = Instant::now();
                let render_model = match (&light, &self.light_model) {
                    (Some(_), Some(copy)) => copy,
                    _ => model,
                };
                current.exposure = exposure.exposure();
                let values = gpu.evaluate(ctx, render_model, &current, &crop, &observation, options)?;
                current.loss = values.terms.total;
                if !current.loss.is_finite() {
                    diverged = true;
                    break 'phases;
                }
                if current.loss < best.loss {
                    best = current;
                }
                if let Some(trace) = trace.as_mut().filter(|_| options.trace_iterations.contains(&iteration)) {
                    trace.frames.push(gpu.trace_frame(ctx, iteration, &current.exposure)?);
                }

                let evaluated_at = current.cam_from_obj;
                let wanted = BackwardOptions { pose: planned.moves_pose, geometry: false, sh: light.is_some(), nocs_image: false };
                let mut v_images = gpu.loss.image_gradients()?;
                if gpu.binned {
                    v_images = gpu.binning.spread(ctx, v_images)?;
                }
                gpu.backward.run_into(ctx, &mut gpu.grads, render_model, &gpu.frame, v_images, &wanted)?;
                let step_norm = if planned.moves_pose {
                    let (left, right) = gpu.grads.read_twists(ctx)?;
                    let gradient = match planned.phase.perturbation {
                        Perturbation::Left => left,
                        Perturbation::Right => right,
                    };
                    if !gradient.iter().all(|g| g.is_finite()) {
                        diverged = true;
                        break 'phases;
                    }
                    let lr = match options.step_adaptation {
                        Some(a) => rates.update(gradient.as_slice(), a.shrink, a.grow),
                        None => &phase_rates,
                    };
                    let step = pose_adam.step(gradient.as_slice(), |i| lr[i]);
                    let tau = Vector6::from_column_slice(&step);
                    current.cam_from_obj = match planned.phase.perturbation {
                        Perturbation::Left => current.cam_from_obj.left_perturb(&tau),
                        Perturbation::Right => current.cam_from_obj.right_perturb(&tau),
                    };
                    tau.norm()
                } else {
                    0.0
                };
                exposure.step(&values, options.lr_exposure);
                if let (Some(light), Some(copy)) = (light.as_mut(), self.light_model.as_ref()) {
                    let v_sh = gpu.grads.read(ctx)?.model.sh;
                    light.step(ctx, copy, &v_sh, options);
                }
                history.push(IterationRecord {
                    iteration,
                    stage: planned.stage(),
                    loss: current.loss,
                    step_norm,
                    cam_from_obj: evaluated_at,
                    seconds: iteration_started.elapsed().as_secs_f64(),
                });
                iteration += 1;
                if planned.moves_pose && step_norm < options.min_step {
                    break;
                }
            }
            if let Some(rejection) = options.outliers.filter(|o| o.after_phase == planned.index) {
                let render_model = self.light_model.as_ref().filter(|_| light.is_some()).unwrap_or(model);
                current.exposure = exposure.exposure();
                gpu.evaluate(ctx, render_model, &current, &crop, &observation, options)?;
                let dropped = gpu.reject_outliers(ctx, &current, &crop, &mut target, &rejection)?;
                if dropped > 0 {
                    rejected_pixels += dropped;
                    observation = gpu.upload(ctx, &crop, &target)?;
                    // The objective changed: losses before and after do not compare.
                    best.loss = gpu.evaluate(ctx, render_model, &best, &crop, &observation, options)?.terms.total;
                }
            }
        }

        // The last step's pose has not been scored yet.
        if !diverged && !history.is_empty() {
            let render_model = self.light_model.as_ref().filter(|_| stages_run.last() == Some(&StageKind::Light));
            current.exposure = exposure.exposure();
            let loss = gpu.evaluate(ctx, render_model.unwrap_or(model), &current, &crop, &observation, options)?;
            current.loss = loss.terms.total;
            if current.loss < best.loss {
                best = current;
            }
        }
        if best.loss.is_infinite() {
            // No phase ran: score the initial pose so the result says what it is.
            best.loss = gpu.evaluate(ctx, model, &best, &crop, &observation, options)?.terms.total;
        }
        if let Some(trace) = trace.as_mut() {
            let render_model = self.light_model.as_ref().filter(|_| stages_run.last() == Some(&StageKind::Light));
            gpu.evaluate(ctx, render_model.unwrap_or(model), &best, &crop, &observation, options)?;
            trace.frames.push(gpu.trace_frame(ctx, iteration, &best.exposure)?);
        }
        Ok(RefineResult {
            cam_from_obj: best.cam_from_obj,
            loss: best.loss,
            exposure: best.exposure,
            history,
            stages_run,
            crop,
            rejected_pixels,
            elapsed: started.elapsed(),
            trace,
        })
    }
}

impl Pipelines {
    fn upload(&mut self, ctx: &GpuContext, crop: &CropWindow, target: &CroppedObservation) -> Result<GpuObservation> {
        let observation = Observation {
            rgb: &target.rgb,
            depth: target.depth.as_deref(),
            mask: Some(&target.mask),
            unknown: Some(&target.unknown),
            hidden: Some(&target.hidden),
            coverage: Some(&target.coverage),
        };
        Ok(self.loss.upload_observation(ctx, crop.camera.width, crop.camera.height, &observation)?)
    }

    /// Renders `at` into `self.frame` and evaluates the loss (its image
    /// gradients stay in `self.loss`).
    fn evaluate(
        &mut self,
        ctx: &GpuContext,
        model: &GpuModel,
        at: &Candidate,
        crop: &CropWindow,
        observation: &GpuObservation,
        options: &RefineOptions,
    ) -> Result<LossValues> {
        if let Some(binning) = native_binning(crop, options)? {
            self.renderer.render_into(ctx, &mut self.frame, model, &at.cam_from_obj, &crop.native, &RenderSettings::default())?;
            let rendered = self.binning.bin(ctx, &self.frame, binning)?;
            self.binned = true;
            return Ok(self.loss.evaluate(ctx, rendered, observation, &options.loss, &at.exposure)?);
        }
        let pixel_scale = if options.filter_downscaled { crop.pixel_scale() } else { [1.0; 2] };
        let settings = RenderSettings { pixel_scale, ..RenderSettings::default() };
        self.renderer.render_into(ctx, &mut self.frame, model, &at.cam_from_obj, &crop.camera, &settings)?;
        self.binned = false;
        let rendered = RenderedPixels::of_frame(&self.frame)?;
        Ok(self.loss.evaluate(ctx, rendered, observation, &options.loss, &at.exposure)?)
    }

    /// The images the last evaluation's loss saw, at the crop's size.
    fn read_images(&self, ctx: &GpuContext) -> Result<splat::RenderOutput> {
        Ok(if self.binned { self.binning.read(ctx)? } else { self.frame.read(ctx)? })
    }

    fn trace_frame(&self, ctx: &GpuContext, iteration: u32, exposure: &Exposure) -> Result<TraceFrame> {
        let images = self.read_images(ctx)?;
        let rgb = images.rgb.iter().map(|c| std::array::from_fn(|k| exposure.scale[k] * c[k] + exposure.offset[k])).collect();
        Ok(TraceFrame { iteration, rgb })
    }

    /// Drops mask pixels that the render in `self.frame` (made at `at`)
    /// cannot explain; returns how many. Never empties the mask.
    fn reject_outliers(
        &self,
        ctx: &GpuContext,
        at: &Candidate,
        crop: &CropWindow,
        target: &mut CroppedObservation,
        rejection: &OutlierRejection,
    ) -> Result<usize> {
        let images = self.read_images(ctx)?;
        let n = (crop.camera.width * crop.camera.height) as usize;
        let exposed = |p: usize, k: usize| at.exposure.scale[k] * images.rgb[p][k] + at.exposure.offset[k];
        let residual = |p: usize| (0..3).map(|k| (exposed(p, k) - target.rgb[p][k]).abs()).sum::<f32>() / 3.0;
        let covered = |p: usize| target.mask[p] && images.alpha[p] > 0.99;
        let mut residuals: Vec<f32> = (0..n).filter(|&p| covered(p)).map(residual).collect();
        let threshold = if residuals.is_empty() {
            f32::INFINITY
        } else {
            let rank = ((residuals.len() - 1) as f64 * rejection.quantile).round() as usize;
            let (_, quantile, _) = residuals.select_nth_unstable_by(rank, f32::total_cmp);
            quantile.max(rejection.min_residual)
        };
        let depth_ahead = |p: usize| {
            target.depth.as_ref().is_some_and(|depth| {
                let alpha = images.alpha[p];
                depth[p] > 0.0 && alpha > 0.5 && depth[p] < images.depth[p] / alpha - rejection.depth_ahead_m
            })
        };
        let outliers: Vec<usize> =
            (0..n).filter(|&p| target.mask[p] && ((covered(p) && residual(p) > threshold) || depth_ahead(p))).collect();
        let masked = target.mask.iter().filter(|&&m| m).count();
        if outliers.len() >= masked {
            return Ok(0);
        }
        for &p in &outliers {
            target.mask[p] = false;
            target.rgb[p] = [0.0; 3];
        }
        Ok(outliers.len())
    }
}

/// The binning of a native render into the crop, where
/// [`RefineOptions::max_native_render_side`] asks for one: the crop is
/// downscaled and its window no longer than that.
fn native_binning(crop: &CropWindow, options: &RefineOptions) -> Result<Option<Binning>> {
    let binning = crop.binning()?;
    let fits = crop.width.max(crop.height) <= options.max_native_render_side;
    Ok((binning.downscales() && fits).then_some(binning))
}

/// Uploads `host` as GS-light's private copy (reusing its buffers when the
/// size matches) and sets up the SH optimiser.
fn start_light(ctx: &GpuContext, copy: &mut Option<GpuModel>, host: &GaussianModel) -> Result<LightState> {
    match copy.as_mut() {
        Some(copy) => copy.update(ctx, host)?,
        None => *copy = Some(GpuModel::upload(ctx, host)?),
    }
    Ok(LightState { sh: host.sh.clone(), coeffs: sh_coeffs_for_degree(host.sh_degree), adam: Adam::new(3 * host.sh.len()) })
}

/// The SH GS-light learns, on the host, with its optimiser.
struct LightState {
    sh: Vec<[f32; 3]>,
    coeffs: usize,
    adam: Adam,
}

impl LightState {
    /// One Adam step on the SH (DC and higher degrees at their own rates),
    /// written into the private GPU copy.
    fn step(&mut self, ctx: &GpuContext, copy: &GpuModel, v_sh: &[[f64; 3]], options: &RefineOptions) {
        let gradient: Vec<f64> = v_sh.iter().flatten().copied().collect();
        if gradient.len() != 3 * self.sh.len() || !gradient.iter().all(|g| g.is_finite()) {
            return;
        }
        let coeffs = self.coeffs;
        let light = options.light;
        let step = self.adam.step(&gradient, |i| if (i / 3) % coeffs == 0 { light.lr_sh_dc } else { light.lr_sh_rest });
        for (value, delta) in self.sh.iter_mut().flatten().zip(step) {
            *value += delta as f32;
        }
        let [.., sh_buffer] = copy.buffers();
        ctx.queue.write_buffer(sh_buffer, 0, bytemuck::cast_slice(&self.sh));
    }
}

fn check_sizes(observed: &ObservedFrame) -> Result<()> {
    let (width, height) = (observed.camera.width, observed.camera.height);
    let expected = width as usize * height as usize;
    let check = |field, len| {
        if len == expected {
            Ok(())
        } else {
            Err(RefineError::SizeMismatch { field, len, expected, width, height })
        }
    };
    check("rgb", observed.rgb.len())?;
    check("mask", observed.mask.len())?;
    if let Some(occluders) = observed.occluders {
        check("occluders", occluders.len())?;
    }
    if let Some(depth) = observed.depth {
        check("depth", depth.len())?;
    }
    Ok(())
}
