//! The refiner on the real path: the shipped LM-O reconstructions
//! (`assets/models/lmo`) against the real frame 402 of `assets/lmo`, started
//! 10° / 10 mm from the ground truth, with the pipeline's default options at
//! 64² and 128² crops (the demo's and the reference's). Per object: the time
//! of one object-refiner iteration (render, loss, backward, Adam step).
//! `fit render …`: the same objects at their ground-truth poses rendered into
//! the frame at half resolution (320×240, the stride of the pipeline's fit
//! windows for objects of this size), at both tile sizes (`render::TileSize`),
//! and eight turns of each in place as the coarse stage's hypotheses are
//! ranked, rendered one by one and as one batch (`Renderer::render_views_into`).

use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use pipeline::{GtNoise, InstanceKey, ModelUnits, ObjectModel, PipelineOptions};
use refine::{ObservedFrame, Refiner};

const ITERATIONS: u32 = 5;
const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets");

fn refine_lmo(c: &mut Criterion) {
    let ctx = render::GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
    let mut refiner = Refiner::new(&ctx);
    let dataset = bop::Dataset::open(Path::new(ASSETS).join("lmo")).expect("assets/lmo");
    let scene = dataset.split("test").and_then(|s| s.scene(2)).expect("scene 2");
    let frame = scene.frame(402).expect("frame 402");
    let camera = frame.camera().expect("camera");
    let rgb = bop::unit_rgb(&frame.rgb().expect("rgb"));
    let noise = GtNoise { rotation_deg: 10.0, translation_mm: 10.0, seed: 0 };

    let mut group = c.benchmark_group(format!("refine LM-O frame 402 on {}", ctx.describe()));
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(5));
    group.throughput(Throughput::Elements(u64::from(ITERATIONS)));
    for (index, gt) in frame.gt.iter().enumerate().filter(|(_, gt)| [1, 5, 8].contains(&gt.obj_id)) {
        let path = Path::new(ASSETS).join(format!("models/lmo/obj_{:06}.ply", gt.obj_id));
        let model = ObjectModel::load(&ctx, gt.obj_id, &path, ModelUnits::Millimetres).expect("shipped model");
        let mask = frame.mask_visib(index).expect("mask_visib");
        let observed = ObservedFrame { rgb: &rgb, depth: None, mask: &mask.inside, occluders: None, camera };
        let key = InstanceKey { scene_id: 2, im_id: 402, obj_id: gt.obj_id, instance: 0 };
        let init = noise.perturb(&gt.cam_from_obj, key);
        for crop_side in [64, 128] {
            // One object-refiner phase, without early stop or outlier pass.
            let mut options = PipelineOptions::default().refine;
            options.max_crop_side = crop_side;
            options.min_step = 0.0;
            options.outliers = None;
            options.phases = vec![options.phases[1].clone()];
            options.phases[0].iterations = ITERATIONS;
            let warm = refiner.refine(&ctx, &observed, &model.gpu, &model.host, init, &options).expect("warm-up");
            let id = format!("obj {} ({} Gaussians), {}x{} crop", gt.obj_id, model.host.len(), warm.crop.camera.width, warm.crop.camera.height);
            group.bench_function(BenchmarkId::new("iteration", id), |b| {
                b.iter(|| refiner.refine(&ctx, &observed, &model.gpu, &model.host, init, &options).expect("refine"))
            });
        }
    }
    group.finish();
}

fn fit_renders(c: &mut Criterion) {
    let ctx = render::GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
    let dataset = bop::Dataset::open(Path::new(ASSETS).join("lmo")).expect("assets/lmo");
    let scene = dataset.split("test").and_then(|s| s.scene(2)).expect("scene 2");
    let frame = scene.frame(402).expect("frame 402");
    let full = frame.camera().expect("camera");
    let k = full.intrinsics;
    // Stride 2: pixel centres at integers in both images.
    let half = lie::Intrinsics::new(k.fx / 2.0, k.fy / 2.0, (k.cx + 0.5) / 2.0 - 0.5, (k.cy + 0.5) / 2.0 - 0.5).expect("intrinsics");
    let camera = lie::Camera::new(half, full.width / 2, full.height / 2);
    // Short ids: criterion cuts longer ones.
    eprintln!("fit render: {}", ctx.describe());
    let mut group = c.benchmark_group("fit render LM-O frame 402");
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    for gt in frame.gt.iter().filter(|gt| [1, 5, 8].contains(&gt.obj_id)) {
        let path = Path::new(ASSETS).join(format!("models/lmo/obj_{:06}.ply", gt.obj_id));
        let model = ObjectModel::load(&ctx, gt.obj_id, &path, ModelUnits::Millimetres).expect("shipped model");
        let settings = splat::RenderSettings { pixel_scale: [2.0, 2.0], ..Default::default() };
        // Eight hypotheses as the coarse stage ranks them: the object turned in place.
        let turns: Vec<lie::Se3> = (0..8)
            .map(|k| {
                let angle = std::f64::consts::FRAC_PI_4 * f64::from(k);
                let axis = lie::Vector3::new(angle.cos(), angle.sin(), 0.5).normalize() * angle;
                gt.cam_from_obj * lie::Se3::new(lie::So3::exp(&axis), lie::Vector3::zeros())
            })
            .collect();
        for tile in [render::TileSize::Px8, render::TileSize::Px16] {
            let mut renderer = render::Renderer::with_tile_size(&ctx, tile);
            let mut out = renderer.render(&ctx, &model.gpu, &gt.cam_from_obj, &camera, &settings).expect("warm-up render");
            let id = format!("obj {}, {}-px tiles", gt.obj_id, tile.pixels());
            group.bench_function(BenchmarkId::new("320x240", &id), |b| {
                b.iter(|| {
                    renderer.render_into(&ctx, &mut out, &model.gpu, &gt.cam_from_obj, &camera, &settings).expect("render");
                    out.read(&ctx).expect("read back")
                })
            });
            group.bench_function(BenchmarkId::new("320x240, 8 turns alone", &id), |b| {
                b.iter(|| {
                    let renders: Vec<_> = turns
                        .iter()
                        .map(|pose| {
                            renderer.render_into(&ctx, &mut out, &model.gpu, pose, &camera, &settings).expect("render");
                            out.read(&ctx).expect("read back")
                        })
                        .collect();
                    renders
                })
            });
            group.bench_function(BenchmarkId::new("320x240, 8 turns batched", &id), |b| {
                b.iter(|| {
                    renderer.render_views_into(&ctx, &mut out, &model.gpu, &turns, &camera, &settings).expect("render");
                    out.read_views(&ctx).expect("read back")
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, refine_lmo, fit_renders);
criterion_main!(benches);
