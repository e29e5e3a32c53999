//! Shared pieces of the renderer's tests (and its bench): one device per test
//! binary, random object-like scenes, and the comparison with the CPU reference.
#![allow(dead_code)] // each test binary uses a different subset

pub mod raw_device;

use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use render::{GpuContext, Renderer, TileSize};
use splat::reference::Frame;
use splat::{GaussianModel, RenderOutput};
use testdata::shared::{PerBinary, Shared};

/// The device and a renderer, shared by the tests of one binary; lavapipe on
/// two cores gains nothing from rendering in parallel.
pub fn gpu() -> Shared<(GpuContext, Renderer)> {
    static GPU: PerBinary<(GpuContext, Renderer)> = PerBinary::new(|(ctx, _)| {
        // A lost device has nothing left in flight.
        let _ = ctx.wait();
    });
    GPU.get(|| {
        let ctx = GpuContext::new().expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
        eprintln!("adapter: {}", ctx.describe());
        let renderer = Renderer::new(&ctx);
        (ctx, renderer)
    })
}

/// The tiles of [`gpu`]'s renderer ([`Renderer::new`]'s).
pub const SHARED_TILE_SIZE: TileSize = TileSize::Px16;

/// The reference frame with `tile`-pixel tiles, so that its last contributors
/// (positions in a tile's list) compare with a renderer of those tiles.
pub fn reference_frame(model: &GaussianModel, pose: &Se3, camera: &Camera, settings: &splat::RenderSettings, tile: TileSize) -> Frame {
    splat::reference::render_frame_tiled(model, pose, camera, settings, tile.pixels()).expect("reference render")
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// `n` Gaussians in a ball of radius 0.1 around the origin (an object about
/// 20 cm across in metres), anisotropic, mostly opaque, with SH of `sh_degree`.
pub fn random_model(rng: &mut impl Rng, n: usize, sh_degree: u32) -> GaussianModel {
    let k = splat::model::sh_coeffs_for_degree(sh_degree);
    let mut model = GaussianModel { sh_degree, ..Default::default() };
    for _ in 0..n {
        let dir = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0f32));
        let p = dir.normalize() * 0.1 * rng.random::<f32>().cbrt();
        model.means.push([p.x, p.y, p.z]);
        model.log_scales.push(std::array::from_fn(|_| rng.random_range(0.002f32..0.012).ln()));
        model.rotations.push(std::array::from_fn(|_| rng.random_range(-1.0f32..1.0)));
        model.opacity_logits.push(rng.random_range(-2.0..4.0));
        for c in 0..k {
            let spread = if c == 0 { 1.5 } else { 0.3 };
            model.sh.push(std::array::from_fn(|_| rng.random_range(-spread..spread)));
        }
    }
    model
}

/// A random rotation looking at the origin from `distance`, slightly off-centre.
pub fn random_pose(rng: &mut impl Rng, distance: f64) -> Se3 {
    let q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
    let rotation = So3::from_quaternion(q[0], q[1], q[2], q[3]).expect("nonzero quaternion");
    let t = Vector3::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02), distance);
    Se3::new(rotation, t)
}

/// A camera whose view of a 0.2-wide object at `distance` spans most of its width.
pub fn camera_for(width: u32, height: u32, distance: f64) -> Camera {
    let f = 0.8 * f64::from(width) * distance / 0.2;
    let k = Intrinsics::new(f, f, f64::from(width) / 2.0 - 0.5, f64::from(height) / 2.0 - 0.5).expect("valid intrinsics");
    Camera::new(k, width, height)
}

