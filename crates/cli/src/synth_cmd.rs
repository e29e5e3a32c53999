//! `gs2pose synth` and `gs2pose masks`: thin shells over the `synth` crate.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use crate::progress::Progress;

#[derive(Args)]
pub struct SynthArgs {
    /// A BOP models folder (obj_NNNNNN.ply and models_info.json).
    #[arg(long)]
    models: PathBuf,
    /// The dataset folder to write.
    #[arg(long)]
    out: PathBuf,
    /// Annotated objects, e.g. 1,5,6; the other models become clutter.
    /// Default: every object of models_info.json.
    #[arg(long, value_delimiter = ',')]
    objects: Vec<u32>,
    #[arg(long, default_value_t = 1)]
    scenes: u32,
    /// Frames per scene.
    #[arg(long, default_value_t = 10)]
    frames: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// 0 = the same light in every frame, 1 = the strongest changes.
    #[arg(long, default_value_t = 0.5)]
    light_variation: f32,
    /// Image size; the camera is LM-O's, resampled to it.
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Unannotated clutter objects per frame (about half in front of an annotated one).
    #[arg(long, default_value_t = 3)]
    clutter: u32,
    /// Camera distance range "MIN,MAX" in millimetres [default: LM-O's 350,1500].
    #[arg(long)]
    distance_mm: Option<String>,
    /// Also write an overlay PNG per frame into this folder (masks tinted, boxes outlined).
    #[arg(long)]
    vis: Option<PathBuf>,
}

#[derive(Args)]
pub struct MasksArgs {
    /// A BOP dataset folder.
    #[arg(long)]
    dataset: PathBuf,
    #[arg(long, default_value = "test")]
    split: String,
    /// Also write an overlay PNG per frame into this folder (masks tinted, boxes outlined).
    #[arg(long)]
    vis: Option<PathBuf>,
}

pub fn run_synth(args: &SynthArgs) -> Result<()> {
    let mut config = synth::SynthConfig {
        objects: args.objects.clone(),
        scenes: args.scenes,
        frames_per_scene: args.frames,
        seed: args.seed,
        light_variation: args.light_variation,
        camera: synth::lmo_camera(args.width, args.height),
        clutter_per_frame: args.clutter,
        ..synth::SynthConfig::new(&args.models, &args.out)
    };
    if let Some(range) = &args.distance_mm {
        let [lo, hi] = crate::parse::numbers::<2>(range, "--distance-mm")?;
        config.poses.distance_m = [lo * 1e-3, hi * 1e-3];
    }
    let bar = frame_bar("synth");
    let summary = synth::generate(&config, |done, total| advance(&bar, done, total))?;
    bar.finish();
    eprintln!("synth: {} frames, {} annotated instances in {}", summary.frames, summary.instances, args.out.display());
    if let Some(vis) = &args.vis {
        write_overlays(&bop::Dataset::open(&args.out)?, &config.split, vis)?;
    }
    Ok(())
}

pub fn run_masks(args: &MasksArgs) -> Result<()> {
    let dataset = bop::Dataset::open(&args.dataset)?;
    let bar = frame_bar("masks");
    let summary = synth::compute_masks(&dataset, &args.split, |done, total| advance(&bar, done, total))
        .with_context(|| format!("computing masks of {} ({})", args.dataset.display(), args.split))?;
    bar.finish();
    eprintln!(
        "masks: {} instances in {} frames ({} with depth; the others know only the annotated occluders)",
        summary.instances, summary.frames, summary.frames_with_depth
    );
    if let Some(vis) = &args.vis {
        write_overlays(&dataset, &args.split, vis)?;
    }
    Ok(())
}

fn write_overlays(dataset: &bop::Dataset, split: &str, vis: &Path) -> Result<()> {
    let bar = frame_bar("overlays");
    let written = synth::write_overlays(dataset, split, vis, |done, total| advance(&bar, done, total))
        .with_context(|| format!("drawing overlays into {}", vis.display()))?;
    bar.finish();
    eprintln!("overlays: {written} images in {}", vis.display());
    Ok(())
}

fn frame_bar(name: &'static str) -> Progress {
    Progress::new(name, "frames", None)
}

fn advance(bar: &Progress, done: usize, total: usize) {
    bar.update(done as u64, total as u64, "");
}
