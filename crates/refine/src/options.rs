//! What a refinement does: the stage schedule, the loss, the crop, the
//! outlier rejection and the trace. [`RefineOptions::default`] is the GS2POSE
//! reference schedule (see the crate docs for the mapping).

use splat::loss::LossConfig;

use crate::error::RefineError;

/// How a phase moves the pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Perturbation {
    /// Camera refiner: `T ← exp(τ)·T`, τ in the camera frame (the object
    /// stays, the camera moves).
    Left,
    /// Object refiner: `T ← T·exp(τ)`, τ in the object frame (the camera
    /// stays, the object turns about its own origin).
    Right,
}

/// The photometric stages of the paper's ablation, each switchable in
/// [`Stages`] (GS-ICP, which runs before them, is the `pipeline` crate's).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StageKind {
    /// Camera refiner (left perturbation).
    Camera,
    /// Object refiner (right perturbation).
    Object,
    /// GS-light: the SH colour coefficients learn, alongside the object refiner.
    Light,
}

/// One block of iterations with fixed learning rates.
#[derive(Clone, Debug, PartialEq)]
pub struct Phase {
    /// Which perturbation the pose update uses.
    pub perturbation: Perturbation,
    /// Iterations in this phase (it may stop early, see [`RefineOptions::min_step`]).
    pub iterations: u32,
    /// Adam learning rate of the rotation part φ, radians per step.
    pub lr_rotation: f64,
    /// Adam learning rate of the translation part ρ, metres per step.
    pub lr_translation: f64,
    /// GS-light runs in this phase: the SH coefficients learn too.
    pub light: bool,
}

impl Phase {
    /// The refiner whose perturbation this phase uses.
    pub fn stage_of_pose(&self) -> StageKind {
        match self.perturbation {
            Perturbation::Left => StageKind::Camera,
            Perturbation::Right => StageKind::Object,
        }
    }
}

/// A phase as it runs under the stage switches.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedPhase {
    /// Index into [`RefineOptions::phases`].
    pub index: usize,
    pub phase: Phase,
    /// The pose learns (its refiner is switched on).
    pub moves_pose: bool,
    /// The SH learn (a light phase with GS-light switched on).
    pub learns_light: bool,
}

impl PlannedPhase {
    /// The stage this phase counts as in the result.
    pub fn stage(&self) -> StageKind {
        if self.learns_light {
            StageKind::Light
        } else {
            self.phase.stage_of_pose()
        }
    }
}

/// Which photometric stages run (the paper's ablation table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stages {
    pub camera: bool,
    pub object: bool,
    /// Without it a light phase still refines the pose, with the SH frozen.
    pub light: bool,
}

impl Default for Stages {
    fn default() -> Self {
        Self { camera: true, object: true, light: true }
    }
}

/// Which phases GS-light learns the SH in, and how fast.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightSchedule {
    /// The reference code's: the last phase only (15 of 175 iterations),
    /// `f_rest` at 0.001. Scaled to a short run that is a few steps that
    /// move the colours by under 1 %.
    Reference,
    /// Every object-refiner phase (the paper: GS-light runs "during the
    /// object refiner"), `f_rest` at 0.01, learning on from phase to phase:
    /// the colours follow the scene's light while the rotation is found,
    /// so a shading change pulls the pose less.
    ObjectPhases,
}

impl std::str::FromStr for LightSchedule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "reference" => Ok(Self::Reference),
            "object" => Ok(Self::ObjectPhases),
            other => Err(format!("unknown light schedule `{other}` (reference or object)")),
        }
    }
}

impl std::fmt::Display for LightSchedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Reference => "reference",
            Self::ObjectPhases => "object",
        })
    }
}

/// GS-light's learning rates (Adam) for the SH coefficients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightOptions {
    /// Of the DC term (the base colour); the reference keeps it frozen (0).
    pub lr_sh_dc: f64,
    /// Of the higher-degree terms (`f_rest`): the view-dependent colour.
    pub lr_sh_rest: f64,
}

impl Default for LightOptions {
    fn default() -> Self {
        Self { lr_sh_dc: 0.0, lr_sh_rest: 0.001 }
    }
}

/// Pixels the mask claims but the render cannot explain (occluders without
/// ground truth) are dropped from the mask once, after a phase. By default
/// after the first object phase: after the camera phase the pose is still
/// off, and the object's own edges, misaligned, were what it dropped (a
/// clean render of the donut from 10°/10 mm ended 7.9° off rather than
/// 1.4°; `pipeline/tests/convergence.rs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutlierRejection {
    /// Index into [`RefineOptions::phases`] after which the rejection runs.
    pub after_phase: usize,
    /// Masked pixels whose colour residual is above this quantile of the
    /// residuals *and* above `min_residual` are dropped.
    pub quantile: f64,
    /// Mean absolute colour residual (per channel, [0, 1]) below which a
    /// pixel is never dropped, so that a clean frame keeps its mask.
    pub min_residual: f32,
    /// Masked pixels whose observed depth is this much (metres) in front of
    /// the rendered surface are dropped: something stands before the object.
    pub depth_ahead_m: f32,
}

