//! GS-refiner time: one iteration (render, loss, backward, Adam step) and a
//! whole refinement with the reference schedule, at the default crop size,
//! for a 3DGS model sampled from the LM-O ape mesh.

// The refiner's tests build their models and targets here too.
#[path = "../../crates/refine/tests/common/mod.rs"]
mod common;

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use refine::{ObservedFrame, RefineOptions};
use render::GpuModel;

const ITERATIONS: u32 = 5;

fn refine(c: &mut Criterion) {
    let Some(ape) = common::load_mesh(1) else { return };
    let mut gpu = common::gpu();
    let host = common::model_from_mesh(&ape, 5000, 1.0, 1);
    let model = GpuModel::upload(&gpu.ctx, &host).expect("upload");
    let camera = common::camera();
    let truth = common::pose([2.0, 0.4, -0.3], [0.02, -0.01, 0.5]);
    let target = common::render_target(&mut gpu, &model, &truth, &camera);
    let observed =
        ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders: None, camera };
    let init = common::perturb(&mut ChaCha8Rng::seed_from_u64(1), &truth, 7.0, 0.01, false);
    let common::Gpu { ctx, refiner, .. } = &mut *gpu;
    let mut group = c.benchmark_group(format!("refine on {}", ctx.describe()));
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(5));

    // One object-refiner phase without early stop: the time per iteration.
    let mut one_phase = RefineOptions { min_step: 0.0, outliers: None, ..RefineOptions::default() };
    one_phase.phases.truncate(2);
    one_phase.phases.remove(0);
    one_phase.phases[0].iterations = ITERATIONS;
    let crop = refiner.refine(ctx, &observed, &model, &host, init, &one_phase).expect("warm-up").crop;
    let size = format!("{}x{} crop, {} Gaussians", crop.camera.width, crop.camera.height, host.len());
    group.throughput(Throughput::Elements(u64::from(ITERATIONS)));
    group.bench_function(format!("iteration ({size})"), |b| {
        b.iter(|| refiner.refine(ctx, &observed, &model, &host, init, &one_phase).expect("refine"))
    });

    group.throughput(Throughput::Elements(1));
    let reference = RefineOptions::default();
    group.bench_function(format!("refinement, reference schedule ({size})"), |b| {
        b.iter(|| refiner.refine(ctx, &observed, &model, &host, init, &reference).expect("refine"))
    });
    group.finish();
}

criterion_group!(benches, refine);
criterion_main!(benches);
