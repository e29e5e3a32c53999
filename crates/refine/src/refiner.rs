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
use crate::options::{OutlierRejection, Perturbation, Phase, PlannedPhase, RefineOptions, StageKind};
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
    /// Wall time of the run's own calls (not of other runs' turns between them).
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
    /// The run whose model and colours `light_model` holds: runs taking
    /// turns each put theirs back before they go on.
    light_owner: Option<u64>,
    /// The id of the next [`RefineRun`].
    next_run: u64,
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
            light_owner: None,
            next_run: 0,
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
        let run = self.start(ctx, observed, model, host, init, options)?;
        self.finish(ctx, run)
    }

    /// [`Self::refine`] set up but no iteration run: the crop cut and the
    /// observation uploaded. Run it on with [`Self::advance`] and
    /// [`Self::finish`].
    pub fn start<'a>(
        &mut self,
        ctx: &GpuContext,
        observed: &ObservedFrame,
        model: &'a GpuModel,
        host: &'a GaussianModel,
        init: Se3,
        options: &'a RefineOptions,
    ) -> Result<RefineRun<'a>> {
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
        let target = crop.resample(observed, options.filter_downscaled, options.occluders_unknown)?;
        if !target.mask.iter().any(|&m| m) {
            return Err(RefineError::EmptyMask);
        }
        let observation = self.gpu.upload(ctx, &crop, &target)?;
        let exposure = ExposureParams { log_scale: 0.0, offset: 0.0, adam: Adam::new(2) };
        let current = Candidate { cam_from_obj: init, loss: f64::INFINITY, exposure: exposure.exposure() };
        let trace = (!options.trace_iterations.is_empty()).then(|| Trace {
            width: crop.camera.width,
            height: crop.camera.height,
            observed: target.rgb.clone(),
            frames: Vec::new(),
        });
        self.next_run += 1;
        Ok(RefineRun {
            id: self.next_run,
            model,
            host,
            options,
            busy: started.elapsed(),
            crop,
            target,
            observation,
            exposure,
            current,
            best: current,
            history: Vec::new(),
            stages_run: Vec::new(),
            trace,
            rejected_pixels: 0,
            iteration: 0,
            diverged: false,
            light: None,
            plan: options.plan(),
            phase: 0,
            in_phase: None,
        })
    }

    /// Runs `run` on until it has made `until_iteration` iterations in all
    /// (or its phases end, or it diverges). Runs may take turns on one
    /// refiner: each keeps its own optimisers, mask and GS-light colours.
    pub fn advance(&mut self, ctx: &GpuContext, run: &mut RefineRun, until_iteration: u32) -> Result<()> {
        let entered = Instant::now();
        let advanced = self.claim_light(ctx, run).and_then(|()| self.run_phases(ctx, run, until_iteration));
        run.busy += entered.elapsed();
        advanced
    }

    /// Puts `run`'s model and learned colours into GS-light's copy where
    /// another run has had it since.
    fn claim_light(&mut self, ctx: &GpuContext, run: &RefineRun) -> Result<()> {
        if let (Some(light), Some(copy)) = (&run.light, self.light_model.as_mut()) {
            if self.light_owner != Some(run.id) {
                copy.update(ctx, run.host)?;
                light.write(ctx, copy);
                self.light_owner = Some(run.id);
            }
        }
        Ok(())
    }

    /// Runs what is left of `run`, scores its last step and returns the
    /// pose of lowest loss it saw.
    pub fn finish(&mut self, ctx: &GpuContext, mut run: RefineRun) -> Result<RefineResult> {
        self.advance(ctx, &mut run, u32::MAX)?;
        let entered = Instant::now();
        let (gpu, model, options) = (&mut self.gpu, run.model, run.options);
        // GS-light's colours, where the last stage learned them.
        let render_model = run.render_model(self.light_model.as_ref());
        // The last step's pose has not been scored yet.
        if !run.diverged && !run.history.is_empty() {
            run.current.exposure = run.exposure.exposure();
            let loss = gpu.evaluate(ctx, render_model, &run.current, &run.crop, &run.observation, options)?;
            run.current.loss = loss.terms.total;
            if run.current.loss < run.best.loss {
                run.best = run.current;
            }
        }
        if run.best.loss.is_infinite() {
            // No phase ran: score the initial pose so the result says what it is.
            run.best.loss = gpu.evaluate(ctx, model, &run.best, &run.crop, &run.observation, options)?.terms.total;
        }
        if let Some(trace) = run.trace.as_mut() {
            gpu.evaluate(ctx, render_model, &run.best, &run.crop, &run.observation, options)?;
            trace.frames.push(gpu.trace_frame(ctx, run.iteration, &run.best.exposure)?);
        }
        Ok(RefineResult {
            cam_from_obj: run.best.cam_from_obj,
            loss: run.best.loss,
            exposure: run.best.exposure,
            history: run.history,
            stages_run: run.stages_run,
            crop: run.crop,
            rejected_pixels: run.rejected_pixels,
            elapsed: run.busy + entered.elapsed(),
            trace: run.trace,
        })
    }

    fn run_phases(&mut self, ctx: &GpuContext, run: &mut RefineRun, until_iteration: u32) -> Result<()> {
        while !run.diverged && run.phase < run.plan.len() {
            let planned = run.plan[run.phase].clone();
            let phase = match run.in_phase.take() {
                Some(phase) => phase,
                None => {
                    if run.stages_run.last() != Some(&planned.stage()) {
                        run.stages_run.push(planned.stage());
                    }
                    // What GS-light has learned carries over into a following light phase.
                    if !planned.learns_light {
                        run.light = None;
                    } else if run.light.is_none() {
                        run.light = Some(start_light(ctx, &mut self.light_model, run.host)?);
                        self.light_owner = Some(run.id);
                    }
                    PhaseState::new(&planned.phase)
                }
            };
            if phase.iterations_run < planned.phase.iterations && !phase.converged {
                if run.iteration >= until_iteration {
                    run.in_phase = Some(phase);
                    return Ok(());
                }
                run.in_phase = Some(self.iterate(ctx, run, &planned, phase)?);
                continue;
            }
            if let Some(rejection) = run.options.outliers.filter(|o| o.after_phase == planned.index) {
                let render_model = run.render_model(self.light_model.as_ref());
                let (gpu, options) = (&mut self.gpu, run.options);
                run.current.exposure = run.exposure.exposure();
                gpu.evaluate(ctx, render_model, &run.current, &run.crop, &run.observation, options)?;
                let dropped = gpu.reject_outliers(ctx, &run.current, &run.crop, &mut run.target, &rejection)?;
                if dropped > 0 {
                    run.rejected_pixels += dropped;
                    run.observation = gpu.upload(ctx, &run.crop, &run.target)?;
                    // The objective changed: losses before and after do not compare.
                    run.best.loss = gpu.evaluate(ctx, render_model, &run.best, &run.crop, &run.observation, options)?.terms.total;
                }
            }
            run.phase += 1;
        }
        Ok(())
    }

    /// One iteration of `planned` for `run`: render, loss, backward, step.
    fn iterate(&mut self, ctx: &GpuContext, run: &mut RefineRun, planned: &PlannedPhase, mut phase: PhaseState) -> Result<PhaseState> {
        let iteration_started = Instant::now();
        let (gpu, options) = (&mut self.gpu, run.options);
        let render_model = run.render_model(self.light_model.as_ref());
        run.current.exposure = run.exposure.exposure();
        let values = gpu.evaluate(ctx, render_model, &run.current, &run.crop, &run.observation, options)?;
        run.current.loss = values.terms.total;
        if !run.current.loss.is_finite() {
            run.diverged = true;
            return Ok(phase);
        }
        if run.current.loss < run.best.loss {
            run.best = run.current;
        }
        if let Some(trace) = run.trace.as_mut().filter(|_| options.trace_iterations.contains(&run.iteration)) {
            trace.frames.push(gpu.trace_frame(ctx, run.iteration, &run.current.exposure)?);
        }

        let evaluated_at = run.current.cam_from_obj;
        let wanted = BackwardOptions { pose: planned.moves_pose, geometry: false, sh: run.light.is_some(), nocs_image: false };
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
                run.diverged = true;
                return Ok(phase);
            }
            let lr = match options.step_adaptation {
                Some(a) => phase.rates.update(gradient.as_slice(), a.shrink, a.grow),
                None => &phase.phase_rates,
            };
            let step = phase.pose_adam.step(gradient.as_slice(), |i| lr[i]);
            let tau = Vector6::from_column_slice(&step);
            run.current.cam_from_obj = match planned.phase.perturbation {
                Perturbation::Left => run.current.cam_from_obj.left_perturb(&tau),
                Perturbation::Right => run.current.cam_from_obj.right_perturb(&tau),
            };
            tau.norm()
        } else {
            0.0
        };
        run.exposure.step(&values, options.lr_exposure);
        if let (Some(light), Some(copy)) = (run.light.as_mut(), self.light_model.as_ref()) {
            let v_sh = gpu.grads.read(ctx)?.model.sh;
            light.step(ctx, copy, &v_sh, options);
        }
        run.history.push(IterationRecord {
            iteration: run.iteration,
            stage: planned.stage(),
            loss: run.current.loss,
            step_norm,
            cam_from_obj: evaluated_at,
            seconds: iteration_started.elapsed().as_secs_f64(),
        });
        run.iteration += 1;
        phase.iterations_run += 1;
        phase.converged = planned.moves_pose && step_norm < options.min_step;
        Ok(phase)
    }
}

