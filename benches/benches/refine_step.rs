//! The refiner's inner loop on the GPU, timed until its result is on the host:
//! (0) `refine/iteration/128px/20k`: the real object-refiner loop
//! (`refine::Refiner`: render the ≈ 230 px window at the frame's resolution
//! and bin it into a 128² crop, L1 + D-SSIM loss, backward to the twist,
//! Adam step; `iteration_crop_render` renders at 128² with the box filter
//! instead), ten iterations per call, reported per iteration
//! (each call also crops, uploads and scores the last pose once: ≈ one
//! forward and loss more); `iteration_batch4` the pose iteration of four
//! hypotheses at once through the batched render, loss and backward, next
//! to the same code with one (`iteration_batch1`); (a) one pose iteration (forward, images to the host, L1 image gradient on
//! the host and its upload, backward with the twist reduction, twists to the
//! host) next to the forward alone, on object crops; (b) the "peer" scene that
//! other 3DGS renderers are timed on (brush): 640×480, forward and forward +
//! backward of every Gaussian parameter for the loss mean(rgb).
//!
//! `WGPU_BACKEND=vulkan cargo bench -p benches --bench refine_step`

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use lie::{Camera, Intrinsics, Se3, So3, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use criterion::Throughput;
use benches::{object_model, RefineCase};
use refine::Refiner;
use render::loss::{Exposure, GpuLossBatch};
use render::{Backward, BackwardOptions, GpuContext, GpuFrame, GpuGradients, GpuImageGradients, GpuModel, Renderer};
use splat::adam::AdamConfig;
use splat::gradients::ImageGradients;
use splat::loss::Observation;
use splat::{GaussianModel, RenderSettings};

/// The peer scene: camera at the origin looking down +z, Gaussians in its frustum.
fn peer_model(rng: &mut impl Rng, n: usize) -> GaussianModel {
    let mut model = GaussianModel { sh_degree: 3, ..Default::default() };
    for _ in 0..n {
        let z: f32 = rng.random_range(2.0..6.0);
        model.means.push([rng.random_range(-0.7..0.7) * z, rng.random_range(-0.55..0.55) * z, z]);
        let q: [f32; 4] = std::array::from_fn(|_| rng.random_range(-0.5..0.5));
        let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-6);
        model.rotations.push(q.map(|v| v / norm));
        let s = rng.random_range(0.005f32..0.05).ln();
        model.log_scales.push([s, s + rng.random_range(-0.3..0.3), s + rng.random_range(-0.3..0.3)]);
        model.opacity_logits.push(rng.random_range(-2.0..3.0));
        model.sh.push(std::array::from_fn(|_| rng.random_range(0.1..0.9)));
        for _ in 1..16 {
            model.sh.push(std::array::from_fn(|_| rng.random_range(-0.1..0.1)));
        }
    }
    model
}

/// Iterations per `refine/iteration` call.
const LOOP_ITERATIONS: u32 = 10;

fn refine_iteration(c: &mut Criterion) {
    let ctx = GpuContext::new().expect("no GPU adapter (on lavapipe set WGPU_BACKEND=vulkan)");
    eprintln!("adapter: {}", ctx.describe());
    let mut refiner = Refiner::new(&ctx);
    let case = RefineCase::new(&ctx, &mut refiner, LOOP_ITERATIONS);
    let (frame, model, host, init, options) = (case.frame(), &case.model, &case.host, case.init, &case.options);
    let mut group = c.benchmark_group("refine");
    group.throughput(Throughput::Elements(u64::from(LOOP_ITERATIONS)));
    group.bench_function("iteration/128px/20k", |b| {
        b.iter(|| refiner.refine(&ctx, &frame, model, host, init, options).expect("refine"))
    });
    // The same crop rendered at 128² with the box filter instead of natively
    // (≈ 230 px) and binned: what the binning costs.
    let filtered = refine::RefineOptions { max_native_render_side: 0, ..options.clone() };
    group.bench_function("iteration_crop_render/128px/20k", |b| {
        b.iter(|| refiner.refine(&ctx, &frame, model, host, init, &filtered).expect("refine"))
    });
    group.finish();
}

/// Hypotheses refined at once in `refine/iteration_batch4`.
const BATCH_HYPOTHESES: usize = 4;

