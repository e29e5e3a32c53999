//! `gs2pose`: the command line over the gs2pose library crates.

mod convert_cmd;
mod demo_cmd;
mod eval_cmd;
mod nocs_cmd;
mod parse;
mod reconstruct_cmd;
mod run_cmd;
mod render_cmd;
mod synth_cmd;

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
    /// Estimate the pose of every target of a BOP split into a results CSV.
    Run(run_cmd::RunArgs),
    /// Score a BOP results CSV as bop_toolkit does.
    Eval(eval_cmd::EvalArgs),
    /// The whole pipeline on the LM-O frames and models shipped in assets/.
    Demo(demo_cmd::DemoArgs),
    /// Rescale a 3DGS PLY or cut its SH degree.
    Convert(convert_cmd::ConvertArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Render(args) => render_cmd::run(&args),
        Command::Synth(args) => synth_cmd::run_synth(&args),
        Command::Masks(args) => synth_cmd::run_masks(&args),
        Command::Run(args) => run_cmd::run(&args).map(drop),
        Command::Eval(args) => eval_cmd::run(&args).map(drop),
        Command::Demo(args) => demo_cmd::run(&args),
        Command::Convert(args) => convert_cmd::run(&args),
        Command::NocsData(args) => nocs_cmd::run(&args),
        Command::Reconstruct(args) => reconstruct_cmd::run(&args),
    }
}
