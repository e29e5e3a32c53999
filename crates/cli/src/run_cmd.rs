//! `gs2pose run`: GS2POSE over the targets of a BOP split, into a BOP
//! results CSV (resumable), with optional overlays and a JSON-lines log.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use crate::progress::Progress;
use pipeline::{
    CoarseInit, CoarseSource, CoarseStage, CsvPoses, Detections, Estimator, GtNoise, IcpStarts, InitSource, MaskSource, ModelLibrary, ModelUnits, PipelineOptions,
    RunConfig, RunSummary, Stages, TemplateInit, MatchOptions, TemplateOptions,
};

#[derive(Args)]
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
    /// run from the one whose silhouette fits it best.
    #[arg(long, default_value_t = pipeline::DEFAULT_COARSE_STARTS as u32, value_parser = clap::value_parser!(u32).range(1..=64))]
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
    /// Stages after the initial pose: a comma list of align,icp,camera,object,light,realign,
    /// or none. Default: align,icp,camera,object,light,realign from --init coarse (align
    /// fits the PnP translation to the mask's silhouette, realign does it again after
    /// the refiner), else icp,camera,object,light.
    #[arg(long)]
    pub stages: Option<Stages>,
    /// Refiner iterations in all (the reference's 175-iteration schedule
    /// shrunk to this; what the README's tables use).
    #[arg(long, default_value_t = pipeline::REFINE_ITERATIONS, value_parser = clap::value_parser!(u32).range(1..))]
    pub iters: u32,
    /// Multiplies the refiner's translation learning rates (1: the reference's
    /// 0.005/0.01/0.01/0.01 read as metres per step, which let translations
    /// run off on real frames).
    #[arg(long, default_value_t = pipeline::TRANSLATION_LR_SCALE)]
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
    /// Ignore depth images (RGB-only: no GS-ICP, no depth loss).
    #[arg(long)]
    pub no_depth: bool,
    /// GS-ICP's starts besides the initial pose: `init` (none), or a comma
    /// list of `translation` (the first stage moves only the translation)
    /// and `turn:DEG` (the start turned by DEG about each object axis, both
    /// ways). The registration that best fits mask and depth is kept.
    #[arg(long, default_value = "translation,turn:20")]
    pub icp_starts: IcpStarts,
    /// Where GS-light learns the SH colours: `object` (through the object
    /// refiner's phases, f_rest lr 0.01) or `reference` (the reference
    /// code's last 15 of 175 iterations, f_rest lr 0.001).
    #[arg(long, default_value_t = pipeline::LIGHT_SCHEDULE)]
    pub light_schedule: pipeline::LightSchedule,
    /// Leave the other annotated objects' masks out of the refiner's loss too
    /// (they are always left out of the silhouette fits): the object may extend
    /// under them unpunished. Off by default (README: no gain on the demo).
    #[arg(long)]
    pub refine_occluders: bool,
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

