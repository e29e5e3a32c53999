//! `gs2pose reconstruct`: a 3DGS model of one BOP object, from views of its
//! mesh (`--from-mesh`) or from its real posed frames, saved as an INRIA PLY
//! in the BOP model's frame and millimetres, with a held-out report.

use std::path::PathBuf;

use anyhow::Context;
use crate::progress::Progress;
use recon::{FrameViewOptions, MeshViewOptions, ReconOptions, ViewSampling};

#[derive(clap::Args)]
pub struct ReconstructArgs {
    /// BOP dataset root (holds models/ and the splits).
    #[arg(long)]
    dataset: PathBuf,
    #[arg(long)]
    obj_id: u32,
    /// The PLY to write (millimetres); the grid PNG and the JSON report go beside it.
    #[arg(long)]
    out: PathBuf,
    /// Train on views of the BOP mesh instead of real frames.
    #[arg(long)]
    from_mesh: bool,
    #[arg(long, default_value_t = 3000)]
    iters: usize,
    /// Real frames: use every k-th qualifying frame.
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Hold out every k-th view for the report (0: none).
    #[arg(long, default_value_t = 8)]
    held_out: usize,
    /// Real frames: hold out exactly the frames of this JSON file (the
    /// formats of --frames) instead of every k-th view; each must show the
    /// object with at least --visib-min, and none of them is trained on.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["from_mesh", "held_out"])]
    held_out_frames: Option<PathBuf>,
    /// Real frames: minimum BOP visib_fract.
    #[arg(long, default_value_t = 0.9)]
    visib_min: f64,
    /// Real frames: the split to read.
    #[arg(long, default_value = "test")]
    split: String,
    /// Real frames: use only the frames of this JSON file, a list
    /// `[{"scene_id": 2, "im_id": 3}, ...]` or a BOP targets file such as
    /// test_targets_bop19.json (its entries of --obj-id). --visib-min and
    /// --every still apply to them.
    #[arg(long, value_name = "FILE", conflicts_with = "from_mesh")]
    frames: Option<PathBuf>,
    /// Mesh views: number of viewpoints on the sphere.
    #[arg(long, default_value_t = 100)]
    views: usize,
    /// Mesh views: "auto" samples the object as finely as the frames of
    /// --split do (the median focal length over distance of its GT poses),
    /// the crop as large as that needs; N: square crops of N pixels. A model
    /// trained on coarser pixels than it is fitted to has shrunken
    /// silhouettes there (and on finer ones, grown).
    #[arg(long, default_value = "auto", value_parser = parse_crop)]
    crop: Crop,
    /// Gaussians sampled on the mesh surface to start from.
    #[arg(long, default_value_t = 5000)]
    init_gaussians: usize,
    /// Weight of the isotropic-scale penalty (the GS2POSE reference uses 10).
    #[arg(long, default_value_t = 0.0)]
    isotropic_weight: f32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Clone, Copy)]
enum Crop {
    Auto,
    Pixels(u32),
}

fn parse_crop(text: &str) -> Result<Crop, String> {
    match text {
        "auto" => Ok(Crop::Auto),
        _ => match text.parse::<u32>() {
            Ok(n) if n >= 8 => Ok(Crop::Pixels(n)),
            _ => Err(format!("expected \"auto\" or a crop size of at least 8 pixels, got {text:?}")),
        },
    }
}

pub fn run(args: &ReconstructArgs) -> anyhow::Result<()> {
    let dataset = bop::Dataset::open(&args.dataset)?;
    let mesh = dataset.model(args.obj_id)?;
    let (train, held_out, mesh_views) = if args.from_mesh {
        let sampling = match args.crop {
            Crop::Pixels(n) => ViewSampling::Crop(n),
            Crop::Auto => {
                let s = recon::frame_sampling(&dataset, args.obj_id, &args.split)
                    .context("--crop auto measures the sampling of the object's frames; give --crop N instead")?;
                eprintln!("--crop auto: the frames of split {} sample object {} at {:.3} px/mm", args.split, args.obj_id, s / 1000.0);
                ViewSampling::PixelsPerMetre(s)
            }
        };
        let options = MeshViewOptions { views: args.views, sampling, seed: args.seed, ..Default::default() };
        let source = dataset.root().join("models");
        let views = recon::mesh_views(&mesh, &source, &options)?;
        // How finely the views sampled the object: the pixel its edges are tuned to.
        let camera = &views.first().context("no mesh views (--views 0)")?.camera;
        let record = serde_json::json!({
            "crop_px": camera.width,
            "focal_px": camera.intrinsics.fx,
            "pixels_per_mm": camera.intrinsics.fx / (1000.0 * options.distance_m),
        });
        let (train, held_out) = recon::split_held_out(views, args.held_out);
        (train, held_out, Some(record))
    } else {
        let frames = args.frames.as_deref().map(|path| recon::read_frame_list(path, args.obj_id)).transpose()?;
        let options = FrameViewOptions {
            split: args.split.clone(),
            visib_min: args.visib_min,
            every: args.every,
            frames,
            ..Default::default()
        };
        let context = || match &args.frames {
            Some(path) => format!("the frames listed in {}", path.display()),
            None => format!("the frames of split {}", args.split),
        };
        let (train, held_out) = match &args.held_out_frames {
            Some(path) => {
                let held_out = recon::read_frame_list(path, args.obj_id)?;
                recon::frame_views_holding_out(&dataset, args.obj_id, &options, &held_out)
                    .with_context(|| format!("{}, holding out those of {}", context(), path.display()))?
            }
            None => recon::split_held_out(recon::frame_views(&dataset, args.obj_id, &options).with_context(context)?, args.held_out),
        };
        (train, held_out, None)
    };
    eprintln!("{} training views, {} held out", train.len(), held_out.len());
    let init = recon::init_from_mesh(&mesh, args.init_gaussians, 3, args.seed)?;
    let options =
        ReconOptions { seed: args.seed, isotropic_weight: args.isotropic_weight, ..ReconOptions::new(args.iters) };

    let ctx = render::GpuContext::new()?;
    let bar = Progress::new("reconstruct", "iterations", None);
    let (model, report) = recon::reconstruct_on(&ctx, &train, init, &options, |p| {
        let psnr = p.psnr.map_or(String::new(), |v| format!(" PSNR {v:.1} dB"));
        bar.update(p.iteration as u64, args.iters as u64, &format!("loss {:.4}{psnr} {} Gaussians", p.loss, p.gaussians));
    })?;
    bar.finish();

    model.clone().rescaled(1000.0).save_ply(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    let (evaluation, renders) = recon::evaluate(&ctx, &model, &held_out)?;
    recon::write_grid(&args.out.with_extension("held_out.png"), &held_out, &renders)?;
    let mut summary = serde_json::json!({ "training": report, "held_out": evaluation });
    if let Some(record) = mesh_views {
        summary["mesh_views"] = record;
    }
    recon::write_json(&args.out.with_extension("json"), &summary)?;
    eprintln!(
        "{} Gaussians; held out: masked PSNR {:.2} dB, SSIM {:.3}, IoU {:.3}; {:.1} s ({:.2} it/s)",
        model.len(),
        evaluation.mean.masked_psnr,
        evaluation.mean.ssim,
        evaluation.mean.silhouette_iou,
        report.wall_seconds,
        report.iterations_per_second
    );
    Ok(())
}
