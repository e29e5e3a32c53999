//! The options of a run over a BOP split, as the command line spells them,
//! and the one place they become a [`RunConfig`]. `gs2pose run` parses
//! them with clap; the Python module (`gs2pose.DatasetRunner`, `gs2pose-ray
//! run`) parses the same flags with the same parser ([`RunCommand::parse_args`]),
//! so the two cannot drift apart in names, defaults or checks.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use bop::{Dataset, Target};
use clap::{Args, Parser};

use crate::error::{PipelineError, Result};
use crate::estimator::{IcpStarts, PipelineOptions};
use crate::init::{CoarseInit, CoarseSource, CoarseStage, CsvPoses, GtNoise};
use crate::masks::Detections;
use crate::models::ModelUnits;
use crate::run::{InitSource, MaskSource, RunConfig};
use crate::stages::Stages;
use crate::templates::TemplateInit;
use coarse::{MatchOptions, TemplateOptions};

/// Everything `gs2pose run` takes but the image selection ([`ImageSelection`]).
#[derive(Args, Clone, Debug)]
pub struct RunArgs {
    /// BOP dataset folder (the split folder, models/, test_targets_bop19.json).
    #[arg(long)]
    pub dataset: PathBuf,
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Targets file [default: DATASET/test_targets_bop19.json].
    #[arg(long)]
    pub targets: Option<PathBuf>,
    /// Only these object ids (comma list) of the targets.
    #[arg(long, value_delimiter = ',')]
    pub objects: Option<Vec<u32>>,
    /// At most this many images (the first, in scene/image order).
    #[arg(long)]
    pub max_images: Option<usize>,
    /// Folder of the objects' 3DGS models, obj_NNNNNN.ply (what `gs2pose reconstruct` writes).
    #[arg(long)]
    pub models: PathBuf,
    /// Length unit of the model files: mm (BOP, `gs2pose reconstruct`) or m.
    #[arg(long, default_value = "mm")]
    pub model_units: ModelUnits,
    /// The Pose-Unet ONNX file, for `--coarse posenet` or `both`.
    #[arg(long)]
    pub coarse_model: Option<PathBuf>,
    /// Initial poses: `coarse` (see --coarse), `gt-noise:ROT_DEG,TRANS_MM[,SEED]`
    /// (ground truth turned and shifted by exactly these), or `csv:FILE` (a BOP results CSV).
    #[arg(long, default_value = "coarse")]
    pub init: String,
    /// With --init coarse, where the hypotheses come from: `templates` (views
    /// rendered from the 3DGS model, cached beside it as obj_NNNNNN.templates;
    /// no trained net needed), `posenet` (the --coarse-model net + PnP), or `both`.
    #[arg(long, default_value = "templates")]
    pub coarse: CoarseSource,
    /// With --init coarse: each source gives up to this many distinct
    /// hypotheses; each is aligned to the mask, and the rest of the stages
    /// run from the --refined-starts whose silhouettes fit it best.
    #[arg(long, default_value_t = crate::DEFAULT_COARSE_STARTS as u32, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub coarse_starts: u32,
    /// Viewpoints of a template bank (each turned in-plane --template-turns times).
    #[arg(long, default_value_t = TemplateOptions::default().views)]
    pub template_views: usize,
    #[arg(long, default_value_t = TemplateOptions::default().in_plane_turns)]
    pub template_turns: usize,
    /// Masks: `mask_visib` (the split's), `gt-render` (rendered from the ground
    /// truth and the meshes), or `detections:FILE` (BOP detection JSON with RLE).
    #[arg(long, default_value = "mask_visib")]
    pub masks: String,
    /// Ignore depth images (RGB-only: no GS-ICP, no depth loss).
    #[arg(long)]
    pub no_depth: bool,
    #[command(flatten)]
    pub estimate: EstimateArgs,
    /// Write an overlay PNG per image here (start red, estimate green).
    #[arg(long)]
    pub vis: Option<PathBuf>,
    /// Append a JSON line per target instance here (each stage's pose, loss, time).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The BOP results CSV, e.g. gs2pose_lmo-test.csv; an existing one is resumed.
    #[arg(long)]
    pub out: PathBuf,
}

