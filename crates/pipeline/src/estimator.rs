//! One target through the pipeline: from an initial `cam_from_obj`, GS-ICP
//! against the depth, then the GS-refiner. Shared by the CLI's dataset run
//! and the Python module.

use std::time::Instant;

use icp::IcpOptions;
use lie::{Camera, Se3};
use refine::{LightSchedule, ObservedFrame, RefineOptions, RefineResult, RefineRun, Refiner, StageKind};
use render::GpuContext;
use splat::RenderOutput;
use serde::Serialize;

use crate::error::{PipelineError, Result};
use crate::fit::FitWindow;
pub use crate::icp_stage::IcpStarts;
use crate::models::ObjectModel;
use crate::init::Init;
use crate::stages::Stages;

/// The observation of one target: the full frame and the object's mask.
#[derive(Clone, Copy, Debug)]
pub struct TargetImage<'a> {
    /// Colour in [0, 1], the colour space of the model (sRGB for models
    /// reconstructed from BOP images), row-major.
    pub rgb: &'a [[f32; 3]],
    /// Depth in metres (≤ 0: none); `None` for RGB-only estimation.
    pub depth_m: Option<&'a [f32]>,
    pub mask: &'a [bool],
    /// Pixels of the other objects' masks (the other instances of the
    /// frame): the object may lie hidden behind them, so its silhouette is
    /// not scored there. Without them an occluded object's mask looks too
    /// small and the silhouette fits push it away from the camera.
    pub occluders: Option<&'a [bool]>,
    pub camera: Camera,
}

impl TargetImage<'_> {
    /// Whether another object may hide the object at pixel `p`: one of the
    /// occluders and not the object's own (the mask wins where a caller's
    /// occluders overlap it).
    pub(crate) fn may_hide(&self, p: usize) -> bool {
        !self.mask[p] && self.occluders.is_some_and(|o| o[p])
    }
}

/// A stage of [`Estimate::stages`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    Init,
    Align,
    Icp,
    Camera,
    Object,
    Light,
    Realign,
}

impl From<StageKind> for Stage {
    fn from(kind: StageKind) -> Self {
        match kind {
            StageKind::Camera => Self::Camera,
            StageKind::Object => Self::Object,
            StageKind::Light => Self::Light,
        }
    }
}

/// What one stage did.
#[derive(Clone, Debug, PartialEq)]
pub struct StageRecord {
    pub stage: Stage,
    /// The pose after the stage (metres).
    pub cam_from_obj: Se3,
    /// Refiner stages: the lowest loss seen in the stage; align, realign:
    /// 1 − the fit score it ends with; ICP: the RMSE of its inliers, metres.
    pub loss: Option<f64>,
    /// ICP: Gauss-Newton steps; refiner stages: iterations.
    pub iterations: u32,
    /// Wall time (refiner stages: the sum of their iterations; the
    /// refiner's set-up and outlier passes are only in
    /// [`Estimate::refine_seconds`]).
    pub seconds: Option<f64>,
    /// Why a stage was skipped or its result rejected.
    pub note: Option<String>,
}

/// The settings of [`Estimator::estimate`].
#[derive(Clone, Debug, PartialEq)]
pub struct PipelineOptions {
    pub stages: Stages,
    pub icp: IcpOptions,
    /// A registration whose inlier fraction is below this is rejected (the
    /// pose before ICP is kept).
    pub min_icp_inlier_fraction: f64,
    /// Its `stages` field is replaced by [`Self::stages`]`.refine`.
    pub refine: RefineOptions,
    /// Further GS-ICP starts besides the initial pose; the registrations are
    /// compared by [`Estimator`]'s fit score (see `max_icp_fit_loss`).
    pub icp_starts: IcpStarts,
    /// The registration of best fit (the model's silhouette, alpha ≥ 0.5,
    /// against the mask, counting only pixels whose rendered depth agrees
    /// with the observed one) is rejected if it fits worse than the pose
    /// before ICP by more than this: ICP can fit a pose tens of degrees off
    /// to the depth inside the mask. `None`: no check, and with a single
    /// start the registration is taken as it is.
    pub max_icp_fit_loss: Option<f64>,
    /// The refiner leaves `TargetImage::occluders` out of its loss too
    /// (`refine::RefineOptions::occluders_unknown`; its silhouette term
    /// leaves them out either way). Off by default: on the demo's 16
    /// targets it changed ADD(-S) of the full pipeline 0.50 → 0.56 but R<5°
    /// 0.50 → 0.38, and R<5° of the refiner from GT + 10°/10 mm 0.75 → 0.69;
    /// on a half-hidden synthetic object it is what keeps the pose.
    pub refine_occluders: bool,
    /// Of several starts, the stages after the alignment (ICP, the refiner,
    /// the realignment; where none runs, this is 1) run from this many of
    /// the best ranked ([`ScoredStart::rank`]) and the answer is the one
    /// whose final pose fits best ([`Estimate::fit`]); 1: from the best
    /// ranked only.
    pub refined_starts: usize,
    /// Only the best ranked start is refined when its rank leads the
    /// second's by at least this much ([`ScoredStart::rank`]): a clear
    /// ranking is seldom overturned by refining the others. `None`: always
    /// [`Self::refined_starts`].
    pub confident_lead: Option<f64>,
    /// With several starts to refine, a race drops those that trail early.
    /// `None`: each runs to the end.
    pub race: Option<Race>,
}

/// A race of the refined starts: each runs [`Self::iterations`] refiner
/// iterations, then only those whose pose fits within [`Self::margin`] of
/// the best ([`Estimator::fit_score`], 0 to 1) run on to the end, where the
/// best final fit wins.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Race {
    pub iterations: u32,
    pub margin: f64,
}

/// Weight of the depth L1 per metre of depth error. The reference's β =
/// 2e-5 is the weight of a depth in its own units and, with depth in metres,
/// leaves the depth term without effect: on synthetic RGB-D frames the
/// refiner then pushed translations 7–40 mm off; at 5 (a 1 cm error costs
/// 0.05, a sixth of a typical photometric loss) they stayed at 2–4 mm.
pub const DEPTH_WEIGHT_PER_M: f64 = 5.0;

/// Weight of the refiner's silhouette term (`splat::loss::LossConfig::
/// silhouette_weight`; the reference has none): the render's alpha,
/// sharpened about ½, against each crop pixel's share of the mask. On the
/// fixed 74-target LM-O sample (RGB only, GT + 10°/10 mm) it raised R<5°
/// from 0.730 to 0.932 and took the mean error along the camera ray from
/// +3.2 to +0.9 mm, no column lower (`docs/results/studies.md`); 8 was
/// chosen on the donut of `tests/convergence.rs` (4 and 16 tried). Not in
/// `refine::RefineOptions::default`: at the reference's own rates (fixed,
/// translations in metres per step) the self-rendered ape of
/// `refine/tests/self_consistency.rs` ends 1.05° off with it, within 1°
/// without.
pub const SILHOUETTE_WEIGHT: f64 = 8.0;

/// The reference's translation learning rates (0.005, 0.01, 0.01, 0.01 per
/// phase) are scaled by this. Read as metres per Adam step they moved
/// translations by up to a centimetre per iteration, and real LM-O frames
/// (RGB only) drifted 10 → 134 mm.
pub const TRANSLATION_LR_SCALE: f64 = 0.1;

/// The reference code's GS-light schedule. [`LightSchedule::ObjectPhases`]
/// lowers the rotation error where the scene's light differs from the
/// model's (synthetic frames), but on the real LM-O sample it traded R<5°
/// (0.689 → 0.635) for the median rotation error and MSSD/MSPD (`docs/results/studies.md`,
/// "GS-light under a changed light"): it is `--light-schedule object`.
pub const LIGHT_SCHEDULE: LightSchedule = LightSchedule::Reference;