/// `refine/iteration_batch{1,4}/128px/20k`: the pose iteration of B
/// hypotheses of one target at once through the batched primitives, ten
/// iterations per call: one render of the B poses (`render_views_into`) at a
/// 128² crop where the object spans ≈ 100 px, the L1 + D-SSIM loss of every
/// view against the one observation (`GpuLossBatch`), the pose-only backward
/// to each view's twist, one read-back of the B twists, and an Adam step of
/// each hypothesis on the host. B = 1 is the same code with one pose, so the
/// ratio of the two is what batching saves. Unlike `refine/iteration`, the
/// crop is rendered at its own size (no native render and binning: those
/// take single renders).
fn refine_batch(c: &mut Criterion) {
    let ctx = GpuContext::new().expect("no GPU adapter (on lavapipe set WGPU_BACKEND=vulkan)");
    let mut renderer = Renderer::new(&ctx);
    let backward = Backward::new(&ctx);
    let model = GpuModel::upload(&ctx, &object_model(&mut ChaCha8Rng::seed_from_u64(20), 20_000)).expect("upload");
    let camera = Camera::new(Intrinsics::new(295.0, 295.0, 63.5, 63.5).expect("intrinsics"), 128, 128);
    let settings = RenderSettings::default();
    let truth = Se3::new(So3::from_quaternion(0.9, 0.2, -0.3, 0.1).expect("rotation"), Vector3::new(0.0, 0.0, 0.6));
    let seen = renderer.render(&ctx, &model, &truth, &camera, &settings).expect("render").read(&ctx).expect("read");
    let mask: Vec<bool> = seen.alpha.iter().map(|&a| a > 0.5).collect();
    let observation = Observation { rgb: &seen.rgb, depth: None, mask: Some(&mask), unknown: None, hidden: None, coverage: None };
    let options = refine::RefineOptions::default();
    // The object phase's rates, translation (ρ) first.
    let phase = &options.phases[1];
    let lr = [phase.lr_translation, phase.lr_translation, phase.lr_translation, phase.lr_rotation, phase.lr_rotation, phase.lr_rotation];
    let adam = AdamConfig { beta1: 0.9, beta2: 0.999, epsilon: 1e-8 };
    let mut losses = GpuLossBatch::new(&ctx);
    let observed = losses.upload_observation(&ctx, camera.width, camera.height, &observation).expect("observation");
    let mut frame = GpuFrame::new(&ctx);
    let mut grads = GpuGradients::new(&ctx);
    let starts: Vec<Se3> = (0..BATCH_HYPOTHESES)
        .map(|k| {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            truth.left_perturb(&Vector6::new(0.005 * s, -0.003, 0.01, 0.02 * s, -0.03, 0.01 * (k as f64 + 1.0)))
        })
        .collect();
    let mut group = c.benchmark_group("refine");
    group.throughput(Throughput::Elements(u64::from(LOOP_ITERATIONS)));
    for hypotheses in [1, BATCH_HYPOTHESES] {
        group.bench_function(format!("iteration_batch{hypotheses}/128px/20k"), |b| {
            b.iter(|| {
                let mut poses = starts[..hypotheses].to_vec();
                let mut moments = vec![([0.0f64; 6], [0.0f64; 6]); hypotheses];
                let exposures = vec![Exposure::default(); hypotheses];
                for step in 1..=LOOP_ITERATIONS as i32 {
                    renderer.render_views_into(&ctx, &mut frame, &model, &poses, &camera, &settings).expect("render");
                    let values = losses.evaluate(&ctx, &frame, &observed, &options.loss, &exposures).expect("loss");
                    assert!(values.iter().all(|v| v.terms.total.is_finite()));
                    let v_images = losses.image_gradients().expect("image gradients");
                    backward.run_into(&ctx, &mut grads, &model, &frame, v_images, &BackwardOptions::pose_only()).expect("backward");
                    let twists = grads.read_view_twists(&ctx).expect("twists");
                    let corrections = adam.corrections(step);
                    for ((pose, (m, v)), (_, right)) in poses.iter_mut().zip(&mut moments).zip(twists) {
                        let tau = Vector6::from_fn(|i, _| adam.update(&mut m[i], &mut v[i], right[i], lr[i], corrections));
                        *pose = pose.right_perturb(&tau);
                    }
                }
                poses
            })
        });
    }
    group.finish();
}