/// What the estimation of one target does: `gs2pose run`'s stage and
/// refiner flags, and the Python `Estimator`'s keywords, which start from
/// [`EstimateArgs::default`] (these defaults); [`Self::options`] is the one
/// place they become [`PipelineOptions`].
#[derive(Args, Clone, Debug)]
pub struct EstimateArgs {
    /// Stages after the initial pose: a comma list of align,icp,camera,object,light,realign,
    /// or none. Default: align,icp,camera,object,light,realign from --init coarse (align
    /// fits the PnP translation to the mask's silhouette, realign does it again after
    /// the refiner), else icp,camera,object,light.
    #[arg(long)]
    pub stages: Option<Stages>,
    /// Refiner iterations in all (the reference's 175-iteration schedule
    /// shrunk to this; what the README's tables use).
    #[arg(long, default_value_t = crate::REFINE_ITERATIONS, value_parser = clap::value_parser!(u32).range(1..))]
    pub iters: u32,
    /// Multiplies the refiner's translation learning rates (1: the reference's
    /// 0.005/0.01/0.01/0.01 read as metres per step, which let translations
    /// run off on real frames).
    #[arg(long, default_value_t = crate::TRANSLATION_LR_SCALE)]
    pub translation_lr_scale: f64,
    /// Longer side of the refiner's crop in render pixels.
    #[arg(long, default_value_t = 128)]
    pub crop_side: u32,
    /// Render a downscaled refiner crop as the frame's pixels averaged down
    /// (`RenderSettings::pixel_scale`, and the masked colour averaged into
    /// it), not as if its pixels were native, where the splats grow
    /// (`refine::RefineOptions::filter_downscaled`). On by default.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    pub filter_downscale: bool,
    /// A downscaled refiner crop whose window is at most PX frame pixels on
    /// its longer side is rendered at the frame's resolution and binned into
    /// the crop exactly as the observation is
    /// (`refine::RefineOptions::max_native_render_side`); larger windows use
    /// --filter-downscale's model. 0: never.
    #[arg(long, default_value_t = refine::MAX_NATIVE_RENDER_SIDE, value_name = "PX")]
    pub native_render_side: u32,
    /// Weight of the refiner's silhouette term: the mean squared difference
    /// between the render's alpha, sharpened about ½, and the share of each
    /// crop pixel in the mask (`splat::loss::LossConfig::silhouette_weight`).
    /// 0: none.
    #[arg(long, default_value_t = crate::SILHOUETTE_WEIGHT, value_name = "W", value_parser = non_negative)]
    pub silhouette_weight: f64,
    /// The refiner's pose learning rates follow the gradient's sign per twist
    /// component: halved where it turns around, grown back while it holds
    /// (`refine::StepAdaptation`). On by default.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    pub step_adaptation: bool,
    /// GS-ICP's starts besides the initial pose: `init` (none), or a comma
    /// list of `translation` (the first stage moves only the translation)
    /// and `turn:DEG` (the start turned by DEG about each object axis, both
    /// ways). The registration that best fits mask and depth is kept.
    #[arg(long, default_value = "translation,turn:20")]
    pub icp_starts: IcpStarts,
    /// Where GS-light learns the SH colours: `object` (through the object
    /// refiner's phases, f_rest lr 0.01) or `reference` (the reference
    /// code's last 15 of 175 iterations, f_rest lr 0.001).
    #[arg(long, default_value_t = crate::LIGHT_SCHEDULE)]
    pub light_schedule: refine::LightSchedule,
    /// Leave the other annotated objects' masks out of the refiner's loss too
    /// (they are always left out of the silhouette fits and the refiner's
    /// silhouette term): the object may extend
    /// under them unpunished. Off by default (README: no gain on the demo).
    #[arg(long)]
    pub refine_occluders: bool,
    /// Of several starts (--init coarse), run the stages after the alignment
    /// from this many of the best-fitting and keep the answer whose final
    /// pose fits the mask best (each costs one more refiner run).
    #[arg(long, default_value_t = crate::REFINED_STARTS as u32, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub refined_starts: u32,
    /// Refine only the best-fitting start where its rank leads the second's
    /// by at least this (`off`: always --refined-starts).
    #[arg(long, default_value = "0.03", value_name = "LEAD|off", value_parser = lead_or_off)]
    pub confident_lead: LeadOrOff,
    /// Of several refined starts, refine each for this many iterations,
    /// then only those whose pose fits the mask within --race-margin of the
    /// best on to the end, where the best final fit wins (`off`: each to
    /// the end).
    #[arg(long, default_value = "off", value_name = "ITERATIONS|off", value_parser = iterations_or_off)]
    pub race_iterations: IterationsOrOff,
    /// See --race-iterations (a fit is 0 to 1).
    #[arg(long, default_value_t = crate::RACE_MARGIN, value_parser = non_negative)]
    pub race_margin: f64,
}