/// The refiner's iterations in all, the reference's 175-iteration schedule
/// shrunk to this ([`PipelineOptions::with_refine_iterations`]): what every
/// table of the README is made with, at a third of the reference's time.
/// With the step adaptation, 60 instead of 30 raised R<5° on a fixed
/// 74-target LM-O sample from 0.608 to 0.743 and R<5° & t<1 cm from 0.568
/// to 0.662, no column lower (`docs/results/studies.md`, "The refiner on
/// a fixed LM-O sample"), at twice the refiner's time.
pub const REFINE_ITERATIONS: u32 = 60;

/// [`PipelineOptions::refined_starts`] by default. On the fixed 74-target
/// LM-O sample from the coarse stage (every 10th frame, RGB only), refining
/// the best 1, 2 and 3 of the 8 ranked hypotheses gave ADD(-S) 0.716, 0.797,
/// 0.824, R<5° & t<1 cm 0.486, 0.608, 0.635 and AR_MSPD 0.859, 0.900, 0.914
/// (`docs/results/studies.md`, "Refining several hypotheses"), for about as
/// many refiner runs per target.
pub const REFINED_STARTS: usize = 3;

/// [`PipelineOptions::confident_lead`] by default. On the 74-target LM-O
/// sample, against three refined starts everywhere, a lead of 0.03 left
/// 23 targets with one refiner run (2.38 runs per target instead of 3) and
/// no column lower (ADD(-S) 0.824 → 0.838, AR_MSSD 0.805 → 0.809, AR_MSPD
/// 0.914 equal); 0.005–0.05 tried, 0.02 and less lowered AR. On the 71
/// targets of the first fifth of the frames outside the sample: 2.15 runs
/// per target, AR_MSSD 0.777 → 0.775, the rest equal (`docs/results/studies.md`,
/// "Refining one start where the ranking is clear").
pub const CONFIDENT_LEAD: f64 = 0.03;

/// [`PipelineOptions::race`] by default: none. A race of 20
/// iterations with a margin of 0.03 kept every column of the 74-target
/// LM-O sample it was chosen on (2.0 starts per target run to the end
/// instead of 2.38), but on 70 targets of other frames two fell out of
/// ADD(-S) (0.800 → 0.771) and on the demo one did: the start that ends
/// best may trail by 0.065 after 20 iterations (`docs/results/studies.md`,
/// "Racing the refined starts").
pub const RACE: Option<Race> = None;

/// The margin of a race asked for by its iterations alone (the CLI's
/// `--race-iterations`, Python's `race_iterations=`).
pub const RACE_MARGIN: f64 = 0.03;

impl PipelineOptions {
    /// The defaults, but with the reference's translation learning rates
    /// scaled by `scale` instead of [`TRANSLATION_LR_SCALE`].
    pub fn with_translation_lr_scale(scale: f64) -> Self {
        let mut refine = RefineOptions::default().with_light_schedule(LIGHT_SCHEDULE);
        refine.loss.depth_weight = DEPTH_WEIGHT_PER_M;
        refine.loss.silhouette_weight = SILHOUETTE_WEIGHT;
        refine.step_adaptation = Some(refine::StepAdaptation::default());
        for phase in &mut refine.phases {
            phase.lr_translation *= scale;
        }
        Self {
            stages: Stages::default(),
            icp: IcpOptions::default(),
            min_icp_inlier_fraction: 0.3,
            refine,
            icp_starts: IcpStarts { turn_deg: Some(20.0), translation_first: true },
            max_icp_fit_loss: Some(0.02),
            refine_occluders: false,
            refined_starts: REFINED_STARTS,
            confident_lead: Some(CONFIDENT_LEAD),
            race: RACE,
        }
        .with_refine_iterations(REFINE_ITERATIONS)
    }

    /// The refiner's schedule at `total` iterations, each phase its share of
    /// the reference's 175 (so that the count alone decides it, whatever it
    /// was before); the rest of the options as they are.
    pub fn with_refine_iterations(mut self, total: u32) -> Self {
        let reference = RefineOptions::default().with_total_iterations(total);
        for (phase, scaled) in self.refine.phases.iter_mut().zip(&reference.phases) {
            phase.iterations = scaled.iterations;
        }
        self
    }
}

impl Default for PipelineOptions {
    fn default() -> Self {
        Self::with_translation_lr_scale(TRANSLATION_LR_SCALE)
    }
}

/// The pipeline's answer for one target.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// Metres.
    pub cam_from_obj: Se3,
    /// The stages in order, the initial pose first.
    pub stages: Vec<StageRecord>,
    /// The refiner's full result, when it ran.
    pub refine: Option<RefineResult>,
    pub refine_seconds: Option<f64>,
    /// The [`Estimator::fit_score`] of `cam_from_obj`, with depth where the
    /// image has depth: the IoU of the model's silhouette with the mask,
    /// 0 to 1.
    pub fit: f64,
    /// With several starts ([`Init::Starts`], [`Init::Coarse`]), each one
    /// in the order given and how it fitted; empty with one start.
    pub starts: Vec<ScoredStart>,
}

/// One of several starts and how well it fitted the mask before the rest of
/// the stages: the one of best `fit` is the estimate's `Init` stage.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoredStart {
    pub init: Se3,
    /// After the align stage (`init` when the stages do not align).
    pub aligned: Se3,
    /// The silhouette-only [`Estimator::fit_score`] of `aligned`.
    pub fit: f64,
    /// How unlike the observed colours the model's are at `aligned`
    /// ([`colour_distance`]): what tells a view from its mirror twin,
    /// whose silhouettes fit alike.
    pub colour: f64,
    /// The [`Estimator::fit_score`] of where the refiner had taken it after
    /// [`Race::iterations`], when it was in the race.
    pub race_fit: Option<f64>,
    /// Where the stages after the alignment took it, when it was one of
    /// the refined starts and went on to the end (the estimate is the one
    /// of best `fit`).
    pub refined: Option<RefinedStart>,
}

/// A start on its way through the stages after the alignment.
struct Contender<'a> {
    /// Its records so far, the initial pose first.
    stages: Vec<StageRecord>,
    /// Where the last stage left it (metres).
    pose: Se3,
    /// The refiner's run from `pose`, where the refiner runs.
    run: Option<RefineRun<'a>>,
    /// Wall time spent on it so far.
    seconds: f64,
}

/// The answer of the stages after the alignment from one start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefinedStart {
    /// Metres.
    pub cam_from_obj: Se3,
    /// [`Estimate::fit`] of `cam_from_obj`.
    pub fit: f64,
    /// Wall time of those stages.
    pub seconds: f64,
}

impl ScoredStart {
    /// What the starts are ranked by (higher is better).
    pub fn rank(&self) -> f64 {
        self.fit - START_COLOUR_WEIGHT * self.colour
    }
}

/// Weight of [`ScoredStart::colour`] against the silhouette fit.
pub const START_COLOUR_WEIGHT: f64 = 0.1;

impl Estimate {
    /// A confidence for BOP's `score` column (higher is better): [`Self::fit`].
    /// On 338 real LM-O targets of the full pipeline (RGB only) it tells a
    /// pose within ADD(-S) < 0.1·d from one outside with an AUC of 0.84; the
    /// refined photometric loss, 1/(1 + loss), did so with 0.70.
    pub fn score(&self) -> f64 {
        self.fit
    }
}

/// The GPU context and the refiner's pipelines, made once and reused for
/// every target.
pub struct Estimator {
    ctx: GpuContext,
    refiner: Refiner,
    /// Renders the fit windows (≤ 160 px) and template views: small
    /// renders, for which lavapipe is faster with smaller tiles
    /// (`render::TileSize::for_small_renders`; the refiner keeps 16).
    window_renderer: render::Renderer,
    /// Where the fit windows render, kept so that its buffers are reused.
    window_frame: render::GpuFrame,
}

