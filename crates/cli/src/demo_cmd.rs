//! `gs2pose demo`: the README's main command. Runs the pipeline on the real
//! LM-O frames and 3DGS models shipped in `assets/` (the coarse pose from
//! the models' template banks, no trained net), prints the BOP scores and
//! says where the overlays are.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use eval::Metric;

use crate::eval_cmd::EvalArgs;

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
        let path = |p: PathBuf| p.to_string_lossy().into_owned();
        // `gs2pose run`'s own parser, so that every other option is its default.
        let flags = [
            ("--dataset", path(dataset.clone())),
            ("--models", path(args.assets.join("models/lmo"))),
            ("--init", init.into()),
            ("--masks", "mask_visib".into()),
            ("--iters", args.iters.to_string()),
            ("--crop-side", args.crop_side.to_string()),
            ("--vis", path(args.out.join(format!("vis_{name}")))),
            ("--log", path(args.out.join(format!("{name}.jsonl")))),
            ("--out", path(csv.clone())),
        ];
        let run = pipeline::RunCommand::parse_args(flags.into_iter().flat_map(|(flag, value)| [flag.to_owned(), value]))?.run;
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