/// `--confident-lead`: a finite lead ≥ 0, or none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeadOrOff(pub Option<f64>);

fn lead_or_off(s: &str) -> Result<LeadOrOff, String> {
    if s == "off" {
        return Ok(LeadOrOff(None));
    }
    non_negative(s).map(|lead| LeadOrOff(Some(lead))).map_err(|e| format!("{e} (or `off`)"))
}

/// `--race-iterations`: a count of iterations, or none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationsOrOff(pub Option<u32>);

fn iterations_or_off(s: &str) -> Result<IterationsOrOff, String> {
    if s == "off" {
        return Ok(IterationsOrOff(None));
    }
    s.parse().map(|n| IterationsOrOff(Some(n))).map_err(|e| format!("{e} (a count of iterations, or `off`)"))
}

/// A finite weight ≥ 0.
fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(w) if w.is_finite() && w >= 0.0 => Ok(w),
        Ok(w) => Err(format!("{w} is not a finite number ≥ 0")),
        Err(e) => Err(e.to_string()),
    }
}

impl Default for EstimateArgs {
    fn default() -> Self {
        #[derive(Parser)]
        struct Defaults {
            #[command(flatten)]
            estimate: EstimateArgs,
        }
        Defaults::parse_from(["defaults"]).estimate
    }
}

impl EstimateArgs {
    /// The options; without `--stages`, those of a coarse start (`from_coarse`) or of a given pose.
    pub fn options(&self, from_coarse: bool) -> PipelineOptions {
        let stages = self.stages.unwrap_or(if from_coarse { Stages::from_coarse() } else { Stages::all() });
        let mut options = PipelineOptions { stages, ..PipelineOptions::with_translation_lr_scale(self.translation_lr_scale) }.with_refine_iterations(self.iters);
        options.refine.max_crop_side = self.crop_side;
        options.refine.filter_downscaled = self.filter_downscale;
        options.refine.max_native_render_side = self.native_render_side;
        options.refine.loss.silhouette_weight = self.silhouette_weight;
        options.refine.step_adaptation = self.step_adaptation.then(refine::StepAdaptation::default);
        options.icp_starts = self.icp_starts.clone();
        options.refine_occluders = self.refine_occluders;
        options.refined_starts = self.refined_starts as usize;
        options.confident_lead = self.confident_lead.0;
        options.race = self.race_iterations.0.map(|iterations| crate::Race { iterations, margin: self.race_margin });
        options.refine = options.refine.with_light_schedule(self.light_schedule);
        options
    }
}

/// Which images of the targets a run takes, for splitting a split over
/// several processes or machines. The image is the unit because the CSV
/// resumes by image.
#[derive(Args, Clone, Debug, Default)]
pub struct ImageSelection {
    /// Only these images of the targets: a comma list of SCENE:IM (e.g.
    /// 2:402,2:773), or @FILE, a file of them (one per line or comma separated).
    #[arg(long)]
    pub images: Option<ImageList>,
    /// Only shard I of N (I/N, 0 ≤ I < N): the images (in scene/image order,
    /// after the other selections) at positions I, I+N, I+2N, … Round robin,
    /// so that each shard gets a share of every scene.
    #[arg(long)]
    pub shard: Option<Shard>,
}

/// `gs2pose run`: the pose of every target of a BOP split into a BOP results
/// CSV (its whole command line).
#[derive(Parser, Clone, Debug)]
#[command(name = "gs2pose run")]
pub struct RunCommand {
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub select: ImageSelection,
}

/// A BOP image: (scene_id, im_id).
pub type ImageKey = (u32, u32);