impl Estimator {
    pub fn new(ctx: GpuContext) -> Self {
        let refiner = Refiner::new(&ctx);
        let window_renderer = render::Renderer::with_tile_size(&ctx, render::TileSize::for_small_renders(&ctx));
        let window_frame = render::GpuFrame::new(&ctx);
        Self { ctx, refiner, window_renderer, window_frame }
    }

    pub fn ctx(&self) -> &GpuContext {
        &self.ctx
    }

    /// The context and the renderer of small windows, for stages that
    /// render outside the refiner (the template banks).
    pub fn gpu(&mut self) -> (&GpuContext, &mut render::Renderer) {
        (&self.ctx, &mut self.window_renderer)
    }

    /// Runs the stages of `options` on `image` from `init`. With several
    /// starts (the coarse stage's hypotheses, or [`Init::Starts`]) each is
    /// aligned (when the stages align) and ranked by its silhouette fit to
    /// the mask less a little of its colour distance ([`ScoredStart::rank`]);
    /// the other stages run from the [`PipelineOptions::refined_starts`]
    /// best ranked (from the best alone where it leads by
    /// [`PipelineOptions::confident_lead`]; where they race, those that
    /// fall behind early in the refiner leave,
    /// [`PipelineOptions::race`]), and the one whose answer fits
    /// best wins. No depth in the
    /// ranking, because a coarse start's depth is too far off for the depth
    /// to judge it.
    pub fn estimate(&mut self, model: &ObjectModel, image: &TargetImage, init: Init, options: &PipelineOptions) -> Result<Estimate> {
        check_image(image)?;
        let starts = match init {
            Init::Pose(pose) => vec![pose],
            Init::Starts(starts) => starts,
            Init::Coarse(sources) => sources.starts(self, model, image)?,
        };
        self.estimate_from_starts(model, image, &starts, options)
    }

    fn estimate_from_starts(&mut self, model: &ObjectModel, image: &TargetImage, starts: &[Se3], options: &PipelineOptions) -> Result<Estimate> {
        if starts.is_empty() {
            return Err(PipelineError::Invalid("no initial pose".into()));
        }
        if starts.iter().any(|init| !init.matrix().iter().all(|v| v.is_finite())) {
            return Err(PipelineError::Invalid("the initial pose has a non-finite entry".into()));
        }
        let window = FitWindow::around_mask(image)?;
        let init_record = |init: Se3| StageRecord { stage: Stage::Init, cam_from_obj: init, loss: None, iterations: 0, seconds: None, note: None };
        let mut started: Vec<(Vec<StageRecord>, Option<RenderOutput>)> = if options.stages.align {
            let aligned = self.align_starts(model, image, starts, Stage::Align)?;
            starts.iter().zip(aligned).map(|(&init, (record, render))| (vec![init_record(init), record], render)).collect()
        } else {
            starts.iter().map(|&init| (vec![init_record(init)], None)).collect()
        };
        let mut scored = Vec::new();
        if starts.len() > 1 {
            let unrendered: Vec<usize> = (0..started.len()).filter(|&k| started[k].1.is_none()).collect();
            let poses: Vec<Se3> = unrendered.iter().map(|&k| started[k].0.last().expect("init is there").cam_from_obj).collect();
            if !poses.is_empty() {
                for (k, rendered) in unrendered.into_iter().zip(self.render_windows(model, &window, &poses)?) {
                    started[k].1 = Some(rendered);
                }
            }
            for (&init, (stages, rendered)) in starts.iter().zip(&started) {
                let rendered = rendered.as_ref().expect("every start rendered");
                let aligned = stages.last().expect("init is there").cam_from_obj;
                scored.push(ScoredStart {
                    init,
                    aligned,
                    fit: window.overlap(rendered, false),
                    colour: window.colour_distance(rendered),
                    race_fit: None,
                    refined: None,
                });
            }
        }
        // The best ranked first (the first of equals first).
        let mut order: Vec<usize> = (0..started.len()).collect();
        order.sort_by(|&a, &b| scored.get(b).map(ScoredStart::rank).partial_cmp(&scored.get(a).map(ScoredStart::rank)).unwrap_or(std::cmp::Ordering::Equal));
        // Without a stage after the alignment there is nothing new to judge
        // them by: the rank decides.
        let stages_after = options.stages.icp || options.stages.refines() || options.stages.realign;
        let wanted = if stages_after { order.len().min(options.refined_starts.max(1)) } else { 1 };
        // NaN (no ranking) is no lead.
        let lead = match order[..] {
            [first, second, ..] if !scored.is_empty() => scored[first].rank() - scored[second].rank(),
            _ => f64::NAN,
        };
        let confident = wanted > 1 && options.confident_lead.is_some_and(|min| lead >= min);
        let candidates = if confident { 1 } else { wanted };
        let observed = ObservedFrame { rgb: image.rgb, depth: image.depth_m, mask: image.mask, occluders: image.occluders, camera: image.camera };
        let refine_options = options.stages.refines().then(|| RefineOptions {
            stages: options.stages.refine,
            occluders_unknown: options.refine_occluders,
            ..options.refine.clone()
        });
        let mut contenders = Vec::new();
        for &k in &order[..candidates] {
            contenders.push((k, self.contend(model, image, &observed, std::mem::take(&mut started[k].0), refine_options.as_ref(), options)?));
        }
        // A race as long as the refiner's schedule would only drop finished runs.
        let schedule = refine_options.as_ref().map_or(0, |o| o.plan().iter().map(|p| p.phase.iterations).sum::<u32>());
        let race = options.race.filter(|race| contenders.len() > 1 && race.iterations < schedule);
        if let Some(Race { iterations, margin }) = race {
            let mut poses = Vec::new();
            for (_, contender) in &mut contenders {
                let started = Instant::now();
                let run = contender.run.as_mut().expect("the refiner runs");
                self.refiner.advance(&self.ctx, run, iterations)?;
                poses.push(run.cam_from_obj());
                contender.seconds += started.elapsed().as_secs_f64();
            }
            let fits = self.fit_scores(model, &window, &poses, true)?;
            for ((k, _), &fit) in contenders.iter().zip(&fits) {
                if let Some(start) = scored.get_mut(*k) {
                    start.race_fit = Some(fit);
                }
            }
            let leader = fits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            contenders = contenders.into_iter().zip(fits).filter(|(_, fit)| *fit >= leader - margin).map(|(c, _)| c).collect();
        }
        let finalists = contenders.len();
        let mut best: Option<Estimate> = None;
        for (k, mut contender) in contenders {
            if !scored.is_empty() {
                contender.stages[0].note = Some(match (confident, race) {
                    (true, _) => format!("start {} of {}: the best fit, {lead:.3} ahead of the next (refined alone)", k + 1, scored.len()),
                    _ if candidates == 1 => format!("start {} of {}: the best fit", k + 1, scored.len()),
                    (false, Some(Race { iterations, margin })) => format!(
                        "start {} of {}: the best final fit of the {finalists} of the {candidates} best ranked within {margin} of the best fit after {iterations} refiner iterations",
                        k + 1,
                        scored.len(),
                    ),
                    (false, None) => format!("start {} of {}: the best final fit of the {candidates} best ranked", k + 1, scored.len()),
                });
            }
            let finish_started = Instant::now();
            let seconds_before = contender.seconds;
            let estimate = self.finish(model, image, &window, contender, options)?;
            if let Some(start) = scored.get_mut(k).filter(|_| stages_after) {
                let seconds = seconds_before + finish_started.elapsed().as_secs_f64();
                start.refined = Some(RefinedStart { cam_from_obj: estimate.cam_from_obj, fit: estimate.fit, seconds });
            }
            if best.as_ref().is_none_or(|b| estimate.fit > b.fit) {
                best = Some(estimate);
            }
        }
        let mut estimate = best.expect("at least one start");
        estimate.starts = scored;
        Ok(estimate)
    }