impl Default for OutlierRejection {
    fn default() -> Self {
        Self { after_phase: 1, quantile: 0.9, min_residual: 0.15, depth_ahead_m: 0.02 }
    }
}

/// Learning rates of the pose that follow its gradient's sign, per twist
/// component: cut by `shrink` when the gradient turns around (the pose
/// stepped over the minimum along it), grown by `grow` while it holds, never
/// above the phase's rate. Adam alone steps by about its rate up to the
/// end, since the L1 terms' gradient keeps its size up to the minimum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepAdaptation {
    pub shrink: f64,
    pub grow: f64,
}

impl Default for StepAdaptation {
    fn default() -> Self {
        Self { shrink: 0.5, grow: 1.25 }
    }
}

/// Everything [`crate::Refiner::refine`] takes besides the data.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineOptions {
    pub phases: Vec<Phase>,
    pub stages: Stages,
    pub loss: LossConfig,
    /// Adam learning rate of the exposure affine (log-scale and offset).
    pub lr_exposure: f64,
    pub light: LightOptions,
    /// A phase ends once an update's twist norm ‖Δτ‖ falls below this.
    pub min_step: f64,
    /// `None`: each phase steps at its fixed rates for all its iterations.
    pub step_adaptation: Option<StepAdaptation>,
    /// The crop is the projected model box grown by this fraction of its size on every side.
    pub crop_margin: f64,
    /// The longer crop side in render pixels; larger crops are rendered
    /// with a downscaled camera.
    pub max_crop_side: u32,
    /// Make a downscaled crop's render and observation both stand for the
    /// frame's pixels averaged down: the render with
    /// `RenderSettings::pixel_scale` (else the splats, the 0.3 px² low-pass
    /// a larger share of each pixel, grow), the observation as the masked
    /// colour averaged (else a silhouette pixel is all or nothing, and the
    /// observed silhouette shrinks). Both pull the pose away from the
    /// camera otherwise (`tests/self_consistency.rs`: from the truth at a
    /// 2.4–3.7× downscale, 4 mm of drift with it, 13 mm without). On by
    /// default: with it, and the outlier rejection after the object phase,
    /// the demo's real frames gained R<5° 0.56 → 0.75 (refiner alone) and
    /// 0.62 → 0.69 (full pipeline), no column lost (README).
    pub filter_downscaled: bool,
    /// A downscaled crop whose window is at most this many frame pixels on
    /// its longer side is rendered at the frame's resolution and binned into
    /// the crop exactly as the observation is (`splat::binning`): render and
    /// observation are then the same function of the pose, with no filter
    /// model in between. Larger windows are rendered at the crop's size with
    /// `filter_downscaled`'s model. 0: never. The render's cost grows with
    /// the window's pixels.
    pub max_native_render_side: u32,
    /// No loss term counts the pixels of [`crate::ObservedFrame::occluders`]
    /// (the silhouette term never does): the object may extend under them
    /// unpunished. Off by default (see `pipeline::PipelineOptions::refine_occluders`).
    pub occluders_unknown: bool,
    pub outliers: Option<OutlierRejection>,
    /// Iterations (global, from 0) whose render goes into the trace; the
    /// final pose is always added when this is not empty.
    pub trace_iterations: Vec<u32>,
}

/// The default [`RefineOptions::max_native_render_side`]: every LM-O
/// window at 640×480 (the largest objects span about 300 px with the margin).
pub const MAX_NATIVE_RENDER_SIDE: u32 = 512;

impl Default for RefineOptions {
    /// The reference's 175 iterations, stages starting at 0/45/140/160.
    fn default() -> Self {
        let phase = |perturbation, iterations, lr_rotation, lr_translation, light| Phase {
            perturbation,
            iterations,
            lr_rotation,
            lr_translation,
            light,
        };
        Self {
            phases: vec![
                phase(Perturbation::Left, 45, 0.001, 0.005, false),
                phase(Perturbation::Right, 95, 0.05, 0.01, false),
                phase(Perturbation::Right, 20, 0.001, 0.01, false),
                phase(Perturbation::Right, 15, 0.01, 0.01, true),
            ],
            stages: Stages::default(),
            loss: LossConfig::default(),
            lr_exposure: 0.01,
            light: LightOptions::default(),
            min_step: 1e-4,
            step_adaptation: None,
            crop_margin: 0.15,
            max_crop_side: 128,
            filter_downscaled: true,
            max_native_render_side: MAX_NATIVE_RENDER_SIDE,
            occluders_unknown: false,
            outliers: Some(OutlierRejection::default()),
            trace_iterations: Vec::new(),
        }
    }
}

