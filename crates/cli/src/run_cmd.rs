//! `gs2pose run`: GS2POSE over the targets of a BOP split, into a BOP
//! results CSV (resumable), with optional overlays and a JSON-lines log.

use anyhow::{Context, Result};

use crate::progress::Progress;
use pipeline::{Estimator, ImageSelection, ModelLibrary, RunCommand, RunSummary};
pub use pipeline::RunArgs;

/// `gs2pose run` over every image of the targets (what `gs2pose demo` runs).
pub fn run(args: &RunArgs) -> Result<RunSummary> {
    run_command(&RunCommand { run: args.clone(), select: ImageSelection::default() })
}

/// `gs2pose run`: the options are turned into a run by the pipeline crate
/// (`RunArgs::config`), the one builder the Python module uses too.
pub fn run_command(command: &RunCommand) -> Result<RunSummary> {
    let args = &command.run;
    let dataset = bop::Dataset::open(&args.dataset)?;
    let targets = command.targets(&dataset)?;
    let mut config = args.config(targets)?;
    if let Some(note) = config.init.provenance_note() {
        eprintln!("{note}");
    }
    let ctx = render::GpuContext::new()?;
    eprintln!("run: {} targets on {}; stages {}, init {}", config.targets.len(), ctx.describe(), config.options.stages, args.init);
    let mut estimator = Estimator::new(ctx);
    let mut models = ModelLibrary::new(&args.models, args.model_units);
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