/// 70,000 faint, tiny Gaussians in front of a 16 x 16 camera at the identity
/// pose: some tile lists outgrow lavapipe's cap of 65,535 shader-loop
/// iterations, which the rasterizer and its backward walk must get past.
pub fn scene_past_the_loop_cap(rng: &mut impl Rng) -> (GaussianModel, Camera) {
    let camera = Camera::new(Intrinsics::new(16.0, 16.0, 7.5, 7.5).expect("intrinsics"), 16, 16);
    let mut model = GaussianModel::default();
    for _ in 0..70_000 {
        let z: f32 = rng.random_range(1.0..2.0);
        let (u, v): (f32, f32) = (rng.random_range(1.0..14.0), rng.random_range(1.0..14.0));
        model.means.push([(u - 7.5) * z / 16.0, (v - 7.5) * z / 16.0, z]);
        // About 0.15 px: each Gaussian touches few pixels, and only just.
        model.log_scales.push([(0.15 * z / 16.0).ln(); 3]);
        model.rotations.push([1.0, 0.0, 0.0, 0.0]);
        // Opacity 0.006: alpha near 1/255, so that pixels never terminate early.
        model.opacity_logits.push((0.006f32 / 0.994).ln());
        model.sh.push(std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
    }
    (model, camera)
}

/// Asserts the tolerances of the renderer's contract against the reference
/// frame: rgb, alpha and NOCS within 1e-4, depth within 1e-4 of the depth
/// range, the same last contributor. Pixels where f32 cannot reproduce the f64
/// decisions are exempt, as long as they stay rare (≤ 0.5 %): see [`ambiguous`].
pub fn assert_matches_reference(gpu: &RenderOutput, reference: &Frame, what: &str) {
    let cpu = reference.images.to_render_output();
    assert_eq!((gpu.width, gpu.height), (cpu.width, cpu.height), "{what}: image size");
    let n = (gpu.width * gpu.height) as usize;
    let depth_range = cpu.depth.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    let diff3 = |a: [f32; 3], b: [f32; 3]| (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max);
    let pixel_diffs = |i: usize| {
        [
            diff3(gpu.rgb[i], cpu.rgb[i]),
            (gpu.alpha[i] - cpu.alpha[i]).abs(),
            diff3(gpu.nocs[i], cpu.nocs[i]),
            (gpu.depth[i] - cpu.depth[i]).abs() / depth_range,
        ]
    };
    let within = |i: usize| pixel_diffs(i).iter().all(|&d| d <= 1e-4) && gpu.last_contributor[i] == cpu.last_contributor[i];
    let exempt: Vec<usize> = (0..n).filter(|&i| !within(i)).collect();
    let unexplained: Vec<usize> = exempt
        .iter()
        .copied()
        .filter(|&i| !ambiguous(reference, i, gpu.last_contributor[i].max(cpu.last_contributor[i])))
        .collect();
    let mut max = [0.0f32; 4];
    for i in (0..n).filter(|i| !exempt.contains(i)) {
        for (m, d) in max.iter_mut().zip(pixel_diffs(i)) {
            *m = m.max(d);
        }
    }
    let covered = cpu.alpha.iter().filter(|&&a| a > 0.5).count();
    eprintln!(
        "{what}: max |Δ| rgb {:.2e} alpha {:.2e} nocs {:.2e} depth {:.2e} of range; {} px exempt (f32 rounding \
         at a threshold or a depth tie); {covered}/{n} px with alpha > 0.5",
        max[0],
        max[1],
        max[2],
        max[3],
        exempt.len()
    );
    if let Some(&i) = unexplained.first() {
        panic!(
            "{what}: {} pixels differ beyond tolerance; first at pixel {i}: |Δ| rgb, alpha, nocs, depth/range = {:?}, \
             last contributor GPU {} CPU {}",
            unexplained.len(),
            pixel_diffs(i),
            gpu.last_contributor[i],
            cpu.last_contributor[i]
        );
    }
    assert!(exempt.len() * 200 <= n, "{what}: {} exempt pixels are too many", exempt.len());
}

/// Whether the reference's per-pixel loop at pixel `index`, over the first
/// `until` entries of its tile list, meets a case that f32 cannot decide like
/// f64: power near 0, alpha near 1/255, the transmittance test near 1e-4, or
/// neighbours in the list whose depths are within a few f32 ulps (the GPU
/// sorts by its f32 `R·μ + t`, a few ulps off, so their order may swap,
/// moving list positions), or a splat at the edge of reaching the tile (it
/// may be listed on one side only, moving list positions too).
fn ambiguous(reference: &Frame, index: usize, until: u32) -> bool {
    let width = reference.camera.width;
    let (px, py) = (index as u32 % width, index as u32 / width);
    let size = reference.tiles.tile_size;
    let (tx, ty) = (px / size, py / size);
    let at_reach_edge = |p: &splat::reference::ProjectedGaussian| {
        let tau = 2.0 * (255.0 * p.opacity).ln();
        p.tile_rect.contains(tx, ty) && p.tile_reach_margin(tx, ty, size).abs() < 1e-4 * (1.0 + tau)
    };
    if reference.projections.iter().filter_map(|p| p.visible()).any(at_reach_edge) {
        return true;
    }
    let tile = ty * reference.tiles.tiles_x + tx;
    let list = &reference.tiles.lists[tile as usize];
    let (x, y) = (f64::from(px), f64::from(py));
    let mut t = 1.0f64;
    let depth = |g: u32| reference.projections[g as usize].visible().map_or(f64::NAN, |p| p.depth);
    let tie = |pair: &[u32]| (depth(pair[0]) - depth(pair[1])).abs() <= 8.0 * f64::from(f32::EPSILON) * depth(pair[1]);
    if list.windows(2).take(until as usize + 1).any(tie) {
        return true;
    }
    for &g in list.iter().take(until as usize + 1) {
        let Some(p) = reference.projections[g as usize].visible() else { continue };
        let d = [p.mean2d[0] - x, p.mean2d[1] - y];
        let power = -0.5 * (p.conic[0] * d[0] * d[0] + p.conic[2] * d[1] * d[1]) - p.conic[1] * d[0] * d[1];
        let alpha = (p.opacity * power.exp()).min(0.99);
        let test_t = t * (1.0 - alpha);
        if power.abs() < 1e-5 || (alpha * 255.0 - 1.0).abs() < 1e-4 || (test_t / 1e-4 - 1.0).abs() < 1e-3 {
            return true;
        }
        if power <= 0.0 && alpha >= 1.0 / 255.0 {
            if test_t < 1e-4 {
                break;
            }
            t = test_t;
        }
    }
    false
}

/// Asserts that two renders are identical, reporting only the first difference.
pub fn assert_identical(a: &RenderOutput, b: &RenderOutput, what: &str) {
    assert_eq!((a.width, a.height), (b.width, b.height), "{what}: image size");
    let n = (a.width * a.height) as usize;
    let same = |i: usize| {
        a.rgb[i] == b.rgb[i]
            && a.depth[i] == b.depth[i]
            && a.alpha[i] == b.alpha[i]
            && a.nocs[i] == b.nocs[i]
            && a.final_transmittance[i] == b.final_transmittance[i]
            && a.last_contributor[i] == b.last_contributor[i]
    };
    let differing: Vec<usize> = (0..n).filter(|&i| !same(i)).collect();
    if let Some(&i) = differing.first() {
        panic!(
            "{what}: {} of {n} pixels differ; first at {i}: rgb {:?} vs {:?}, alpha {} vs {}, last {} vs {}",
            differing.len(),
            a.rgb[i],
            b.rgb[i],
            a.alpha[i],
            b.alpha[i],
            a.last_contributor[i],
            b.last_contributor[i]
        );
    }
}