/// `--images`: images as SCENE:IM.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImageList(pub BTreeSet<ImageKey>);

/// `--shard I/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl FromStr for ImageList {
    type Err = String;
    /// `SCENE:IM[,SCENE:IM…]` or `@FILE` (the same, commas or newlines between).
    fn from_str(s: &str) -> Result<Self, String> {
        let (text, origin) = match s.strip_prefix('@') {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
                (text, format!("{path}: "))
            }
            None => (s.to_owned(), String::new()),
        };
        let mut images = BTreeSet::new();
        for item in text.split([',', '\n']).map(str::trim).filter(|item| !item.is_empty()) {
            let parsed = item.split_once(':').and_then(|(scene, im)| Some((scene.trim().parse().ok()?, im.trim().parse().ok()?)));
            let image = parsed.ok_or_else(|| format!("{origin}`{item}` is not SCENE:IM (two whole numbers, e.g. 2:402)"))?;
            images.insert(image);
        }
        if images.is_empty() {
            return Err(format!("{origin}no image given (expected SCENE:IM[,SCENE:IM…] or @FILE)"));
        }
        Ok(Self(images))
    }
}

impl FromStr for Shard {
    type Err = String;
    /// `I/N` with 0 ≤ I < N.
    fn from_str(s: &str) -> Result<Self, String> {
        let parsed = s.split_once('/').and_then(|(i, n)| Some((i.trim().parse().ok()?, n.trim().parse().ok()?)));
        match parsed {
            Some((_, 0)) => Err(format!("shard `{s}`: N must be at least 1")),
            Some((index, count)) if index < count => Ok(Self { index, count }),
            Some((index, count)) => Err(format!("shard {index}/{count}: I must be below N (0/{count} to {}/{count})", count - 1)),
            None => Err(format!("`{s}` is not I/N (two whole numbers, e.g. 0/4)")),
        }
    }
}

impl RunCommand {
    /// Parses `gs2pose run`'s flags (`args` without the program name) the way
    /// the command line does; the error is clap's message, usage included.
    pub fn parse_args<I: IntoIterator<Item = String>>(args: I) -> Result<Self, clap::Error> {
        Self::try_parse_from(std::iter::once("gs2pose run".to_owned()).chain(args))
    }

    /// Whether `--LONG` is a switch (present or not) rather than a flag
    /// with a value, such as `--filter-downscale true`; `None` for no such
    /// flag. What the Python keywords' booleans become depends on it.
    pub fn is_switch(long: &str) -> Option<bool> {
        let command = <Self as clap::CommandFactory>::command();
        let arg = command.get_arguments().find(|a| a.get_long() == Some(long))?;
        Some(!arg.get_action().takes_values())
    }

    /// The flags' help, as `gs2pose run --help` prints it.
    pub fn long_help() -> String {
        <Self as clap::CommandFactory>::command().render_long_help().to_string()
    }

    /// The targets this command runs: the targets file's, less what
    /// `--objects`, `--max-images`, `--images` and `--shard` leave out.
    pub fn targets(&self, dataset: &Dataset) -> Result<Vec<Target>> {
        let targets = self.select.apply(self.run.targets(dataset)?)?;
        if targets.is_empty() {
            return Err(PipelineError::Invalid("no target left to run (check --targets, --objects, --max-images, --shard)".into()));
        }
        Ok(targets)
    }
}

impl RunArgs {
    /// The targets file's targets (`--targets`, else the dataset's BOP19
    /// list) of `--objects`, in the first `--max-images` images.
    pub fn targets(&self, dataset: &Dataset) -> Result<Vec<Target>> {
        let mut targets = match &self.targets {
            Some(path) => bop::read_targets(path)?,
            None => dataset.targets_bop19()?,
        };
        if let Some(objects) = &self.objects {
            targets.retain(|t| objects.contains(&t.obj_id));
        }
        if let Some(max) = self.max_images {
            let kept: BTreeSet<ImageKey> = images_of(&targets).into_iter().take(max).collect();
            targets.retain(|t| kept.contains(&(t.scene_id, t.im_id)));
        }
        Ok(targets)
    }

