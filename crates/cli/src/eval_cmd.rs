//! `gs2pose eval`: scores a BOP results CSV the way bop_toolkit does and
//! prints the table (optionally writes the JSON).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use eval::{EvalOptions, Metric};

#[derive(Args)]
pub struct EvalArgs {
    /// BOP dataset folder (models/, models_eval/, the split folder, test_targets_bop19.json).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Results CSV: scene_id,im_id,obj_id,score,R,t,time with t in millimetres.
    #[arg(long)]
    pub results: PathBuf,
    /// Split folder of the dataset.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Targets file [default: DATASET/test_targets_bop19.json].
    #[arg(long)]
    pub targets: Option<PathBuf>,
    /// Comma-separated metrics: ad (ADD/ADD-S at 0.1·d), rete (re5,
    /// re5_te1cm), mssd (mssd at 0.2·d, ar_mssd), mspd (mspd at 10 px,
    /// ar_mspd), vsd (ar_vsd; skipped where the split has no depth images).
    /// ar, the BOP19 average recall, needs mssd, mspd and vsd.
    #[arg(long, value_delimiter = ',', default_value = "ad,rete,mssd,mspd,vsd")]
    pub metrics: Vec<Metric>,
    /// Also write the scores as JSON: {"overall": {...}, "objects": {"1": {...}, ...}},
    /// each with n (ground-truth instances) and the recalls computed.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: &EvalArgs) -> Result<eval::Report> {
    let dataset = bop::Dataset::open(&args.dataset)?;
    let split = dataset.split(&args.split)?;
    let targets = match &args.targets {
        Some(path) => eval::read_targets(path)?,
        None => dataset.targets_bop19()?,
    };
    let results = bop::read_results(&args.results)?;
    let options = EvalOptions::bop19(&args.metrics);
    let report = eval::evaluate(&dataset, &split, &results, &targets, &options)
        .context("evaluation failed")?;
    print!("{report}");
    if let Some(path) = &args.json {
        report.write_json(path)?;
        eprintln!("eval: scores written to {}", path.display());
    }
    Ok(report)
}
