//! `gs2pose convert`: a 3DGS PLY in other units or with fewer SH bands
//! (e.g. a reconstruction cut to SH degree 1 to ship it small).

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use splat::GaussianModel;

#[derive(Args)]
pub struct ConvertArgs {
    /// 3DGS model in the INRIA PLY layout.
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Keep SH bands up to this degree (0-3).
    #[arg(long)]
    sh_degree: Option<u32>,
    /// Multiply lengths by this (0.001: millimetres to metres).
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
}

pub fn run(args: &ConvertArgs) -> Result<()> {
    if !(args.scale.is_finite() && args.scale > 0.0) {
        bail!("--scale must be a positive number, got {}", args.scale);
    }
    let mut model = GaussianModel::load_ply(&args.model)?.rescaled(args.scale);
    if let Some(degree) = args.sh_degree {
        if degree > 3 {
            bail!("--sh-degree must be 0 to 3, got {degree}");
        }
        model = model.truncated_sh(degree);
    }
    model.save_ply(&args.out)?;
    eprintln!("convert: {} Gaussians, SH degree {} → {}", model.len(), model.sh_degree, args.out.display());
    Ok(())
}