pub fn run(args: &RunArgs) -> Result<RunSummary> {
    let dataset = bop::Dataset::open(&args.dataset)?;
    let mut targets = match &args.targets {
        Some(path) => bop::read_targets(path)?,
        None => dataset.targets_bop19()?,
    };
    if let Some(objects) = &args.objects {
        targets.retain(|t| objects.contains(&t.obj_id));
    }
    if let Some(max) = args.max_images {
        let mut images: Vec<(u32, u32)> = targets.iter().map(|t| (t.scene_id, t.im_id)).collect();
        images.sort_unstable();
        images.dedup();
        images.truncate(max);
        targets.retain(|t| images.binary_search(&(t.scene_id, t.im_id)).is_ok());
    }
    if targets.is_empty() {
        bail!("no target left to run (check --targets, --objects, --max-images)");
    }
    let init = parse_init(args)?;
    let masks = match args.masks.as_str() {
        "mask_visib" => MaskSource::MaskVisib,
        "gt-render" => MaskSource::GtRender,
        other => match other.strip_prefix("detections:") {
            Some(path) => MaskSource::Detections(Detections::read(path.as_ref())?),
            None => bail!("--masks must be mask_visib, gt-render or detections:FILE, got `{other}`"),
        },
    };
    let stages = args.stages.unwrap_or(if matches!(init, InitSource::Coarse(_)) { Stages::from_coarse() } else { Stages::all() });
    let mut options = PipelineOptions { stages, ..PipelineOptions::with_translation_lr_scale(args.translation_lr_scale) }.with_refine_iterations(args.iters);
    options.refine.max_crop_side = args.crop_side;
    options.refine.filter_downscaled = args.filter_downscale;
    options.icp_starts = args.icp_starts.clone();
    options.refine_occluders = args.refine_occluders;
    options.refine = options.refine.with_light_schedule(args.light_schedule);

    let ctx = render::GpuContext::new()?;
    eprintln!("run: {} targets on {}; stages {}, init {}", targets.len(), ctx.describe(), stages, args.init);
    let mut estimator = Estimator::new(ctx);
    let mut models = ModelLibrary::new(&args.models, args.model_units);
    let mut config = RunConfig {
        split: args.split.clone(),
        targets,
        init,
        masks,
        use_depth: !args.no_depth,
        options,
        out_csv: args.out.clone(),
        vis_dir: args.vis.clone(),
        log: args.log.clone(),
    };
    let bar = Progress::new("run", "images", Some(1));
    let summary = pipeline::run_dataset(&dataset, &mut models, &mut estimator, &mut config, |p| {
        if let Some(note) = &p.note {
            bar.note(note);
        }
        bar.update(p.images_done as u64, p.images_total as u64, &format!("{} ok, {} failed", p.instances_ok, p.instances_failed));
    })
    .with_context(|| format!("run over {} stopped; finished images are in {}", args.dataset.display(), args.out.display()))?;
    bar.finish();
    const SHOWN_FAILURES: usize = 5;
    for (key, reason) in summary.failures.iter().take(SHOWN_FAILURES) {
        eprintln!("failed: scene {} image {} object {} instance {}: {reason}", key.scene_id, key.im_id, key.obj_id, key.instance);
    }
    if summary.failures.len() > SHOWN_FAILURES {
        eprintln!("failed: … and {} more", summary.failures.len() - SHOWN_FAILURES);
    }
    eprintln!(
        "run: {} images ({} already done), {} instances estimated, {} failed{}, {:.1} s; results in {}",
        summary.images,
        summary.images_resumed,
        summary.instances_ok,
        summary.instances_failed,
        args.log.as_ref().map_or(String::new(), |p| format!(" (reasons in {})", p.display())),
        summary.seconds,
        args.out.display()
    );
    Ok(summary)
}

fn parse_init(args: &RunArgs) -> Result<InitSource> {
    let text = args.init.as_str();
    if text == "coarse" {
        return Ok(InitSource::Coarse(Box::new(coarse_stage(args)?)));
    }
    if let Some(noise) = text.strip_prefix("gt-noise:") {
        return Ok(InitSource::GtNoise(noise.parse::<GtNoise>().map_err(anyhow::Error::msg).context("--init gt-noise")?));
    }
    if let Some(path) = text.strip_prefix("csv:") {
        return Ok(InitSource::Csv(CsvPoses::read(path.as_ref())?));
    }
    bail!("--init must be coarse, gt-noise:ROT_DEG,TRANS_MM[,SEED] or csv:FILE, got `{text}`")
}

/// The coarse stage `--coarse`, `--coarse-model`, `--coarse-starts` and
/// `--template-*` ask for.
pub fn coarse_stage(args: &RunArgs) -> Result<CoarseStage> {
    let posenet = match (args.coarse, &args.coarse_model) {
        (CoarseSource::Templates, _) => None,
        (_, Some(path)) => Some(CoarseInit::load(path)?),
        (_, None) => bail!("--coarse {} needs --coarse-model FILE.onnx", if args.coarse == CoarseSource::Both { "both" } else { "posenet" }),
    };
    let templates = (args.coarse != CoarseSource::Posenet).then(|| {
        let options = TemplateOptions { views: args.template_views, in_plane_turns: args.template_turns, ..TemplateOptions::default() };
        TemplateInit::new(options, MatchOptions::default())
    });
    Ok(CoarseStage { posenet, templates, starts: args.coarse_starts as usize })
}
