//! GPU time per compute pass of the refiner's loop (`refine/iteration/128px/20k`
//! of the refine_step bench), from the renderer's pass timestamps:
//!
//! ```sh
//! GS2POSE_GPU_PROFILE=1 WGPU_BACKEND=vulkan cargo run --release -p benches --example profile_refine [-- --crop-render]
//! ```
//!
//! `--crop-render` renders the crop at 128² with the box filter instead of
//! natively and binned (`iteration_crop_render` of the bench).

use benches::RefineCase;
use refine::Refiner;
use render::GpuContext;

const ITERATIONS: u32 = 10;
const CALLS: u32 = 5;

fn main() -> anyhow::Result<()> {
    anyhow::ensure!(
        std::env::var_os(render::profile::ENV).is_some(),
        "set {}=1 to record pass timestamps",
        render::profile::ENV
    );
    let ctx = GpuContext::new()?;
    eprintln!("adapter: {}", ctx.describe());
    let mut refiner = Refiner::new(&ctx);
    let mut case = RefineCase::new(&ctx, &mut refiner, ITERATIONS);
    if std::env::args().any(|a| a == "--crop-render") {
        case.options.max_native_render_side = 0;
    }
    // The warm-up's passes include shader compilation.
    render::profile::take(&ctx)?;
    let started = std::time::Instant::now();
    for _ in 0..CALLS {
        refiner.refine(
            &ctx,
            &case.frame(),
            &case.model,
            &case.host,
            case.init,
            &case.options,
        )?;
    }
    let per_iteration = f64::from(ITERATIONS * CALLS);
    let wall_ms = started.elapsed().as_secs_f64() * 1e3 / per_iteration;
    let times = render::profile::take(&ctx)?;
    anyhow::ensure!(!times.is_empty(), "the adapter records no timestamps");
    let gpu_ms: f64 = times.iter().map(|t| t.milliseconds).sum::<f64>() / per_iteration;
    println!("per iteration: wall {wall_ms:.1} ms, GPU passes {gpu_ms:.1} ms");
    for time in &times {
        println!(
            "  {:24} {:7.2} ms  {:4.1} passes",
            time.label,
            time.milliseconds / per_iteration,
            f64::from(time.passes) / per_iteration
        );
    }
    Ok(())
}
