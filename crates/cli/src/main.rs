//! `gs2pose`: the command line over the gs2pose library crates.

mod convert_cmd;
mod demo_cmd;
mod eval_cmd;
mod nocs_cmd;
mod parse;
mod progress;
mod reconstruct_cmd;
mod run_cmd;
mod render_cmd;
mod synth_cmd;
mod templates_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "gs2pose", version, about = "6D object pose estimation with 3D Gaussian Splatting")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a 3DGS model at a pose to PNGs (colour, alpha, depth, NOCS).
    Render(render_cmd::RenderArgs),
    /// Render synthetic BOP RGB-D scenes from the BOP meshes.
    Synth(synth_cmd::SynthArgs),
    /// Write mask/, mask_visib/ and scene_gt_info.json for a BOP split.
    Masks(synth_cmd::MasksArgs),
    /// Reconstruct a 3DGS model of one object from posed frames or its mesh.
    Reconstruct(reconstruct_cmd::ReconstructArgs),
    /// Write Pose-Unet training crops (RGB, mask, NOCS) of synthetic scenes.
    NocsData(nocs_cmd::NocsDataArgs),
    /// Render and cache the template bank of each 3DGS model of a folder (the coarse stage's hypotheses).
    Templates(templates_cmd::TemplatesArgs),
    /// Estimate the pose of every target of a BOP split into a results CSV.
    /// Exit status 0: every target estimated; 3: the run finished but some
    /// targets failed (how many and why: the last lines and the log).
    Run(pipeline::RunCommand),
    /// Score a BOP results CSV as bop_toolkit does.
    Eval(eval_cmd::EvalArgs),
    /// The whole pipeline on the LM-O frames and models shipped in assets/.
    Demo(demo_cmd::DemoArgs),
    /// Rescale a 3DGS PLY or cut its SH degree.
    Convert(convert_cmd::ConvertArgs),
}

/// `gs2pose run`'s exit status when it went through every image but some
/// targets failed (their reasons are in the log and the summary).
const EXIT_SOME_TARGETS_FAILED: u8 = 3;

fn main() -> anyhow::Result<ExitCode> {
    quiet_vulkan_loader();
    match Cli::parse().command {
        Command::Run(args) => {
            let summary = run_cmd::run_command(&args)?;
            return Ok(if summary.instances_failed > 0 { ExitCode::from(EXIT_SOME_TARGETS_FAILED) } else { ExitCode::SUCCESS });
        }
        Command::Templates(args) => templates_cmd::run(&args),
        Command::Render(args) => render_cmd::run(&args),
        Command::Synth(args) => synth_cmd::run_synth(&args),
        Command::Masks(args) => synth_cmd::run_masks(&args),
        Command::Eval(args) => eval_cmd::run(&args).map(drop),
        Command::Demo(args) => demo_cmd::run(&args),
        Command::Convert(args) => convert_cmd::run(&args),
        Command::NocsData(args) => nocs_cmd::run(&args),
        Command::Reconstruct(args) => reconstruct_cmd::run(&args),
    }
    .map(|()| ExitCode::SUCCESS)
}

/// Mesa's Vulkan drivers print `error: XDG_RUNTIME_DIR is invalid or not
/// set` at start-up on a machine without a desktop session, though nothing
/// here needs it: point it at a private folder of ours instead. Done first
/// thing, before any thread exists to read the environment.
fn quiet_vulkan_loader() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|dir| std::path::Path::new(&dir).is_dir()) {
        return;
    }
    let user = std::env::var("USER").unwrap_or_default();
    let dir = std::env::temp_dir().join(format!("gs2pose-runtime-{user}"));
    if std::fs::create_dir_all(&dir).is_ok() {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
        }
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}