/// A refinement under way, paused between two iterations. Runs made by
/// [`Refiner::start`] on one refiner may be advanced in turns (the
/// pipeline races its starts through the first iterations and lets the
/// best fitting go on alone); [`Refiner::refine`] is start and finish in one.
pub struct RefineRun<'a> {
    /// Tells the runs of one refiner apart.
    id: u64,
    model: &'a GpuModel,
    host: &'a GaussianModel,
    options: &'a RefineOptions,
    /// Time spent in this run's calls (not while others ran).
    busy: Duration,
    crop: CropWindow,
    target: CroppedObservation,
    observation: GpuObservation,
    exposure: ExposureParams,
    current: Candidate,
    best: Candidate,
    history: Vec<IterationRecord>,
    stages_run: Vec<StageKind>,
    trace: Option<Trace>,
    rejected_pixels: usize,
    iteration: u32,
    diverged: bool,
    light: Option<LightState>,
    plan: Vec<PlannedPhase>,
    /// Index into `plan` of the phase under way.
    phase: usize,
    /// That phase's optimiser, once it has begun.
    in_phase: Option<PhaseState>,
}

impl<'a> RefineRun<'a> {
    /// The model it renders: GS-light's copy while a phase learns its colours.
    fn render_model<'m>(&self, light_copy: Option<&'m GpuModel>) -> &'m GpuModel
    where
        'a: 'm,
    {
        match (&self.light, light_copy) {
            (Some(_), Some(copy)) => copy,
            _ => self.model,
        }
    }

    /// Iterations run so far.
    pub fn iterations(&self) -> u32 {
        self.iteration
    }

    /// Where the next iteration starts (metres): the pose after the last step.
    pub fn cam_from_obj(&self) -> Se3 {
        self.current.cam_from_obj
    }
}

/// The pose optimiser of the phase under way. Adam's moments restart with
/// every phase: a twist means something else under the other perturbation.
struct PhaseState {
    pose_adam: Adam,
    /// The twist is (ρ, φ): translation first.
    phase_rates: Vec<f64>,
    rates: StepRates,
    iterations_run: u32,
    /// An update fell under `min_step`: the phase is over.
    converged: bool,
}

impl PhaseState {
    fn new(phase: &Phase) -> Self {
        let phase_rates: Vec<f64> = [phase.lr_translation; 3].into_iter().chain([phase.lr_rotation; 3]).collect();
        Self { pose_adam: Adam::new(6), rates: StepRates::new(phase_rates.clone()), phase_rates, iterations_run: 0, converged: false }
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
        self.write(ctx, copy);
    }

    /// Puts these SH into the private GPU copy.
    fn write(&self, ctx: &GpuContext, copy: &GpuModel) {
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