    /// The run of `targets` these options ask for: initial poses, masks,
    /// stages, refiner settings, and where the CSV, log and overlays go.
    /// Reads the files the options name (`csv:FILE`, `detections:FILE`,
    /// the Pose-Unet).
    pub fn config(&self, targets: Vec<Target>) -> Result<RunConfig> {
        let init = self.init_source()?;
        let masks = match self.masks.as_str() {
            "mask_visib" => MaskSource::MaskVisib,
            "gt-render" => MaskSource::GtRender,
            other => match other.strip_prefix("detections:") {
                Some(path) => MaskSource::Detections(Detections::read(path.as_ref())?),
                None => return Err(invalid(format!("--masks must be mask_visib, gt-render or detections:FILE, got `{other}`"))),
            },
        };
        let options = self.estimate.options(matches!(init, InitSource::Coarse(_)));
        Ok(RunConfig {
            split: self.split.clone(),
            targets,
            init,
            masks,
            use_depth: !self.no_depth,
            options,
            out_csv: self.out.clone(),
            vis_dir: self.vis.clone(),
            log: self.log.clone(),
        })
    }

    fn init_source(&self) -> Result<InitSource> {
        let text = self.init.as_str();
        if text == "coarse" {
            return Ok(InitSource::Coarse(Box::new(self.coarse_stage()?)));
        }
        if let Some(noise) = text.strip_prefix("gt-noise:") {
            return Ok(InitSource::GtNoise(noise.parse::<GtNoise>().map_err(|e| invalid(format!("--init gt-noise: {e}")))?));
        }
        if let Some(path) = text.strip_prefix("csv:") {
            return Ok(InitSource::Csv(CsvPoses::read(Path::new(path))?));
        }
        Err(invalid(format!("--init must be coarse, gt-noise:ROT_DEG,TRANS_MM[,SEED] or csv:FILE, got `{text}`")))
    }

    /// The coarse stage `--coarse`, `--coarse-model`, `--coarse-starts` and
    /// `--template-*` ask for.
    fn coarse_stage(&self) -> Result<CoarseStage> {
        let posenet = match (self.coarse, &self.coarse_model) {
            (CoarseSource::Templates, _) => None,
            (_, Some(path)) => Some(CoarseInit::load(path)?),
            (_, None) => {
                let source = if self.coarse == CoarseSource::Both { "both" } else { "posenet" };
                return Err(invalid(format!("--coarse {source} needs --coarse-model FILE.onnx")));
            }
        };
        let templates = (self.coarse != CoarseSource::Posenet).then(|| {
            let options = TemplateOptions { views: self.template_views, in_plane_turns: self.template_turns, ..TemplateOptions::default() };
            TemplateInit::new(options, MatchOptions::default())
        });
        Ok(CoarseStage { posenet, templates, starts: self.coarse_starts as usize })
    }
}

impl ImageSelection {
    /// `targets` less the images `--images` and `--shard` leave out. An
    /// image of `--images` that is not among the targets is an error, not
    /// a silent no-op (a typo would otherwise run nothing).
    pub fn apply(&self, mut targets: Vec<Target>) -> Result<Vec<Target>> {
        if let Some(ImageList(wanted)) = &self.images {
            let known: BTreeSet<ImageKey> = images_of(&targets).into_iter().collect();
            if let Some((scene, im)) = wanted.iter().find(|image| !known.contains(image)) {
                return Err(invalid(format!("--images: image {scene}:{im} has no target (of the targets file, --objects and --max-images)")));
            }
            targets.retain(|t| wanted.contains(&(t.scene_id, t.im_id)));
        }
        if let Some(Shard { index, count }) = self.shard {
            let kept: BTreeSet<ImageKey> = images_of(&targets).into_iter().skip(index).step_by(count).collect();
            targets.retain(|t| kept.contains(&(t.scene_id, t.im_id)));
        }
        Ok(targets)
    }
}

/// The images of `targets`, in scene/image order (the order a run takes them in).
pub fn images_of(targets: &[Target]) -> Vec<ImageKey> {
    let images: BTreeSet<ImageKey> = targets.iter().map(|t| (t.scene_id, t.im_id)).collect();
    images.into_iter().collect()
}