    /// ICP from the last pose of `stages` (where it runs), and the
    /// refiner's run set up from its answer (where the refiner runs).
    fn contend<'a>(
        &mut self,
        model: &'a ObjectModel,
        image: &TargetImage,
        observed: &ObservedFrame,
        mut stages: Vec<StageRecord>,
        refine_options: Option<&'a RefineOptions>,
        options: &PipelineOptions,
    ) -> Result<Contender<'a>> {
        let started = Instant::now();
        let mut pose = stages.last().expect("init is there").cam_from_obj;
        if options.stages.icp {
            let record = self.icp_stage(model, image, pose, options)?;
            pose = record.cam_from_obj;
            stages.push(record);
        }
        let run = match refine_options {
            Some(refine_options) => Some(self.refiner.start(&self.ctx, observed, &model.gpu, &model.host, pose, refine_options)?),
            None => None,
        };
        Ok(Contender { stages, pose, run, seconds: started.elapsed().as_secs_f64() })
    }

    /// The rest of the refiner's run (where it runs) and the realignment,
    /// and the fit of their answer.
    fn finish(&mut self, model: &ObjectModel, image: &TargetImage, window: &FitWindow, contender: Contender, options: &PipelineOptions) -> Result<Estimate> {
        let Contender { mut stages, mut pose, run, .. } = contender;
        let (mut refine, mut refine_seconds) = (None, None);
        if let Some(run) = run {
            let result = self.refiner.finish(&self.ctx, run)?;
            stages.extend(refine_stage_records(&result));
            pose = result.cam_from_obj;
            refine_seconds = Some(result.elapsed.as_secs_f64());
            refine = Some(result);
        }
        if options.stages.realign {
            let record = self.align_stage(model, image, pose, Stage::Realign)?;
            pose = record.cam_from_obj;
            stages.push(record);
        }
        // The realignment scored its result with the same fit already.
        let fit = match stages.last() {
            Some(StageRecord { stage: Stage::Realign, loss: Some(loss), .. }) => 1.0 - loss,
            _ => self.fit_score(model, window, &pose, true)?,
        };
        Ok(Estimate { cam_from_obj: pose, stages, refine, refine_seconds, fit, starts: Vec::new() })
    }

    /// The start with its translation scaled along its ray until the model's
    /// silhouette covers as many pixels as the mask, then shifted until the
    /// silhouette's centroid is the mask's, a few times over: the update is
    /// exact only for an unhidden silhouette, and converges to where the
    /// visible one matches. PnP on a 64² NOCS crop gets the direction to
    /// the object right and its depth only to ±10 %; the silhouette's size
    /// pins the depth. Pixels of `image.occluders` are not counted, as an
    /// occluded mask is smaller; occluders the image does not name still
    /// push the object back. Kept only if the silhouette overlaps the mask
    /// better than the start's; as `Stage::Realign` (after the refiner),
    /// only if the [`Estimator::fit_score`] with depth does, and the depth
    /// moves by at most [`REALIGN_MAX_DEPTH_CHANGE`].
    fn align_stage(&mut self, model: &ObjectModel, image: &TargetImage, init: Se3, stage: Stage) -> Result<StageRecord> {
        Ok(self.align_starts(model, image, &[init], stage)?.remove(0).0)
    }

    /// [`Self::align_stage`] of each of `inits` (one record per start, in
    /// their order), and the fit window's render at the pose it ends with
    /// where it made one: ranking the coarse hypotheses needs that render,
    /// which would otherwise be drawn twice. The starts step together, so
    /// that each step renders all of them in one batch
    /// ([`render::Renderer::render_views_into`]); each start's `seconds` is
    /// its share of the batch's time.
    fn align_starts(&mut self, model: &ObjectModel, image: &TargetImage, inits: &[Se3], stage: Stage) -> Result<Vec<(StageRecord, Option<RenderOutput>)>> {
        let started = Instant::now();
        let window = FitWindow::around_mask(image)?;
        // Before ICP the depth of a coarse start is off by more than the fit
        // score's tolerance everywhere, so only the silhouette can judge.
        let with_depth = stage == Stage::Realign;
        struct Start {
            record: StageRecord,
            pose: Se3,
            before: Option<f64>,
            at_init: Option<RenderOutput>,
            /// Some once the start is finished.
            result: Option<Option<RenderOutput>>,
        }
        let mut starts: Vec<Start> = inits
            .iter()
            .map(|&init| Start {
                record: StageRecord { stage, cam_from_obj: init, loss: None, iterations: 0, seconds: None, note: None },
                pose: init,
                before: None,
                at_init: None,
                result: None,
            })
            .collect();
        for _ in 0..ALIGN_STEPS {
            let mut active: Vec<&mut Start> = starts.iter_mut().filter(|s| s.result.is_none()).collect();
            if active.is_empty() {
                break;
            }
            let poses: Vec<Se3> = active.iter().map(|s| s.pose).collect();
            for (start, rendered) in active.iter_mut().zip(self.render_windows(model, &window, &poses)?) {
                start.before.get_or_insert_with(|| window.overlap(&rendered, with_depth));
                // The silhouette as the fit score and the masks draw it: alpha ≥ 0.5,
                // where no other object may hide it.
                let [Some((mask_area, mask_centroid)), Some((area, centroid))] = window.areas_and_centroids(&rendered) else {
                    start.record.note = Some("skipped: the model is not seen around the mask".into());
                    start.result = Some(None);
                    continue;
                };
                // Along the ray the silhouette scales and its centroid stays put.
                let mut t = start.pose.translation * (area / mask_area).sqrt();
                let intrinsics = &image.camera.intrinsics;
                t.x += (mask_centroid[0] - centroid[0]) * t.z / intrinsics.fx;
                t.y += (mask_centroid[1] - centroid[1]) * t.z / intrinsics.fy;
                start.pose = Se3::new(start.pose.rotation, t);
                start.record.iterations += 1;
                start.at_init.get_or_insert(rendered);
            }
        }
        for start in starts.iter_mut().filter(|s| s.result.is_none()) {
            let before = start.before.expect("the loop ran");
            let depth_change = start.pose.translation.z / start.record.cam_from_obj.translation.z - 1.0;
            if stage == Stage::Realign && depth_change.abs() > REALIGN_MAX_DEPTH_CHANGE {
                start.record.loss = Some(1.0 - before);
                start.record.note = Some(format!(
                    "rejected: moves the depth by {:+.0} % (more than {:.0} %)",
                    100.0 * depth_change,
                    100.0 * REALIGN_MAX_DEPTH_CHANGE
                ));
                start.result = Some(start.at_init.take());
            }
        }
        let mut last: Vec<&mut Start> = starts.iter_mut().filter(|s| s.result.is_none()).collect();
        let poses: Vec<Se3> = last.iter().map(|s| s.pose).collect();
        if !poses.is_empty() {
            for (start, rendered) in last.iter_mut().zip(self.render_windows(model, &window, &poses)?) {
                let (before, after) = (start.before.expect("the loop ran"), window.overlap(&rendered, with_depth));
                start.record.loss = Some(1.0 - after.max(before));
                start.result = Some(if after > before {
                    start.record.cam_from_obj = start.pose;
                    Some(rendered)
                } else {
                    start.record.note = Some(format!("rejected: fit {after:.3} ≤ {before:.3} at the start"));
                    start.at_init.take()
                });
            }
        }
        let share = started.elapsed().as_secs_f64() / inits.len() as f64;
        Ok(starts
            .into_iter()
            .map(|mut s| {
                s.record.seconds = Some(share);
                (s.record, s.result.expect("every start finished"))
            })
            .collect())
    }

    /// How well the model at `cam_from_obj` explains the mask (and the depth
    /// if `with_depth`) over `window` ([`FitWindow::overlap`]).
    pub(crate) fn fit_score(&mut self, model: &ObjectModel, window: &FitWindow, cam_from_obj: &Se3, with_depth: bool) -> Result<f64> {
        Ok(self.fit_scores(model, window, std::slice::from_ref(cam_from_obj), with_depth)?[0])
    }

    /// [`Self::fit_score`] of each of `poses`, rendered in one batch.
    pub(crate) fn fit_scores(&mut self, model: &ObjectModel, window: &FitWindow, poses: &[Se3], with_depth: bool) -> Result<Vec<f64>> {
        Ok(self.render_windows(model, window, poses)?.iter().map(|rendered| window.overlap(rendered, with_depth)).collect())
    }

    /// The fit window's render at each of `poses`, in one batch.
    fn render_windows(&mut self, model: &ObjectModel, window: &FitWindow, poses: &[Se3]) -> Result<Vec<RenderOutput>> {
        let frame = &mut self.window_frame;
        self.window_renderer.render_views_into(&self.ctx, frame, &model.gpu, poses, &window.camera, &window.render_settings())?;
        Ok(frame.read_views(&self.ctx)?)
    }
}

