//! One target through the pipeline: from an initial `cam_from_obj`, GS-ICP
//! against the depth, then the GS-refiner. Shared by the CLI's dataset run
//! and the Python module.

use std::time::Instant;

use icp::{IcpOptions, Observation};
use lie::{Camera, Se3};
use refine::{ObservedFrame, RefineOptions, RefineResult, Refiner, StageKind};
use render::GpuContext;
use serde::Serialize;

use crate::error::{PipelineError, Result};
use crate::models::ObjectModel;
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
    pub camera: Camera,
}

/// A stage of [`Estimate::stages`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    Init,
    Icp,
    Camera,
    Object,
    Light,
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
    /// Refiner stages: the lowest loss seen in the stage.
    pub loss: Option<f64>,
    /// ICP: Gauss-Newton steps; refiner stages: iterations.
    pub iterations: u32,
    /// Wall time, where the stage was timed on its own (the refiner's
    /// stages share one time, [`Estimate::refine_seconds`]).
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
}

/// Weight of the depth L1 per metre of depth error. The reference's β =
/// 2e-5 is the weight of a depth in its own units and, with depth in metres,
/// leaves the depth term without effect: on synthetic RGB-D frames the
/// refiner then pushed translations 7–40 mm off; at 5 (a 1 cm error costs
/// 0.05, a sixth of a typical photometric loss) they stayed at 2–4 mm.
pub const DEPTH_WEIGHT_PER_M: f64 = 5.0;

/// The reference's translation learning rates (0.005, 0.01, 0.01, 0.01 per
/// phase) are scaled by this. Read as metres per Adam step they moved
/// translations by up to a centimetre per iteration, and real LM-O frames
/// (RGB only) drifted 10 → 134 mm.
pub const TRANSLATION_LR_SCALE: f64 = 0.1;

impl PipelineOptions {
    /// The defaults, but with the reference's translation learning rates
    /// scaled by `scale` instead of [`TRANSLATION_LR_SCALE`].
    pub fn with_translation_lr_scale(scale: f64) -> Self {
        let mut refine = RefineOptions::default();
        refine.loss.depth_weight = DEPTH_WEIGHT_PER_M;
        for phase in &mut refine.phases {
            phase.lr_translation *= scale;
        }
        Self { stages: Stages::default(), icp: IcpOptions::default(), min_icp_inlier_fraction: 0.3, refine }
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
}

impl Estimate {
    /// A confidence for BOP's `score` column (higher is better): `1/(1+loss)`
    /// of the refined pose, 1 when nothing was scored.
    pub fn score(&self) -> f64 {
        self.refine.as_ref().map_or(1.0, |r| 1.0 / (1.0 + r.loss.max(0.0)))
    }
}

/// The GPU context and the refiner's pipelines, made once and reused for
/// every target.
pub struct Estimator {
    ctx: GpuContext,
    refiner: Refiner,
}

impl Estimator {
    pub fn new(ctx: GpuContext) -> Self {
        let refiner = Refiner::new(&ctx);
        Self { ctx, refiner }
    }

    pub fn ctx(&self) -> &GpuContext {
        &self.ctx
    }

    /// Runs the stages of `options` on `image` from `init` (metres).
    pub fn estimate(&mut self, model: &ObjectModel, image: &TargetImage, init: Se3, options: &PipelineOptions) -> Result<Estimate> {
        check_image(image)?;
        if !init.matrix().iter().all(|v| v.is_finite()) {
            return Err(PipelineError::Invalid("the initial pose has a non-finite entry".into()));
        }
        let mut stages = vec![StageRecord { stage: Stage::Init, cam_from_obj: init, loss: None, iterations: 0, seconds: None, note: None }];
        let mut pose = init;
        if options.stages.icp {
            let record = run_icp(model, image, pose, options);
            pose = record.cam_from_obj;
            stages.push(record);
        }
        let (mut refine, mut refine_seconds) = (None, None);
        if options.stages.refines() {
            let observed = ObservedFrame { rgb: image.rgb, depth: image.depth_m, mask: image.mask, camera: image.camera };
            let refine_options = RefineOptions { stages: options.stages.refine, ..options.refine.clone() };
            let result = self.refiner.refine(&self.ctx, &observed, &model.gpu, &model.host, pose, &refine_options)?;
            stages.extend(refine_stage_records(&result));
            pose = result.cam_from_obj;
            refine_seconds = Some(result.elapsed.as_secs_f64());
            refine = Some(result);
        }
        Ok(Estimate { cam_from_obj: pose, stages, refine, refine_seconds })
    }
}

/// GS-ICP from `pose`; a frame that cannot be registered, or a registration
/// that explains too little of the depth, keeps `pose` and says why.
fn run_icp(model: &ObjectModel, image: &TargetImage, pose: Se3, options: &PipelineOptions) -> StageRecord {
    let started = Instant::now();
    let mut record = StageRecord { stage: Stage::Icp, cam_from_obj: pose, loss: None, iterations: 0, seconds: None, note: None };
    let Some(depth) = image.depth_m else {
        record.note = Some("skipped: no depth".into());
        return record;
    };
    let registered = Observation::new(image.camera, depth, image.mask)
        .and_then(|observation| icp::register(&model.raycaster, &observation, &pose, &options.icp));
    match registered {
        Ok(registration) if registration.inlier_fraction >= options.min_icp_inlier_fraction => {
            record.cam_from_obj = registration.cam_from_obj;
            record.iterations = registration.iterations as u32;
            record.loss = Some(registration.rmse_m);
        }
        Ok(registration) => {
            record.iterations = registration.iterations as u32;
            record.note = Some(format!(
                "rejected: inlier fraction {:.2} < {:.2}",
                registration.inlier_fraction, options.min_icp_inlier_fraction
            ));
        }
        Err(e) => record.note = Some(format!("not registrable: {e}")),
    }
    record.seconds = Some(started.elapsed().as_secs_f64());
    record
}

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
                    seconds: None,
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
    if !image.mask.iter().any(|&m| m) {
        return Err(PipelineError::NoMask("the object mask is empty".into()));
    }
    Ok(())
}