fn invalid(message: String) -> PipelineError {
    PipelineError::Invalid(message)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flags_defaults_are_the_librarys() {
        let given_pose = EstimateArgs::default().options(false);
        assert_eq!(given_pose, PipelineOptions { stages: Stages::all(), ..PipelineOptions::default() });
        assert_eq!(EstimateArgs::default().options(true).stages, Stages::from_coarse());
        let adapted = EstimateArgs::default().options(false);
        assert_eq!(adapted.refine.step_adaptation, Some(refine::StepAdaptation::default()), "on by default");
        assert_eq!(adapted.refine.phases.iter().map(|p| p.iterations).sum::<u32>(), crate::REFINE_ITERATIONS);
        let fixed = EstimateArgs { step_adaptation: false, iters: 30, ..EstimateArgs::default() }.options(false);
        assert_eq!(fixed.refine.step_adaptation, None);
        assert_eq!(fixed.refine.phases.iter().map(|p| p.iterations).sum::<u32>(), 30);
        assert_eq!(adapted.refine.max_native_render_side, refine::MAX_NATIVE_RENDER_SIDE);
        let never = RunCommand::parse_args(["--dataset", "d", "--models", "m", "--out", "o.csv", "--native-render-side", "0"].map(String::from)).unwrap();
        assert_eq!(never.run.estimate.options(false).refine.max_native_render_side, 0);
        assert_eq!(adapted.refine.loss.silhouette_weight, crate::SILHOUETTE_WEIGHT);
        let run = |flags: &[&str]| {
            let args = ["--dataset", "d", "--models", "m", "--out", "o.csv"].iter().chain(flags);
            RunCommand::parse_args(args.map(|s| s.to_string()))
        };
        let weighted = run(&["--silhouette-weight", "2.5"]).unwrap();
        assert_eq!(weighted.run.estimate.options(false).refine.loss.silhouette_weight, 2.5);
        for bad in ["-1", "nan", "inf", "heavy"] {
            let flag = format!("--silhouette-weight={bad}");
            let err = run(&[flag.as_str()]).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains("--silhouette-weight"), "{bad}: {err}");
        }
        assert_eq!(adapted.refined_starts, crate::REFINED_STARTS);
        assert_eq!(run(&["--refined-starts", "3"]).unwrap().run.estimate.options(true).refined_starts, 3);
        for bad in ["0", "65", "two"] {
            let flag = format!("--refined-starts={bad}");
            let err = run(&[flag.as_str()]).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains("--refined-starts"), "{bad}: {err}");
        }
        assert_eq!(adapted.confident_lead, Some(crate::CONFIDENT_LEAD));
        let lead = |value: &str| run(&[format!("--confident-lead={value}").as_str()]).map(|c| c.run.estimate.options(true).confident_lead);
        assert_eq!((lead("0.1").unwrap(), lead("off").unwrap()), (Some(0.1), None));
        for bad in ["-0.1", "nan", "inf", "none"] {
            let err = lead(bad).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains("--confident-lead") && err.contains("off"), "{bad}: {err}");
        }
        assert_eq!(adapted.race, crate::RACE);
        let race = |value: &str| run(&[format!("--race-iterations={value}").as_str()]).map(|c| c.run.estimate.options(true).race);
        let ten = crate::Race { iterations: 10, margin: crate::RACE_MARGIN };
        assert_eq!((race("10").unwrap(), race("off").unwrap()), (Some(ten), None));
        for bad in ["-1", "2.5", "none"] {
            let err = race(bad).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains("--race-iterations") && err.contains("off"), "{bad}: {err}");
        }
        let margin = |args: &[&str]| run(args).unwrap().run.estimate.options(true).race.map(|race| race.margin);
        assert_eq!(margin(&["--race-iterations", "10", "--race-margin", "0.05"]), Some(0.05));
        assert_eq!(margin(&["--race-margin", "0.05"]), None, "a margin alone is no race");
        assert!(run(&["--race-margin=-0.1"]).err().map(|e| e.to_string()).unwrap_or_default().contains("--race-margin"));
    }

    #[test]
    fn switches_and_boolean_flags_are_told_apart() {
        assert_eq!(RunCommand::is_switch("no-depth"), Some(true));
        assert_eq!(RunCommand::is_switch("filter-downscale"), Some(false));
        assert_eq!(RunCommand::is_switch("iters"), Some(false));
        assert_eq!(RunCommand::is_switch("no-such-flag"), None);
        let off = RunCommand::parse_args(["--dataset", "d", "--models", "m", "--out", "o.csv", "--filter-downscale", "false"].map(String::from)).unwrap();
        let on = RunCommand::parse_args(["--dataset", "d", "--models", "m", "--out", "o.csv"].map(String::from)).unwrap();
        assert!(!off.run.estimate.filter_downscale && on.run.estimate.filter_downscale && on.run.estimate.iters == crate::REFINE_ITERATIONS);
        assert_eq!(RunCommand::is_switch("step-adaptation"), Some(false));
        let fixed = RunCommand::parse_args(["--dataset", "d", "--models", "m", "--out", "o.csv", "--step-adaptation", "false"].map(String::from)).unwrap();
        assert!(!fixed.run.estimate.step_adaptation && on.run.estimate.step_adaptation);
    }

    fn target(scene_id: u32, im_id: u32, obj_id: u32) -> Target {
        Target { scene_id, im_id, obj_id, inst_count: 1 }
    }

    fn images(select: &ImageSelection, targets: &[Target]) -> Vec<ImageKey> {
        images_of(&select.apply(targets.to_vec()).unwrap())
    }

    #[test]
    fn shards_take_every_nth_image_and_together_all_of_them_once() {
        let targets: Vec<Target> = (0..7).flat_map(|im| [target(im % 2, im, 1), target(im % 2, im, 5)]).collect();
        let all = images_of(&targets);
        let shards: Vec<Vec<ImageKey>> =
            (0..3).map(|index| images(&ImageSelection { shard: Some(Shard { index, count: 3 }), ..Default::default() }, &targets)).collect();
        assert_eq!(shards[0], vec![all[0], all[3], all[6]]);
        assert_eq!(shards.iter().map(Vec::len).collect::<Vec<_>>(), [3, 2, 2]);
        let mut joined: Vec<ImageKey> = shards.concat();
        joined.sort_unstable();
        assert_eq!(joined, all);
        // Every target of an image goes with it.
        let kept = ImageSelection { shard: Some(Shard { index: 1, count: 3 }), ..Default::default() }.apply(targets.clone()).unwrap();
        assert_eq!(kept.len(), 4);
    }

    #[test]
    fn image_lists_read_from_text_and_files_and_bad_ones_say_why() {
        assert_eq!("2:773, 2:402,2:402".parse::<ImageList>().unwrap().0.into_iter().collect::<Vec<_>>(), [(2, 402), (2, 773)]);
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), "3:1\n\n2:5,\n").unwrap();
        let listed: ImageList = format!("@{}", file.path().display()).parse().unwrap();
        assert_eq!(listed.0.into_iter().collect::<Vec<_>>(), [(2, 5), (3, 1)]);
        let err = "2:402,2-773".parse::<ImageList>().unwrap_err();
        assert!(err.contains("`2-773` is not SCENE:IM"), "{err}");
        let err = "@/no/such/list".parse::<ImageList>().unwrap_err();
        assert!(err.starts_with("/no/such/list: "), "{err}");
        assert!(",".parse::<ImageList>().unwrap_err().contains("no image given"));
        assert_eq!("1/4".parse::<Shard>().unwrap(), Shard { index: 1, count: 4 });
        assert!("4/4".parse::<Shard>().unwrap_err().contains("I must be below N"));
        assert!("0/0".parse::<Shard>().unwrap_err().contains("N must be at least 1"));
        assert!("1-4".parse::<Shard>().unwrap_err().contains("is not I/N"));
    }

    #[test]
    fn an_image_without_targets_is_refused_by_name() {
        let targets = [target(2, 402, 1), target(2, 773, 1)];
        let select = ImageSelection { images: Some("2:773".parse().unwrap()), ..Default::default() };
        assert_eq!(images(&select, &targets), [(2, 773)]);
        let select = ImageSelection { images: Some("2:773,2:999".parse().unwrap()), ..Default::default() };
        let err = select.apply(targets.to_vec()).unwrap_err().to_string();
        assert!(err.contains("image 2:999 has no target"), "{err}");
    }
}
