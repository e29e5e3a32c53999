//! `gs2pose templates`: renders the template bank of each 3DGS model of a
//! folder (the coarse stage's hypotheses, `--coarse templates`) and caches
//! it beside the model as `obj_NNNNNN.templates`, so that no run waits
//! for it. A bank already there, made from the same model and options, is
//! kept.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use pipeline::{Estimator, MatchOptions, ModelLibrary, ModelUnits, TemplateInit, TemplateOptions};

#[derive(Args)]
pub struct TemplatesArgs {
    /// Folder of the objects' 3DGS models, obj_NNNNNN.ply.
    #[arg(long)]
    pub models: PathBuf,
    /// Length unit of the model files: mm (BOP, `gs2pose reconstruct`) or m.
    #[arg(long, default_value = "mm")]
    pub model_units: ModelUnits,
    /// Only these object ids (comma list) [default: every obj_NNNNNN.ply of --models].
    #[arg(long, value_delimiter = ',')]
    pub objects: Option<Vec<u32>>,
    /// Viewpoints of a bank (each turned in-plane --template-turns times).
    #[arg(long, default_value_t = TemplateOptions::default().views)]
    pub template_views: usize,
    #[arg(long, default_value_t = TemplateOptions::default().in_plane_turns)]
    pub template_turns: usize,
}

pub fn run(args: &TemplatesArgs) -> Result<()> {
    let objects = match &args.objects {
        Some(ids) => ids.clone(),
        None => model_ids(&args.models)?,
    };
    if objects.is_empty() {
        bail!("{}: no obj_NNNNNN.ply model in it", args.models.display());
    }
    let ctx = render::GpuContext::new()?;
    eprintln!("templates: {} objects on {}", objects.len(), ctx.describe());
    let mut estimator = Estimator::new(ctx);
    let mut models = ModelLibrary::new(&args.models, args.model_units);
    let options = TemplateOptions { views: args.template_views, in_plane_turns: args.template_turns, ..TemplateOptions::default() };
    let mut templates = TemplateInit::new(options, MatchOptions::default());
    for obj_id in objects {
        let model = models.get(estimator.ctx(), obj_id)?;
        let (ctx, renderer) = estimator.gpu();
        let bank = templates.bank(ctx, renderer, model, &mut |note| eprintln!("{note}"))?;
        eprintln!("templates: object {obj_id}: {} rotations in {}", bank.len(), pipeline::templates::bank_path(model).display());
    }
    Ok(())
}

/// The object ids of the `obj_NNNNNN.ply` files of `dir`, ascending.
fn model_ids(dir: &std::path::Path) -> Result<Vec<u32>> {
    let mut ids = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading the models folder {}", dir.display()))? {
        let name = entry.with_context(|| format!("reading the models folder {}", dir.display()))?.file_name();
        let id: Option<u32> = name.to_str().and_then(|n| n.strip_prefix("obj_")).and_then(|n| n.strip_suffix(".ply")).and_then(|n| n.parse().ok());
        ids.extend(id);
    }
    ids.sort_unstable();
    Ok(ids)
}
