//! Forward render time, from the call to the images being back on the host,
//! for random object-like scenes at three model sizes: filling most of the
//! image at 128², 256² and 640×480, and as a BOP frame shows an object (at LM-O's
//! scale: the object ≈ 140 px across in 640×480).

// The renderer's tests build their random scenes here too.
#[path = "../../crates/render/tests/common/mod.rs"]
mod common;

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use render::GpuModel;
use splat::RenderSettings;

fn forward(c: &mut Criterion) {
    let mut guard = common::gpu();
    let (ctx, renderer) = &mut *guard;
    let mut group = c.benchmark_group(format!("forward on {}", ctx.describe()));
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    for n in [10_000, 50_000, 100_000] {
        let mut rng = common::rng(n as u64);
        let model = GpuModel::upload(ctx, &common::random_model(&mut rng, n, 3)).expect("upload");
        let pose = common::random_pose(&mut rng, 0.6);
        let filling = [(128, 128), (256, 256), (640, 480)].map(|(w, h)| (format!("{w}x{h}"), common::camera_for(w, h, 0.6)));
        for (name, camera) in filling.into_iter().chain([("640x480 LM-O-like".to_string(), lmo_like_camera())]) {
            let settings = RenderSettings::default();
            let mut frame = renderer.render(ctx, &model, &pose, &camera, &settings).expect("warm-up render");
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| {
                    renderer.render_into(ctx, &mut frame, &model, &pose, &camera, &settings).expect("render");
                    frame.read(ctx).expect("read back")
                })
            });
        }
    }
    group.finish();
}

/// A 640×480 frame in which the scene's 0.2 m object, 0.6 m away, is about
/// 140 px across (fx = fy = 420 px), as LM-O's objects are in its frames:
/// most of the image is empty, as in a BOP target's frame.
fn lmo_like_camera() -> lie::Camera {
    let k = lie::Intrinsics::new(420.0, 420.0, 319.5, 239.5).expect("valid intrinsics");
    lie::Camera::new(k, 640, 480)
}

criterion_group!(benches, forward);
criterion_main!(benches);
