//! `gs2pose nocs-data`: Pose-Unet training crops, a thin shell over
//! `synth::generate_nocs_data` (synthetic frames from meshes) and
//! `synth::generate_real_nocs_data` (real posed BOP frames, `--dataset`);
//! it adds `manifest.json` (`synth::NocsDataManifest`) beside the crops.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use crate::progress::Progress;

#[derive(Args)]
pub struct NocsDataArgs {
    /// A BOP models folder (obj_NNNNNN.ply and models_info.json): crops of
    /// synthetic frames drawn from these meshes; with --dataset, the meshes
    /// that give the masks and NOCS (default: the dataset's models/).
    #[arg(long, required_unless_present = "dataset")]
    models: Option<PathBuf>,
    /// A BOP dataset folder instead: crops of its real frames at their
    /// ground-truth poses, NOCS from the meshes.
    #[arg(long, conflicts_with_all = ["samples", "light_variation", "no_randomise", "randomise_strength", "background"])]
    dataset: Option<PathBuf>,
    /// With --dataset: the split to read.
    #[arg(long, default_value = "test", requires = "dataset")]
    split: String,
    /// With --dataset: only these frames (a JSON list of {"scene_id", "im_id"}
    /// or a BOP targets file).
    #[arg(long, requires = "dataset")]
    frames: Option<PathBuf>,
    /// With --dataset: never these frames (the same formats): the frames kept
    /// out of training to measure generalisation.
    #[arg(long, requires = "dataset")]
    exclude_frames: Option<PathBuf>,
    /// With --dataset: crops per instance, the first at the visible box and
    /// the others with the box shifted (±10 %) and scaled (0.85–1.15) at random.
    #[arg(long, default_value_t = 1, requires = "dataset")]
    copies: usize,
    /// The folder to write (rgb/, mask/, nocs/, samples.csv, manifest.json).
    #[arg(long)]
    out: PathBuf,
    /// Objects to make crops of, e.g. 1,5,6; the other models become clutter.
    /// Default: every object of models_info.json.
    #[arg(long, value_delimiter = ',')]
    objects: Vec<u32>,
    /// Crops per object (synthetic frames).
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
    /// Random seed: of the synthetic scenes, or with --dataset of the box jitter.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Synthetic frames: 0 = the same light in every frame, 1 = the strongest changes.
    #[arg(long, default_value_t = 0.8)]
    light_variation: f32,
    /// Synthetic crops exactly as rendered: no box jitter, background
    /// texture, occluders, mask noise, colour change, blur, noise or JPEG.
    #[arg(long, conflicts_with_all = ["randomise_strength", "background"])]
    no_randomise: bool,
    /// Synthetic crops: a factor on the probability of every randomisation,
    /// 0 (none) to 1 (the defaults of synth::CropRandomisation).
    #[arg(long, default_value_t = 1.0)]
    randomise_strength: f64,
    /// Synthetic crops: what the net sees around the object: `random` (the
    /// scene, its background plane often replaced by a procedural texture)
    /// or `blank` (black outside the noisy input mask).
    #[arg(long, value_enum, default_value_t = Background::Random)]
    background: Background,
}

/// `--background`: synth::CropBackground.
#[derive(Clone, Copy, ValueEnum)]
enum Background {
    Random,
    Blank,
}

pub fn run(args: &NocsDataArgs) -> Result<()> {
    let (summary, manifest) = match (&args.dataset, &args.models) {
        (Some(dataset), _) => real(args, dataset)?,
        (None, Some(models)) => synthetic(args, models)?,
        (None, None) => anyhow::bail!("nocs-data needs --models or --dataset"),
    };
    manifest.write(&args.out)?;
    let per_object: Vec<String> = summary.samples.iter().map(|(id, n)| format!("{id}: {n}")).collect();
    eprintln!("nocs-data: {} frames, crops per object {{{}}} in {}", summary.frames, per_object.join(", "), args.out.display());
    Ok(())
}

/// The crops written and their manifest.
type Written = (synth::NocsDataSummary, synth::NocsDataManifest);

fn real(args: &NocsDataArgs, dataset_dir: &Path) -> Result<Written> {
    let dataset = bop::Dataset::open(dataset_dir).with_context(|| format!("opening the BOP dataset {}", dataset_dir.display()))?;
    let list = |path: &Option<PathBuf>| -> Result<Option<BTreeSet<bop::FrameId>>> {
        Ok(path.as_deref().map(recon::read_frame_list_all).transpose()?.map(|frames| frames.into_iter().collect()))
    };
    let config = synth::RealNocsConfig {
        split: args.split.clone(),
        models_dir: args.models.clone(),
        objects: args.objects.clone(),
        frames: list(&args.frames)?,
        exclude: list(&args.exclude_frames)?.unwrap_or_default(),
        size: args.size,
        crop_scale: args.crop_scale,
        min_visib_fract: args.min_visib_fract,
        copies: args.copies,
        seed: args.seed,
        out_dir: args.out.clone(),
    };
    let bar = Progress::new("nocs-data", "frames", None);
    let summary = synth::generate_real_nocs_data(&dataset, &config, |done, total| bar.update(done as u64, total as u64, ""))
    .with_context(|| format!("writing NOCS crops of {} to {}", dataset_dir.display(), args.out.display()))?;
    bar.finish();
    let manifest = synth::NocsDataManifest::real(dataset_dir, &config, &summary, command_line());
    Ok((summary, manifest))
}

fn synthetic(args: &NocsDataArgs, models: &Path) -> Result<Written> {
    let scene = synth::SynthConfig { objects: args.objects.clone(), seed: args.seed, light_variation: args.light_variation, ..synth::SynthConfig::new(models, &args.out) };
    let background = match args.background {
        Background::Random => synth::CropBackground::Random,
        Background::Blank => synth::CropBackground::Blank,
    };
    let strength = if args.no_randomise { 0.0 } else { args.randomise_strength };
    let randomise = if args.no_randomise {
        synth::CropRandomisation::off()
    } else {
        synth::CropRandomisation { background, ..Default::default() }.scaled(strength)?
    };
    let config = synth::NocsDataConfig {
        scene,
        samples_per_object: args.samples,
        size: args.size,
        crop_scale: args.crop_scale,
        min_visib_fract: args.min_visib_fract,
        randomise,
    };
    let bar = Progress::new("nocs-data", "frames at most", None);
    let summary = synth::generate_nocs_data(&config, |done, budget| bar.update(done as u64, budget as u64, ""))
    .with_context(|| format!("writing NOCS crops to {}", args.out.display()))?;
    bar.finish();
    let manifest = synth::NocsDataManifest::synthetic(&config, strength, &summary, command_line());
    Ok((summary, manifest))
}

/// This process's command line as a shell would take it back.
fn command_line() -> String {
    std::env::args_os().map(|arg| shell_quote(&arg.to_string_lossy())).collect::<Vec<_>>().join(" ")
}

/// `arg` as is where a POSIX shell reads it back unchanged, else in single
/// quotes (a quote inside becomes `'\''`).
fn shell_quote(arg: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "_-+=/.,:@%".contains(c);
    if !arg.is_empty() && arg.chars().all(plain) {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', "'\\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::shell_quote;

    #[test]
    fn arguments_a_shell_would_split_or_expand_are_quoted() {
        assert_eq!(shell_quote("--objects"), "--objects");
        assert_eq!(shell_quote("1,5"), "1,5");
        assert_eq!(shell_quote("/data/lm o/models"), "'/data/lm o/models'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote("$HOME*"), "'$HOME*'");
    }
}
