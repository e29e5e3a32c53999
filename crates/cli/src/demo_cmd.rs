//! `gs2pose demo`: the README's main command. Runs the pipeline on the real
//! LM-O frames and 3DGS models shipped in `assets/` (the coarse pose from
//! the models' template banks, no trained net), prints the BOP scores and
//! says where the overlays are.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use eval::Metric;

use crate::eval_cmd::EvalArgs;
use crate::run_cmd::RunArgs;

#[derive(Args)]
pub struct DemoArgs {
    /// The shipped data: lmo/ (a BOP dataset), models/lmo/ (3DGS, mm; their
    /// template banks are built there at the first run).
    #[arg(long, default_value = "assets")]
    assets: PathBuf,
    /// Results, logs and overlays go here (replaced).
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Refiner iterations per target (the reference's 175-iteration schedule
    /// shrunk to this).
    #[arg(long, default_value_t = pipeline::REFINE_ITERATIONS, value_parser = clap::value_parser!(u32).range(1..))]
    iters: u32,
    /// Longer side of the refiner's crop, pixels (at 64 the smallest LM-O
    /// objects, ape and duck, get ≈ 40 px crops and refine worse).
    #[arg(long, default_value_t = 128)]
    crop_side: u32,
}

pub fn run(args: &DemoArgs) -> Result<()> {
    let dataset = args.assets.join("lmo");
    if args.out.exists() {
        std::fs::remove_dir_all(&args.out).with_context(|| format!("clearing {}", args.out.display()))?;
    }
    let passes = [
        ("full pipeline from the template hypotheses", "coarse", "pipeline_coarse"),
        ("refiner from GT + 10°/10 mm", "gt-noise:10,10,0", "refine_gt_noise"),
    ];
    for (title, init, name) in passes {
        eprintln!("\n== {title} (--init {init}) ==");
        let csv = args.out.join(format!("gs2pose-{name}_lmo-test.csv"));
        let run = RunArgs {
            dataset: dataset.clone(),
            split: "test".into(),
            targets: None,
            objects: None,
            max_images: None,
            models: args.assets.join("models/lmo"),
            model_units: pipeline::ModelUnits::Millimetres,
            coarse_model: None,
            coarse: pipeline::CoarseSource::Templates,
            coarse_starts: pipeline::DEFAULT_COARSE_STARTS as u32,
            template_views: pipeline::TemplateOptions::default().views,
            template_turns: pipeline::TemplateOptions::default().in_plane_turns,
            init: init.into(),
            masks: "mask_visib".into(),
            stages: None,
            iters: args.iters,
            crop_side: args.crop_side,
            filter_downscale: true,
            translation_lr_scale: pipeline::TRANSLATION_LR_SCALE,
            no_depth: false,
            icp_starts: pipeline::PipelineOptions::default().icp_starts,
            light_schedule: pipeline::LIGHT_SCHEDULE,
            refine_occluders: false,
            vis: Some(args.out.join(format!("vis_{name}"))),
            log: Some(args.out.join(format!("{name}.jsonl"))),
            out: csv.clone(),
        };
        crate::run_cmd::run(&run)?;
        let eval = EvalArgs {
            dataset: dataset.clone(),
            results: csv,
            split: "test".into(),
            targets: None,
            metrics: vec![Metric::Ad, Metric::Rete, Metric::Mssd, Metric::Mspd],
            json: Some(args.out.join(format!("{name}_scores.json"))),
        };
        crate::eval_cmd::run(&eval)?;
        eprintln!("overlays (start red, estimate green): {}", args.out.join(format!("vis_{name}")).display());
    }
    Ok(())
}
