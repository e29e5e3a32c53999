//! `gs2pose nocs-data`: Pose-Unet training crops, a thin shell over
//! `synth::generate_nocs_data`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Args)]
pub struct NocsDataArgs {
    /// A BOP models folder (obj_NNNNNN.ply and models_info.json).
    #[arg(long)]
    models: PathBuf,
    /// The folder to write (rgb/, mask/, nocs/, samples.csv).
    #[arg(long)]
    out: PathBuf,
    /// Objects to make crops of, e.g. 1,5,6; the other models become clutter.
    /// Default: every object of models_info.json.
    #[arg(long, value_delimiter = ',')]
    objects: Vec<u32>,
    /// Crops per object.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Side of the square crops, pixels (the net's input size).
    #[arg(long, default_value_t = 64)]
    size: u32,
    /// Crop side over the larger side of the object's visible box.
    #[arg(long, default_value_t = 1.2)]
    crop_scale: f64,
    /// Objects less visible than this in a frame give no crop there.
    #[arg(long, default_value_t = 0.3)]
    min_visib_fract: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// 0 = the same light in every frame, 1 = the strongest changes.
    #[arg(long, default_value_t = 0.8)]
    light_variation: f32,
}

pub fn run(args: &NocsDataArgs) -> Result<()> {
    let scene = synth::SynthConfig { objects: args.objects.clone(), seed: args.seed, light_variation: args.light_variation, ..synth::SynthConfig::new(&args.models, &args.out) };
    let config = synth::NocsDataConfig { scene, samples_per_object: args.samples, size: args.size, crop_scale: args.crop_scale, min_visib_fract: args.min_visib_fract };
    let bar = ProgressBar::new(0);
    if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} frames at most, {eta} left") {
        bar.set_style(style);
    }
    let summary = synth::generate_nocs_data(&config, |done, budget| {
        bar.set_length(budget as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("writing NOCS crops to {}", args.out.display()))?;
    bar.finish_and_clear();
    let per_object: Vec<String> = summary.samples.iter().map(|(id, n)| format!("{id}: {n}")).collect();
    eprintln!("nocs-data: {} frames, crops per object {{{}}} in {}", summary.frames, per_object.join(", "), args.out.display());
    Ok(())
}