/// Updates of [`Estimator::align_stage`]; each costs one render of the fit window.
const ALIGN_STEPS: usize = 4;

/// The largest change of depth (as a fraction of the start's) that
/// `Stage::Realign` may make. After the refiner has fitted the silhouette,
/// realignments of real LM-O targets move the depth by at most 20 %; a
/// larger move is a mask too small to pin the depth, such as a few columns
/// of an object that is almost out of the frame, which a small model far
/// away fits as well as the right one near by (an eggbox 1.6 % visible at
/// the image's edge went from 1.2 m to 3.3 m, the truth being at 1.0 m).
const REALIGN_MAX_DEPTH_CHANGE: f64 = 0.25;

/// One record per run of consecutive iterations of one refiner stage; the
/// pose after a stage is where the next one started, and the refined pose
/// after the last.
fn refine_stage_records(result: &RefineResult) -> Vec<StageRecord> {
    let mut records: Vec<StageRecord> = Vec::new();
    for it in &result.history {
        match records.last_mut() {
            Some(last) if last.stage == Stage::from(it.stage) => {
                last.iterations += 1;
                last.loss = Some(last.loss.map_or(it.loss, |l| l.min(it.loss)));
                last.seconds = Some(last.seconds.unwrap_or(0.0) + it.seconds);
            }
            _ => {
                if let Some(last) = records.last_mut() {
                    last.cam_from_obj = it.cam_from_obj;
                }
                records.push(StageRecord {
                    stage: it.stage.into(),
                    cam_from_obj: it.cam_from_obj,
                    loss: Some(it.loss),
                    iterations: 1,
                    seconds: Some(it.seconds),
                    note: None,
                });
            }
        }
    }
    if let Some(last) = records.last_mut() {
        last.cam_from_obj = result.cam_from_obj;
    }
    records
}