fn refine_step(c: &mut Criterion) {
    let ctx = GpuContext::new().expect("no GPU adapter (on lavapipe set WGPU_BACKEND=vulkan)");
    let mut renderer = Renderer::new(&ctx);
    let backward = Backward::new(&ctx);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let settings = RenderSettings::default();
    let distance = 0.6;
    let target_pose = Se3::new(So3::from_quaternion(0.9, 0.2, -0.3, 0.1).expect("rotation"), Vector3::new(0.0, 0.0, distance));
    let pose = target_pose.left_perturb(&Vector6::new(0.005, -0.003, 0.01, 0.02, -0.03, 0.01));
    for n in [10_000, 50_000] {
        let gpu_model = GpuModel::upload(&ctx, &object_model(&mut rng, n)).expect("upload");
        for size in [128u32, 256] {
            let f = 0.8 * f64::from(size) * distance / 0.2;
            let half = f64::from(size) / 2.0 - 0.5;
            let camera = Camera::new(Intrinsics::new(f, f, half, half).expect("intrinsics"), size, size);
            let target = renderer.render(&ctx, &gpu_model, &target_pose, &camera, &settings).expect("render").read(&ctx).expect("read");
            let mut frame = GpuFrame::new(&ctx);
            let mut grads = GpuGradients::new(&ctx);
            let mut v_gpu = GpuImageGradients::zeros(&ctx, size, size).expect("image gradients");
            let label = format!("{size}px/{}k", n / 1000);
            c.bench_function(&format!("refine_step/forward/{label}"), |b| {
                b.iter(|| {
                    renderer.render_into(&ctx, &mut frame, &gpu_model, &pose, &camera, &settings).expect("render");
                    frame.read(&ctx).expect("read")
                })
            });
            c.bench_function(&format!("refine_step/iteration/{label}"), |b| {
                b.iter(|| {
                    renderer.render_into(&ctx, &mut frame, &gpu_model, &pose, &camera, &settings).expect("render");
                    let image = frame.read(&ctx).expect("read");
                    let pixels = f64::from(size * size);
                    let sign = |a: f32, b: f32| f64::from((a - b).signum()) / pixels;
                    let v = ImageGradients {
                        rgb: image.rgb.iter().zip(&target.rgb).map(|(a, b)| std::array::from_fn(|ch| sign(a[ch], b[ch]))).collect(),
                        depth: image.depth.iter().zip(&target.depth).map(|(a, b)| sign(*a, *b)).collect(),
                        alpha: vec![0.0; image.alpha.len()],
                        nocs: vec![[0.0; 3]; image.alpha.len()],
                    };
                    v_gpu.write(&ctx, &v).expect("write image gradients");
                    backward
                        .run_into(&ctx, &mut grads, &gpu_model, &frame, &v_gpu, &BackwardOptions::pose_only())
                        .expect("backward");
                    grads.read_twists(&ctx).expect("twists")
                })
            });
        }
    }
}

fn peer(c: &mut Criterion) {
    let ctx = GpuContext::new().expect("no GPU adapter (on lavapipe set WGPU_BACKEND=vulkan)");
    eprintln!("adapter: {}", ctx.describe());
    let mut renderer = Renderer::new(&ctx);
    let backward = Backward::new(&ctx);
    let camera = Camera::new(Intrinsics::new(500.0, 500.0, 320.0, 240.0).expect("intrinsics"), 640, 480);
    let settings = RenderSettings::default();
    let pose = Se3::identity();
    // loss = mean of the rgb image: the same gradient for every pixel and channel.
    let pixels = (camera.width * camera.height) as usize;
    let mut v = ImageGradients::zeros(camera.width, camera.height);
    v.rgb = vec![[1.0 / (3.0 * pixels as f64); 3]; pixels];
    let v_gpu = GpuImageGradients::upload(&ctx, &v, camera.width, camera.height).expect("image gradients");
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    for n in [10_000, 100_000] {
        let gpu_model = GpuModel::upload(&ctx, &peer_model(&mut rng, n)).expect("upload");
        let mut frame = GpuFrame::new(&ctx);
        let mut grads = GpuGradients::new(&ctx);
        let label = format!("{}k", n / 1000);
        c.bench_function(&format!("peer/forward/{label}"), |b| {
            b.iter(|| {
                renderer.render_into(&ctx, &mut frame, &gpu_model, &pose, &camera, &settings).expect("render");
                frame.read(&ctx).expect("read")
            })
        });
        c.bench_function(&format!("peer/forward_backward/{label}"), |b| {
            b.iter(|| {
                renderer.render_into(&ctx, &mut frame, &gpu_model, &pose, &camera, &settings).expect("render");
                backward.run_into(&ctx, &mut grads, &gpu_model, &frame, &v_gpu, &BackwardOptions::ALL).expect("backward");
                grads.read(&ctx).expect("read gradients")
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = refine_iteration, refine_batch, refine_step, peer
}
criterion_main!(benches);