impl RefineOptions {
    /// The same schedule stretched or shrunk to `total` iterations: every
    /// phase keeps its share (at least one iteration each).
    pub fn with_total_iterations(mut self, total: u32) -> Self {
        let sum: u32 = self.phases.iter().map(|p| p.iterations).sum();
        if sum > 0 {
            for p in &mut self.phases {
                p.iterations = ((f64::from(p.iterations) * f64::from(total) / f64::from(sum)).round() as u32).max(1);
            }
        }
        self
    }

    /// GS-light moved to `schedule`'s phases and rate (the phases' other
    /// settings stay).
    pub fn with_light_schedule(mut self, schedule: LightSchedule) -> Self {
        let last = self.phases.len().saturating_sub(1);
        for (index, phase) in self.phases.iter_mut().enumerate() {
            phase.light = match schedule {
                LightSchedule::Reference => index == last,
                LightSchedule::ObjectPhases => phase.perturbation == Perturbation::Right,
            };
        }
        self.light.lr_sh_rest = match schedule {
            LightSchedule::Reference => LightOptions::default().lr_sh_rest,
            LightSchedule::ObjectPhases => 0.01,
        };
        self
    }

    /// The phases that run under [`Self::stages`], in order.
    pub fn plan(&self) -> Vec<PlannedPhase> {
        self.phases
            .iter()
            .enumerate()
            .filter_map(|(index, phase)| {
                let moves_pose = match phase.perturbation {
                    Perturbation::Left => self.stages.camera,
                    Perturbation::Right => self.stages.object,
                };
                let learns_light = phase.light && self.stages.light;
                (moves_pose || learns_light).then(|| PlannedPhase { index, phase: phase.clone(), moves_pose, learns_light })
            })
            .collect()
    }

    pub(crate) fn validate(&self) -> Result<(), RefineError> {
        let check = |field: &'static str, value: f64, ok: bool| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(RefineError::InvalidOption { field, value })
            }
        };
        for p in &self.phases {
            check("phases.lr_rotation", p.lr_rotation, p.lr_rotation >= 0.0)?;
            check("phases.lr_translation", p.lr_translation, p.lr_translation >= 0.0)?;
        }
        check("lr_exposure", self.lr_exposure, self.lr_exposure >= 0.0)?;
        check("light.lr_sh_dc", self.light.lr_sh_dc, self.light.lr_sh_dc >= 0.0)?;
        check("light.lr_sh_rest", self.light.lr_sh_rest, self.light.lr_sh_rest >= 0.0)?;
        check("min_step", self.min_step, self.min_step >= 0.0)?;
        if let Some(a) = &self.step_adaptation {
            check("step_adaptation.shrink", a.shrink, a.shrink > 0.0 && a.shrink < 1.0)?;
            check("step_adaptation.grow", a.grow, a.grow >= 1.0)?;
        }
        check("crop_margin", self.crop_margin, self.crop_margin >= 0.0)?;
        check("max_crop_side", f64::from(self.max_crop_side), self.max_crop_side >= 8)?;
        if let Some(o) = &self.outliers {
            check("outliers.quantile", o.quantile, (0.0..=1.0).contains(&o.quantile))?;
            check("outliers.min_residual", f64::from(o.min_residual), o.min_residual >= 0.0)?;
            check("outliers.depth_ahead_m", f64::from(o.depth_ahead_m), o.depth_ahead_m > 0.0)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn light_phases(options: &RefineOptions) -> Vec<usize> {
        options.plan().iter().filter(|p| p.learns_light).map(|p| p.index).collect()
    }

    #[test]
    fn light_schedules_pick_their_phases_and_rate() {
        let reference = RefineOptions::default();
        assert_eq!(light_phases(&reference), [3]);
        let object = reference.clone().with_light_schedule(LightSchedule::ObjectPhases);
        assert_eq!(light_phases(&object), [1, 2, 3]);
        assert_eq!(object.light.lr_sh_rest, 0.01);
        assert_eq!(object.light.lr_sh_dc, 0.0, "the base colour stays frozen");
        let back = object.with_total_iterations(30).with_light_schedule(LightSchedule::Reference);
        assert_eq!(light_phases(&back), [3]);
        assert_eq!(back.light, LightOptions::default());
        let frozen = RefineOptions { stages: Stages { light: false, ..Stages::default() }, ..back };
        assert!(light_phases(&frozen.with_light_schedule(LightSchedule::ObjectPhases)).is_empty());
        for schedule in [LightSchedule::Reference, LightSchedule::ObjectPhases] {
            assert_eq!(schedule.to_string().parse::<LightSchedule>(), Ok(schedule));
        }
        assert!("last".parse::<LightSchedule>().unwrap_err().contains("last"));
    }
}