fn check_image(image: &TargetImage) -> Result<()> {
    let (w, h) = (image.camera.width, image.camera.height);
    let expected = w as usize * h as usize;
    let check = |what: &str, len: usize| {
        if len == expected {
            Ok(())
        } else {
            Err(PipelineError::Invalid(format!("{what} has {len} pixels, the {w}x{h} camera needs {expected}")))
        }
    };
    check("rgb", image.rgb.len())?;
    check("mask", image.mask.len())?;
    if let Some(depth) = image.depth_m {
        check("depth", depth.len())?;
    }
    if let Some(occluders) = image.occluders {
        check("occluders", occluders.len())?;
    }
    if !image.mask.iter().any(|&m| m) {
        return Err(PipelineError::NoMask("the object mask is empty".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use lie::{Intrinsics, So3, Vector3};
    use splat::{GaussianModel, InitOptions, RenderSettings};

    /// A 10 cm square plate of opaque discs facing the camera 0.5 m away,
    /// and what the renderer draws of it there.
    fn plate_scene(estimator: &mut Estimator) -> (ObjectModel, Camera, Se3, splat::RenderOutput) {
        let positions: Vec<[f32; 3]> =
            (0..40).flat_map(|i| (0..40).map(move |j| [i as f32 * 0.0025 - 0.05, j as f32 * 0.0025 - 0.05, 0.0])).collect();
        let normals = vec![[0.0, 0.0, 1.0]; positions.len()];
        let init = InitOptions { opacity_logit: 3.0, sh_degree: 0, ..InitOptions::default() };
        let host = GaussianModel::from_points(&positions, None, Some(&normals), &init).unwrap();
        let model = ObjectModel {
            obj_id: 1,
            path: "plate".into(),
            gpu: render::GpuModel::upload(&estimator.ctx, &host).unwrap(),
            raycaster: icp::GaussianRaycaster::new(&host, icp::HitRule::default()).unwrap(),
            host,
        };
        let camera = Camera::new(Intrinsics::new(240.0, 240.0, 63.5, 47.5).unwrap(), 128, 96);
        let pose = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, 0.5));
        let frame = estimator.refiner.renderer().render(&estimator.ctx, &model.gpu, &pose, &camera, &RenderSettings::default()).unwrap();
        let images = frame.read(&estimator.ctx).unwrap();
        (model, camera, pose, images)
    }

    #[test]
    fn the_fit_score_is_one_in_place_and_drops_when_the_model_moves() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let depth: Vec<f32> = images.alpha.iter().zip(&images.depth).map(|(&a, &d)| if a >= 0.5 { d / a } else { 0.0 }).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        for depth_m in [None, Some(depth.as_slice())] {
            let image = TargetImage { rgb: &rgb, depth_m, mask: &mask, occluders: None, camera };
            let window = FitWindow::around_mask(&image).unwrap();
            let in_place = estimator.fit_score(&model, &window, &pose, true).unwrap();
            assert!(in_place > 0.999, "{in_place}");
            // A quarter of the plate's width to the side: IoU (3/4)/(5/4) = 0.6.
            let moved = Se3::new(pose.rotation, pose.translation + Vector3::new(0.025, 0.0, 0.0));
            let off = estimator.fit_score(&model, &window, &moved, true).unwrap();
            assert!((off - 0.6).abs() < 0.05, "{off}");
            // 2 cm farther: the silhouette shrinks by 4 %, but no depth agrees.
            let back = Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, 0.0, 0.02));
            let behind = estimator.fit_score(&model, &window, &back, true).unwrap();
            match depth_m {
                None => assert!(behind > 0.85, "{behind}"),
                Some(_) => assert!(behind < 0.05, "{behind}"),
            }
        }
    }

    /// A mask 250 px across is scored in blocks (its window's longer side at
    /// most 160 render pixels): the fits, areas and centroids agree with
    /// those at frame resolution.
    #[test]
    fn a_large_mask_is_scored_in_blocks_as_at_frame_resolution() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, _, pose, _) = plate_scene(&mut estimator);
        // Turned, so that its edges do not run along the blocks' rows and columns.
        let pose = Se3::new(So3::exp(&Vector3::new(0.3, 0.2, 0.35)), pose.translation);
        let camera = Camera::new(Intrinsics::new(1200.0, 1200.0, 255.5, 191.5).unwrap(), 512, 384);
        let native = |estimator: &mut Estimator, at: &Se3| render_alpha(estimator, &model, at, &camera);
        let mask: Vec<bool> = native(&mut estimator, &pose).iter().map(|&a| a >= 0.5).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        let window = FitWindow::around_mask(&image).unwrap();
        assert!(window.camera.width.max(window.camera.height) <= 160, "{:?}", window.camera);
        for moved in [pose, Se3::new(pose.rotation, pose.translation + Vector3::new(0.02, 0.0, 0.0)), Se3::new(pose.rotation, pose.translation * 1.05)] {
            let ours: Vec<bool> = native(&mut estimator, &moved).iter().map(|&a| a >= 0.5).collect();
            let both = ours.iter().zip(&mask).filter(|(&a, &b)| a && b).count();
            let exact = both as f64 / ours.iter().zip(&mask).filter(|(&a, &b)| a || b).count() as f64;
            let blocks = estimator.fit_score(&model, &window, &moved, false).unwrap();
            assert!((blocks - exact).abs() < 0.01, "{blocks} vs {exact} at frame resolution");
        }
        let rendered = estimator.render_windows(&model, &window, &[pose]).unwrap().remove(0);
        let [Some((mask_area, mask_centre)), Some((area, centre))] = window.areas_and_centroids(&rendered) else { panic!("empty") };
        let exact_area = mask.iter().filter(|&&m| m).count() as f64;
        assert!((mask_area / exact_area - 1.0).abs() < 0.01 && (area / exact_area - 1.0).abs() < 0.01, "{mask_area} {area} vs {exact_area}");
        let sum = mask.iter().enumerate().filter(|(_, &m)| m).fold([0.0, 0.0], |[u, v], (i, _)| [u + (i % 512) as f64, v + (i / 512) as f64]);
        let exact_centre = sum.map(|c| c / exact_area);
        for (c, exact) in mask_centre.iter().chain(&centre).zip(exact_centre.iter().cycle()) {
            assert!((c - exact).abs() < 0.5, "{mask_centre:?} {centre:?} vs {exact_centre:?}");
        }
    }

    /// A start 8 % too far and 6 mm to the side (PnP's typical depth error
    /// on a Pose-Unet crop): the alignment brings it back to the mask.
    #[test]
    fn the_alignment_fits_depth_and_centre_to_the_mask() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        for start in [Vector3::new(0.006, 0.0, 0.54), Vector3::new(-0.004, 0.005, 0.47)] {
            let start = Se3::new(pose.rotation, start);
            let record = estimator.align_stage(&model, &image, start, Stage::Align).unwrap();
            assert_eq!((record.stage, record.note.as_deref()), (Stage::Align, None));
            let error_mm = 1e3 * (record.cam_from_obj.translation - pose.translation).norm();
            let before_mm = 1e3 * (start.translation - pose.translation).norm();
            assert!(error_mm < 0.1 * before_mm, "{before_mm:.1} mm -> {error_mm:.1} mm");
            assert_eq!(record.cam_from_obj.rotation, pose.rotation, "the rotation is not the alignment's to change");
        }
        // In place already: no better overlap to be had, the start stays.
        let record = estimator.align_stage(&model, &image, pose, Stage::Align).unwrap();
        assert!(1e3 * (record.cam_from_obj.translation - pose.translation).norm() < 0.5, "{:?}", record);
    }

    /// Starts aligned together (one batch of renders per step) end as each
    /// does alone, to the bit: their records, notes and renders, with a start
    /// that is skipped (nothing of it in the window) and one already in place
    /// among them.
    #[test]
    fn starts_aligned_together_end_as_each_alone() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        let at = |t: Vector3<f64>| Se3::new(pose.rotation, t);
        let starts = [at(Vector3::new(0.006, 0.0, 0.54)), at(Vector3::new(0.0, 0.0, -0.5)), pose, at(Vector3::new(-0.004, 0.005, 0.47))];
        let together = estimator.align_starts(&model, &image, &starts, Stage::Align).unwrap();
        assert_eq!(together.len(), starts.len());
        assert!(together[1].0.note.as_deref().is_some_and(|n| n.starts_with("skipped")) && together[1].1.is_none(), "{:?}", together[1].0);
        for (k, (record, rendered)) in together.into_iter().enumerate() {
            let (alone, alone_rendered) = estimator.align_starts(&model, &image, &starts[k..=k], Stage::Align).unwrap().remove(0);
            let timeless = |r: StageRecord| StageRecord { seconds: None, ..r };
            assert_eq!(timeless(record), timeless(alone), "start {k}");
            assert_eq!(rendered.map(|r| r.alpha), alone_rendered.map(|r| r.alpha), "start {k}: the render it ends with");
        }
    }

    #[test]
    fn the_alignment_does_not_count_what_other_objects_hide() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        // Another object in front covers the plate's right half: the mask is
        // its left half only.
        let width = camera.width as usize;
        let occluders: Vec<bool> = (0..images.alpha.len()).map(|p| p % width >= 64).collect();
        let mask: Vec<bool> = images.alpha.iter().zip(&occluders).map(|(&a, &o)| a >= 0.5 && !o).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let start = Se3::new(pose.rotation, Vector3::new(0.003, -0.002, 0.53));
        let before_mm = 1e3 * (start.translation - pose.translation).norm();
        let mut error_mm = |occluders: Option<&[bool]>| {
            let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders, camera };
            let record = estimator.align_stage(&model, &image, start, Stage::Align).unwrap();
            1e3 * (record.cam_from_obj.translation - pose.translation).norm()
        };
        let told = error_mm(Some(&occluders));
        let blind = error_mm(None);
        assert!(told < 0.2 * before_mm, "told of the occluder: {before_mm:.1} mm -> {told:.1} mm");
        // Blind to it, the half mask reads as a plate ~1.4 times as far: at
        // best the IoU check refuses that, and the start stays as wrong.
        assert!(blind > 0.9 * before_mm, "blind to the occluder: {before_mm:.1} mm -> {blind:.1} mm");
    }

    #[test]
    fn the_realignment_is_judged_by_the_depth_where_there_is_depth() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, _) = plate_scene(&mut estimator);
        // The mask says the plate is 6 cm farther than the depth does.
        let far = Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, 0.0, 0.06));
        let mask: Vec<bool> = render_alpha(&mut estimator, &model, &far, &camera).iter().map(|&a| a >= 0.5).collect();
        let near_alpha = render_alpha(&mut estimator, &model, &pose, &camera);
        let depth: Vec<f32> = near_alpha.iter().map(|&a| if a >= 0.5 { pose.translation.z as f32 } else { 0.0 }).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: Some(&depth), mask: &mask, occluders: None, camera };
        let moved_mm = |record: &StageRecord| 1e3 * (record.cam_from_obj.translation - pose.translation).norm();
        // Before ICP only the silhouette judges: the plate goes where the mask is.
        let align = estimator.align_stage(&model, &image, pose, Stage::Align).unwrap();
        assert!((moved_mm(&align) - 60.0).abs() < 6.0, "{align:?}");
        // After the refiner the depth judges too, and it disagrees.
        let realign = estimator.align_stage(&model, &image, pose, Stage::Realign).unwrap();
        assert_eq!(moved_mm(&realign), 0.0, "{realign:?}");
        assert!(realign.note.as_deref().is_some_and(|n| n.starts_with("rejected")), "{realign:?}");
    }

    #[test]
    fn the_realignment_does_not_move_the_depth_by_more_than_a_quarter() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, _) = plate_scene(&mut estimator);
        let rgb = vec![[0.0; 3]; (camera.width * camera.height) as usize];
        // RGB only: the mask alone says where the plate is, 10 % or 40 % farther;
        // the silhouette's size takes it 9 % or 38 % back.
        for (farther, accepted) in [(0.05, true), (0.2, false)] {
            let truth = Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, 0.0, farther));
            let mask: Vec<bool> = render_alpha(&mut estimator, &model, &truth, &camera).iter().map(|&a| a >= 0.5).collect();
            let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
            let moved_mm = |record: &StageRecord| 1e3 * (record.cam_from_obj.translation - pose.translation).norm();
            let align = estimator.align_stage(&model, &image, pose, Stage::Align).unwrap();
            assert!((moved_mm(&align) - 1e3 * farther).abs() < 0.2e3 * farther, "{align:?}");
            let realign = estimator.align_stage(&model, &image, pose, Stage::Realign).unwrap();
            if accepted {
                assert_eq!(realign.cam_from_obj, align.cam_from_obj, "{realign:?}");
            } else {
                assert_eq!(moved_mm(&realign), 0.0, "{realign:?}");
                assert!(realign.note.as_deref().is_some_and(|n| n.starts_with("rejected: moves the depth by +3")), "{realign:?}");
            }
        }
    }

    #[test]
    fn the_score_is_the_fit_of_the_answer() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        let window = FitWindow::around_mask(&image).unwrap();
        let none = PipelineOptions { stages: Stages::none(), ..PipelineOptions::default() };
        let realign_only = PipelineOptions { stages: Stages { realign: true, ..Stages::none() }, ..PipelineOptions::default() };
        // In place, and a quarter of the plate's width to the side.
        for start in [pose, Se3::new(pose.rotation, pose.translation + Vector3::new(0.025, 0.0, 0.0))] {
            let plain = estimator.estimate(&model, &image, Init::Pose(start), &none).unwrap();
            assert_eq!(plain.score(), estimator.fit_score(&model, &window, &start, true).unwrap());
            // Realigned, the score is its answer's fit, which it computed itself.
            let realigned = estimator.estimate(&model, &image, Init::Pose(start), &realign_only).unwrap();
            let fit = estimator.fit_score(&model, &window, &realigned.cam_from_obj, true).unwrap();
            assert!((realigned.score() - fit).abs() < 1e-12, "{} vs {fit}", realigned.score());
        }
        let in_place = estimator.estimate(&model, &image, Init::Pose(pose), &none).unwrap().score();
        let aside = estimator.estimate(&model, &image, Init::Pose(Se3::new(pose.rotation, pose.translation + Vector3::new(0.025, 0.0, 0.0))), &none).unwrap().score();
        assert!(in_place > 0.999 && (aside - 0.6).abs() < 0.05, "{in_place} {aside}");
    }

    #[test]
    fn of_two_starts_whose_silhouettes_fit_alike_the_colours_pick_the_right_one() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        // A square plate, red on its left half and blue on its right: turned
        // by 180° about its vertical axis it has the same silhouette, mirrored colours.
        let positions: Vec<[f32; 3]> =
            (0..40).flat_map(|i| (0..40).map(move |j| [(i as f32 - 19.5) * 0.0025, (j as f32 - 19.5) * 0.0025, 0.0])).collect();
        let colours: Vec<[f32; 3]> = positions.iter().map(|p| if p[0] < 0.0 { [0.8, 0.1, 0.1] } else { [0.1, 0.2, 0.8] }).collect();
        let normals = vec![[0.0, 0.0, 1.0]; positions.len()];
        let init = InitOptions { opacity_logit: 3.0, sh_degree: 0, ..InitOptions::default() };
        let host = GaussianModel::from_points(&positions, Some(&colours), Some(&normals), &init).unwrap();
        let model = ObjectModel::from_host(&estimator.ctx, 1, "plate".into(), host).unwrap();
        let camera = Camera::new(Intrinsics::new(240.0, 240.0, 63.5, 47.5).unwrap(), 128, 96);
        let pose = Se3::new(So3::exp(&Vector3::new(0.0, 0.0, 0.3)), Vector3::new(0.0, 0.0, 0.5));
        let seen = render_output(&mut estimator, &model, &pose, &camera);
        let mask: Vec<bool> = seen.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb: Vec<[f32; 3]> = seen.rgb.iter().zip(&seen.alpha).map(|(c, &a)| c.map(|v| 0.7 * v / a.max(1e-3) + 0.05)).collect();
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        let options = PipelineOptions { stages: Stages::none(), ..PipelineOptions::default() };
        let flipped = Se3::new(pose.rotation * So3::exp(&Vector3::new(0.0, std::f64::consts::PI, 0.0)), pose.translation);
        let estimate = estimator.estimate(&model, &image, Init::Starts(vec![flipped, pose]), &options).unwrap();
        let (twin, right) = (&estimate.starts[0], &estimate.starts[1]);
        assert!((twin.fit - right.fit).abs() < 0.02, "the silhouettes should fit alike: {} {}", twin.fit, right.fit);
        assert!(right.colour < 0.1 && twin.colour > 0.8, "colour distances {} (right) {} (mirrored)", right.colour, twin.colour);
        assert_eq!(estimate.cam_from_obj, pose);
    }

    #[test]
    fn of_several_starts_the_best_fitting_one_goes_on() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        let options = PipelineOptions { stages: Stages { align: true, ..Stages::none() }, ..PipelineOptions::default() };
        // Turned about the vertical axis: at 70° the plate is seen nearly edge-on,
        // which no shift or depth makes fit; at 5° it is nearly right. Both a
        // centimetre off, for the alignment to fix.
        let turned = |deg: f64| {
            let rotation = So3::exp(&Vector3::new(0.0, deg.to_radians(), 0.0)) * pose.rotation;
            Se3::new(rotation, pose.translation + Vector3::new(0.01, 0.0, 0.0))
        };
        let starts = [turned(70.0), turned(5.0), turned(-60.0)];
        let estimate = estimator.estimate(&model, &image, Init::Starts(starts.to_vec()), &options).unwrap();
        assert_eq!(estimate.stages[0].cam_from_obj, starts[1], "{:?}", estimate.stages[0]);
        assert_eq!(estimate.stages[0].note.as_deref(), Some("start 2 of 3: the best fit"));
        let fits: Vec<f64> = estimate.starts.iter().map(|s| s.fit).collect();
        assert!(fits[1] > 0.95 && fits[0] < 0.6 && fits[2] < 0.7, "{fits:?}");
        // Each fit is that of its aligned pose (the alignment's last render, reused).
        let window = FitWindow::around_mask(&image).unwrap();
        for start in &estimate.starts {
            assert_eq!(start.fit, estimator.fit_score(&model, &window, &start.aligned, false).unwrap());
        }
        // The chosen start went on from its alignment, which fixed the shift.
        assert_eq!(estimate.cam_from_obj, estimate.starts[1].aligned);
        assert!((estimate.cam_from_obj.translation - pose.translation).norm() < 2e-3, "{:?}", estimate.cam_from_obj);
        // One start is `estimate`, with nothing to choose; none is an error.
        let single = estimator.estimate(&model, &image, Init::Starts(starts[..1].to_vec()), &options).unwrap();
        assert!(single.starts.is_empty() && single.stages[0].note.is_none());
        assert_eq!(single.cam_from_obj, estimator.estimate(&model, &image, Init::Pose(starts[0]), &options).unwrap().cam_from_obj);
        assert!(matches!(estimator.estimate(&model, &image, Init::Starts(Vec::new()), &options), Err(PipelineError::Invalid(_))));
    }

    #[test]
    fn with_several_refined_starts_the_best_final_fit_wins() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let rgb = vec![[0.0; 3]; mask.len()];
        let image = TargetImage { rgb: &rgb, depth_m: None, mask: &mask, occluders: None, camera };
        // No alignment before the ranking, a realignment after it: the
        // nearly right start a centimetre and a half aside ranks below one
        // turned 35° in place, and only its realignment shows it is the better.
        let aside = Se3::new(So3::exp(&Vector3::new(0.0, 3f64.to_radians(), 0.0)), pose.translation + Vector3::new(0.015, 0.0, 0.0));
        let turned = Se3::new(So3::exp(&Vector3::new(0.0, 35f64.to_radians(), 0.0)), pose.translation);
        let starts = vec![aside, turned];
        let options = |refined_starts| PipelineOptions {
            stages: Stages { realign: true, ..Stages::none() },
            refined_starts,
            confident_lead: None,
            ..PipelineOptions::default()
        };
        let one = estimator.estimate(&model, &image, Init::Starts(starts.clone()), &options(1)).unwrap();
        assert!(one.starts[1].rank() > one.starts[0].rank(), "the turned start must rank first: {:?}", one.starts);
        assert_eq!(one.stages[0].cam_from_obj, turned);
        assert_eq!(one.stages[0].note.as_deref(), Some("start 2 of 2: the best fit"));
        let two = estimator.estimate(&model, &image, Init::Starts(starts.clone()), &options(2)).unwrap();
        assert_eq!(two.stages[0].cam_from_obj, aside, "{:?}", two.stages[0]);
        assert_eq!(two.stages[0].note.as_deref(), Some("start 1 of 2: the best final fit of the 2 best ranked"));
        assert!(two.fit > one.fit + 0.05 && two.fit > 0.95, "final fits {} (two refined) {} (one)", two.fit, one.fit);
        let unrefined = |starts: &[ScoredStart]| starts.iter().map(|s| ScoredStart { refined: None, ..s.clone() }).collect::<Vec<_>>();
        assert_eq!(unrefined(&two.starts), unrefined(&one.starts), "the ranking is the same");
        // Each refined start records its answer; the estimate is the best fit of them.
        let refined: Vec<RefinedStart> = two.starts.iter().filter_map(|s| s.refined).collect();
        assert_eq!((refined.len(), one.starts.iter().filter(|s| s.refined.is_some()).count()), (2, 1));
        assert_eq!(two.starts[0].refined.map(|r| (r.cam_from_obj, r.fit)), Some((two.cam_from_obj, two.fit)));
        assert!(refined.iter().all(|r| r.fit <= two.fit && r.seconds > 0.0), "{refined:?}");
        assert_eq!(one.starts[1].refined.map(|r| r.cam_from_obj), Some(one.cam_from_obj));
        // More refined starts than starts take them all.
        assert_eq!(estimator.estimate(&model, &image, Init::Starts(starts.clone()), &options(5)).unwrap().cam_from_obj, two.cam_from_obj);
        // Without a stage after the ranking the rank decides.
        let unrefined = PipelineOptions { stages: Stages::none(), refined_starts: 2, ..PipelineOptions::default() };
        let ranked = estimator.estimate(&model, &image, Init::Starts(starts.clone()), &unrefined).unwrap();
        assert_eq!((ranked.cam_from_obj, ranked.stages[0].note.as_deref()), (turned, Some("start 2 of 2: the best fit")));
        assert!(ranked.starts.iter().all(|s| s.refined.is_none()), "nothing ran after the ranking");

        // A lead at least `confident_lead` refines the best ranked alone;
        // a lead short of it refines both, as without the rule.
        let lead = one.starts[1].rank() - one.starts[0].rank();
        let with_lead = |min: f64| PipelineOptions { confident_lead: Some(min), ..options(2) };
        let alone = estimator.estimate(&model, &image, Init::Starts(starts.clone()), &with_lead(lead)).unwrap();
        assert_eq!(alone.cam_from_obj, one.cam_from_obj, "the best ranked alone, as with one refined start");
        let note = alone.stages[0].note.as_deref().unwrap_or_default();
        assert_eq!(note, format!("start 2 of 2: the best fit, {lead:.3} ahead of the next (refined alone)"));
        let both = estimator.estimate(&model, &image, Init::Starts(starts), &with_lead(lead * 1.01)).unwrap();
        assert_eq!(both.cam_from_obj, two.cam_from_obj, "a smaller lead refines both");
    }

    #[test]
    fn a_race_refines_on_only_the_starts_that_fit_within_the_margin() {
        let mut estimator = Estimator::new(GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)"));
        let (model, camera, pose, images) = plate_scene(&mut estimator);
        let mask: Vec<bool> = images.alpha.iter().map(|&a| a >= 0.5).collect();
        let image = TargetImage { rgb: &images.rgb, depth_m: None, mask: &mask, occluders: None, camera };
        let aside = Se3::new(So3::exp(&Vector3::new(0.0, 3f64.to_radians(), 0.0)), pose.translation + Vector3::new(0.01, 0.0, 0.0));
        let turned = Se3::new(So3::exp(&Vector3::new(0.0, 35f64.to_radians(), 0.0)), pose.translation);
        let starts = vec![aside, turned];
        let race = |race| {
            PipelineOptions {
                stages: Stages { align: false, icp: false, ..Stages::all() },
                refined_starts: 2,
                confident_lead: None,
                race,
                ..PipelineOptions::default()
            }
            .with_refine_iterations(12)
        };
        let mut estimate = |options: PipelineOptions| estimator.estimate(&model, &image, Init::Starts(starts.clone()), &options).unwrap();
        let raced = estimate(race(Some(Race { iterations: 4, margin: 0.0 })));
        let fits: Vec<f64> = raced.starts.iter().map(|s| s.race_fit.expect("both starts raced")).collect();
        let leader = usize::from(fits[1] > fits[0]);
        let refined: Vec<bool> = raced.starts.iter().map(|s| s.refined.is_some()).collect();
        assert_eq!(refined, [leader == 0, leader == 1], "only the leader after 4 iterations runs on: fits {fits:?}");
        assert_eq!(raced.starts[leader].refined.map(|r| (r.cam_from_obj, r.fit)), Some((raced.cam_from_obj, raced.fit)));
        assert_eq!(raced.stages[0].cam_from_obj, starts[leader]);
        let note = format!(
            "start {} of 2: the best final fit of the 1 of the 2 best ranked within 0 of the best fit after 4 refiner iterations",
            leader + 1
        );
        assert_eq!(raced.stages[0].note.as_deref(), Some(note.as_str()));
        assert_eq!(raced.refine.as_ref().map(|r| r.history.len()), Some(12), "the leader ran all its iterations");
        // A race as long as the schedule is no race.
        let long = estimate(race(Some(Race { iterations: 12, margin: 0.0 })));
        assert!(long.starts.iter().all(|s| s.race_fit.is_none() && s.refined.is_some()), "{:?}", long.starts);
        // A margin both fit within takes both to the end, where the runs
        // end as they do without a race.
        let wide = estimate(race(Some(Race { iterations: 4, margin: 1.0 })));
        let off = estimate(race(None));
        assert!(off.starts.iter().all(|s| s.race_fit.is_none()));
        for (raced, alone) in wide.starts.iter().zip(&off.starts) {
            let (raced, alone) = (raced.refined.expect("within the margin"), alone.refined.expect("no race"));
            let degrees = raced.cam_from_obj.rotation.angle_to(&alone.cam_from_obj.rotation).to_degrees();
            let metres = (raced.cam_from_obj.translation - alone.cam_from_obj.translation).norm();
            assert!(degrees < 0.01 && metres < 1e-5, "{degrees}° {} mm apart", metres * 1e3);
        }
    }

    fn render_alpha(estimator: &mut Estimator, model: &ObjectModel, pose: &Se3, camera: &Camera) -> Vec<f32> {
        render_output(estimator, model, pose, camera).alpha
    }

    fn render_output(estimator: &mut Estimator, model: &ObjectModel, pose: &Se3, camera: &Camera) -> RenderOutput {
        let frame = estimator.refiner.renderer().render(&estimator.ctx, &model.gpu, pose, camera, &RenderSettings::default()).unwrap();
        frame.read(&estimator.ctx).unwrap()
    }
}
