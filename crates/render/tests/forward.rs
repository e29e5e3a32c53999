//! The GPU forward pass against the f64 CPU reference (`splat::reference`),
//! plus the invariants and refusals of docs/renderer.md. Runs on lavapipe.

mod common;

use common::{
    assert_identical, assert_matches_reference, camera_for, gpu, random_model, random_pose, reference_frame, rng, SHARED_TILE_SIZE,
    scene_past_the_loop_cap,
};
use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use render::{GpuFrame, GpuModel, RenderError, Renderer, TileSize};
use splat::{GaussianModel, RenderOutput, RenderSettings};

fn render_gpu(model: &GaussianModel, pose: &Se3, camera: &Camera, settings: &RenderSettings) -> RenderOutput {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let gpu_model = GpuModel::upload(ctx, model).expect("upload");
    let frame = renderer.render(ctx, &gpu_model, pose, camera, settings).expect("render");
    frame.read(ctx).expect("read back")
}

fn check_against_reference(model: &GaussianModel, pose: &Se3, camera: &Camera, settings: &RenderSettings, what: &str) {
    let reference = reference_frame(model, pose, camera, settings, SHARED_TILE_SIZE);
    let gpu = render_gpu(model, pose, camera, settings);
    assert_matches_reference(&gpu, &reference, what);
}

/// Random scenes, one also rendered downscaled (`pixel_scale` > 1: the
/// box-filtered low-pass and its opacity scale), anisotropic as a crop's can be.
#[test]
fn random_scenes_match_the_reference() {
    let native: &[[f64; 2]] = &[[1.0; 2]];
    // (width, height, Gaussians, SH degree, seed, pixel scales)
    for (width, height, n, sh_degree, seed, pixel_scales) in [
        (64, 64, 1_000, 0, 1, native),
        (128, 96, 5_000, 3, 2, &[[1.0; 2], [2.0, 2.0], [3.1, 2.7]]),
        (96, 128, 20_000, 0, 3, native),
        (128, 128, 10_000, 3, 4, native),
    ] {
        let mut r = rng(seed);
        let model = random_model(&mut r, n, sh_degree);
        let pose = random_pose(&mut r, 0.6);
        let camera = camera_for(width, height, 0.6);
        for &pixel_scale in pixel_scales {
            let settings = RenderSettings { background: [0.1, 0.3, 0.9], pixel_scale, ..Default::default() };
            let what = format!("{width}x{height}, {n} Gaussians, SH {sh_degree}, pixel_scale {pixel_scale:?}");
            check_against_reference(&model, &pose, &camera, &settings, &what);
        }
    }
}

#[test]
fn odd_sized_crops_match_the_reference() {
    let mut r = rng(5);
    let model = random_model(&mut r, 8_000, 3);
    let pose = random_pose(&mut r, 0.5);
    let full = camera_for(160, 120, 0.5);
    for (x0, y0, w, h) in [(40, 31, 77, 53), (-9, 70, 33, 61), (101, 2, 59, 17)] {
        let crop = full.crop(x0, y0, w, h).expect("crop");
        let settings = RenderSettings { sh_degree: Some(1), ..Default::default() };
        check_against_reference(&model, &pose, &crop, &settings, &format!("crop {w}x{h} at ({x0}, {y0})"));
    }
}

/// A pose that puts the bulk of the model (the 5th to 95th percentile of its
/// means on each axis, so that stray Gaussians do not count) in front of the
/// camera, filling most of the view.
fn framing_pose(model: &GaussianModel, camera: &Camera) -> Se3 {
    let percentile = |axis: usize, q: f64| {
        let mut v: Vec<f64> = model.means.iter().map(|m| f64::from(m[axis])).collect();
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q) as usize]
    };
    let (lo, hi): (Vec<f64>, Vec<f64>) = (0..3).map(|a| (percentile(a, 0.05), percentile(a, 0.95))).unzip();
    let centre = Vector3::from_fn(|a, _| (lo[a] + hi[a]) / 2.0);
    let half_extent = (0..3).map(|a| (hi[a] - lo[a]) / 2.0).fold(0.0, f64::max);
    let rotation = So3::from_quaternion(0.9, 0.3, -0.2, 0.1).expect("rotation");
    let distance = camera.intrinsics.fx * half_extent * 1.2 / (f64::from(camera.width) / 2.0);
    let t = Vector3::new(0.0, 0.0, distance) - rotation.transform(&centre);
    Se3::new(rotation, t)
}

#[test]
fn real_models_match_the_reference() {
    // assets/ ships the donut unchanged, so it is checked without the data
    // folder too; the SH-3 plane is only there.
    let donut = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/models/donut_sh0.ply"));
    let plane = testdata::require("3dgs/plane_sh3.ply");
    for (name, path) in [("donut_sh0.ply", Some(donut)), ("plane_sh3.ply", plane)] {
        let Some(path) = path else { continue };
        let model = GaussianModel::load_ply(path).expect("load the PLY");
        let camera = Camera::new(Intrinsics::new(150.0, 150.0, 63.5, 63.5).expect("intrinsics"), 128, 128);
        let pose = framing_pose(&model, &camera);
        check_against_reference(&model, &pose, &camera, &RenderSettings::default(), name);
    }
}

#[test]
fn projection_matches_the_reference() {
    let mut r = rng(6);
    let model = random_model(&mut r, 2_000, 3);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(100, 80, 0.5);
    let settings = RenderSettings::default();
    let cpu = splat::reference::project_tiled(&model, &pose, &camera, &settings, SHARED_TILE_SIZE.pixels()).expect("reference projection");
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    let frame = renderer.render(ctx, &gpu_model, &pose, &camera, &settings).expect("render");
    let gpu = frame.read_projected(ctx).expect("read projected");
    let close = |a: f32, b: f64, tol: f64| (f64::from(a) - b).abs() <= tol * (1.0 + b.abs());
    let mut visible = 0;
    for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
        let Some(c) = c.visible() else {
            assert_eq!(g.radius, 0, "Gaussian {i} is culled on the CPU, not on the GPU");
            continue;
        };
        visible += 1;
        assert_eq!(g.radius, c.radius, "radius of {i}");
        let r = c.tile_rect;
        assert_eq!(g.tile_rect, [r.x_min, r.y_min, r.x_max, r.y_max], "tile rectangle of {i}");
        for a in 0..2 {
            assert!(close(g.mean2d[a], c.mean2d[a], 1e-5), "mean2d of {i}: {:?} vs {:?}", g.mean2d, c.mean2d);
        }
        for a in 0..3 {
            assert!(close(g.conic[a], c.conic[a], 1e-3), "conic of {i}: {:?} vs {:?}", g.conic, c.conic);
            assert!(close(g.rgb[a], c.rgb[a], 1e-5), "rgb of {i}");
            assert!(close(g.nocs[a], c.nocs[a], 1e-5), "nocs of {i}");
        }
        assert!(close(g.opacity, c.opacity, 1e-6), "opacity of {i}");
        assert!(close(g.depth, c.depth, 1e-6), "depth of {i}");
    }
    assert!(visible > 1_500, "only {visible} of 2000 Gaussians visible: the test scene is wrong");
}

/// lavapipe stops shader loops after 65,535 iterations: a tile whose list is
/// longer must still be walked to the end (the rasterizer works in chunks).
/// At 16-pixel tiles, where the scene's one tile holds all 70,000.
#[test]
fn a_tile_list_longer_than_the_loop_cap_is_walked_to_the_end() {
    let (model, camera) = scene_past_the_loop_cap(&mut rng(7));
    let settings = RenderSettings::default();
    let reference = reference_frame(&model, &Se3::identity(), &camera, &settings, TileSize::Px16);
    let cpu = reference.images.to_render_output();
    let max_last = cpu.last_contributor.iter().copied().max().unwrap_or(0);
    assert!(max_last > 65_535, "the scene must have contributors past the loop cap, max last = {max_last}");
    assert!(cpu.alpha.iter().all(|&a| a < 0.99), "no pixel may terminate early");
    let guard = gpu();
    let ctx = &guard.0;
    let mut renderer = Renderer::with_tile_size(ctx, TileSize::Px16);
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    let gpu = renderer.render(ctx, &gpu_model, &Se3::identity(), &camera, &settings).expect("render").read(ctx).expect("read back");
    assert_matches_reference(&gpu, &reference, "70,000 Gaussians on one tile");
}

/// Both tile sizes against the reference at the same size, whatever the
/// device's own: the images (and each pixel's last contributor in its list).
#[test]
fn both_tile_sizes_match_the_reference() {
    let mut r = rng(12);
    let model = random_model(&mut r, 3_000, 2);
    let pose = random_pose(&mut r, 0.6);
    let camera = camera_for(100, 72, 0.6);
    let settings = RenderSettings { background: [0.3, 0.1, 0.6], ..Default::default() };
    let guard = gpu();
    let ctx = &guard.0;
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    for tile in [TileSize::Px8, TileSize::Px16] {
        let mut renderer = Renderer::with_tile_size(ctx, tile);
        let frame = renderer.render(ctx, &gpu_model, &pose, &camera, &settings).expect("render");
        assert_eq!(frame.tile_size(), tile);
        assert_eq!(frame.read_tile_lists(ctx).expect("lists").len() as u32, tile.tiles(100, 72).iter().product::<u32>());
        let reference = reference_frame(&model, &pose, &camera, &settings, tile);
        assert_matches_reference(&frame.read(ctx).expect("read back"), &reference, &format!("{}-pixel tiles", tile.pixels()));
    }
}

/// Devices without subgroups walk each tile's list one entry per batch, each
/// thread alone: that rasterizer against the reference too (the loop-cap
/// scene included, whose lists span several chunks).
#[test]
fn the_rasterizer_without_subgroups_matches_the_reference() {
    let guard = gpu();
    let ctx = &guard.0;
    let mut renderer = Renderer::with_subgroups(ctx, false).expect("the fallback needs no feature");
    let mut r = rng(8);
    let model = random_model(&mut r, 5_000, 3);
    let pose = random_pose(&mut r, 0.6);
    let camera = camera_for(96, 80, 0.6);
    let (long_model, long_camera) = scene_past_the_loop_cap(&mut rng(7));
    for (model, pose, camera, what) in
        [(&model, pose, camera, "96x80, 5,000 Gaussians"), (&long_model, Se3::identity(), long_camera, "70,000 Gaussians on one tile")]
    {
        let settings = RenderSettings { background: [0.2, 0.5, 0.1], ..Default::default() };
        let reference = reference_frame(model, &pose, &camera, &settings, SHARED_TILE_SIZE);
        let gpu_model = GpuModel::upload(ctx, model).expect("upload");
        let out = renderer.render(ctx, &gpu_model, &pose, &camera, &settings).expect("render").read(ctx).expect("read back");
        assert_matches_reference(&out, &reference, &format!("per-thread batches, {what}"));
    }
    if !ctx.features().subgroups {
        assert!(matches!(Renderer::with_subgroups(ctx, true), Err(RenderError::NoSubgroups(_))));
    }
}

#[test]
fn reused_and_garbage_filled_frames_render_like_fresh_ones() {
    let mut r = rng(8);
    let big = random_model(&mut r, 6_000, 3);
    let small = random_model(&mut r, 1_500, 0);
    let pose = random_pose(&mut r, 0.5);
    let big_camera = camera_for(128, 96, 0.5);
    let small_camera = camera_for(128, 96, 0.5).crop(20, 30, 77, 53).expect("crop");
    let settings = RenderSettings { background: [0.5, 0.25, 1.0], ..Default::default() };

    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let big_gpu = GpuModel::upload(ctx, &big).expect("upload");
    let small_gpu = GpuModel::upload(ctx, &small).expect("upload");
    let fresh = |renderer: &mut render::Renderer, model: &GpuModel, camera: &Camera| {
        let frame = GpuFrame::new(ctx);
        frame.fill_with_garbage(ctx);
        let mut frame = frame;
        renderer.render_into(ctx, &mut frame, model, &pose, camera, &settings).expect("render");
        frame.read(ctx).expect("read")
    };
    let big_fresh = fresh(renderer, &big_gpu, &big_camera);
    let small_fresh = fresh(renderer, &small_gpu, &small_camera);

    let mut frame = renderer.render(ctx, &big_gpu, &pose, &big_camera, &settings).expect("render");
    assert_identical(&frame.read(ctx).expect("read"), &big_fresh, "a new frame and a garbage-filled one");
    for (model, camera, expected) in
        [(&small_gpu, &small_camera, &small_fresh), (&big_gpu, &big_camera, &big_fresh), (&small_gpu, &small_camera, &small_fresh)]
    {
        frame.fill_with_garbage(ctx);
        renderer.render_into(ctx, &mut frame, model, &pose, camera, &settings).expect("render");
        assert_identical(&frame.read(ctx).expect("read"), expected, "a reused frame and a fresh one");
    }
    let reference = reference_frame(&small, &pose, &small_camera, &settings, SHARED_TILE_SIZE);
    assert_matches_reference(&small_fresh, &reference, "garbage-filled frame");
}

#[test]
fn gaussians_behind_the_camera_do_not_change_the_image() {
    let mut r = rng(9);
    let mut model = random_model(&mut r, 3_000, 3);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(96, 64, 0.5);
    // A fixed NOCS box: the default one would grow with the added means.
    let settings = RenderSettings { nocs_box: Some(([-0.1; 3], [0.1; 3])), ..Default::default() };
    let before = render_gpu(&model, &pose, &camera, &settings);
    // Large, opaque Gaussians behind the camera and between it and the near plane.
    let inverse = pose.inverse();
    for z in [-0.3, -0.001, 0.005] {
        let p = inverse.transform(&Vector3::new(0.0, 0.0, z));
        model.means.push([p.x as f32, p.y as f32, p.z as f32]);
        model.log_scales.push([0.2f32.ln(); 3]);
        model.rotations.push([1.0, 0.0, 0.0, 0.0]);
        model.opacity_logits.push(8.0);
        model.sh.extend(std::iter::repeat_n([1.0, 1.0, 1.0], 16));
    }
    let after = render_gpu(&model, &pose, &camera, &settings);
    assert!(before.alpha.iter().any(|&a| a > 0.5), "the scene must show something");
    assert_identical(&before, &after, "with and without Gaussians behind the camera");
}

#[test]
fn empty_and_invisible_models_give_the_background() {
    let background = [0.2, 0.4, 0.6];
    let settings = RenderSettings { background, ..Default::default() };
    let camera = camera_for(40, 24, 0.5);
    let mut r = rng(10);
    let model = random_model(&mut r, 500, 1);
    let behind = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, -1.0));
    for (model, what) in [(GaussianModel::default(), "empty model"), (model, "all behind the camera")] {
        let out = render_gpu(&model, &behind, &camera, &settings);
        assert!(out.rgb.iter().all(|&c| c == background), "{what}: rgb is not the background");
        assert!(out.alpha.iter().all(|&a| a == 0.0), "{what}: alpha");
        assert!(out.depth.iter().chain(out.nocs.iter().flatten()).all(|&v| v == 0.0), "{what}: depth, nocs");
        assert!(out.final_transmittance.iter().all(|&t| t == 1.0), "{what}: transmittance");
        assert!(out.last_contributor.iter().all(|&l| l == 0), "{what}: last contributor");
    }
}

#[test]
fn bad_input_is_refused_and_the_device_stays_usable() {
    let mut r = rng(11);
    let model = random_model(&mut r, 300, 0);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(32, 32, 0.5);
    let settings = RenderSettings::default();
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;

    let mut nan_model = model.clone();
    nan_model.means[17][1] = f32::NAN;
    assert!(matches!(GpuModel::upload(ctx, &nan_model), Err(RenderError::InvalidModel(_))));
    let mut short_model = model.clone();
    short_model.opacity_logits.pop();
    assert!(matches!(GpuModel::upload(ctx, &short_model), Err(RenderError::InvalidModel(_))));

    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    let mut nan_pose = pose;
    nan_pose.translation.y = f64::NAN;
    assert!(matches!(renderer.render(ctx, &gpu_model, &nan_pose, &camera, &settings), Err(RenderError::NonFinitePose)));
    let empty = Camera { width: 0, ..camera };
    assert!(matches!(
        renderer.render(ctx, &gpu_model, &pose, &empty, &settings),
        Err(RenderError::EmptyCamera { width: 0, height: 32 })
    ));
    let bad_near = RenderSettings { near: f64::NAN, ..Default::default() };
    assert!(matches!(renderer.render(ctx, &gpu_model, &pose, &camera, &bad_near), Err(RenderError::InvalidSettings(_))));

    let frame = renderer.render(ctx, &gpu_model, &pose, &camera, &settings).expect("a good render after bad ones");
    let out = frame.read(ctx).expect("read");
    let reference = reference_frame(&model, &pose, &camera, &settings, SHARED_TILE_SIZE);
    assert_matches_reference(&out, &reference, "after refusals");
}

#[test]
fn a_model_larger_than_one_storage_binding_is_refused() {
    let guard = gpu();
    let ctx = &guard.0;
    let limit = ctx.max_storage_binding();
    // SH degree 3 stores 192 bytes per Gaussian; only try where that stays small.
    if limit > 256 << 20 {
        eprintln!("skipped: this adapter binds {limit} bytes");
        return;
    }
    let n = (limit / 192 + 1) as usize;
    let model = GaussianModel {
        means: vec![[0.0; 3]; n],
        log_scales: vec![[0.0; 3]; n],
        rotations: vec![[1.0, 0.0, 0.0, 0.0]; n],
        opacity_logits: vec![0.0; n],
        sh_degree: 3,
        sh: vec![[0.0; 3]; 16 * n],
    };
    match GpuModel::upload(ctx, &model) {
        Err(RenderError::BufferTooLarge { buffer: "sh", bytes, limit: l, .. }) => {
            assert!(bytes > l && l == limit, "{bytes} vs {l}");
        }
        other => panic!("expected BufferTooLarge for sh, got {:?}", other.err()),
    }
}


/// The rasterizer chunks get workgroups only where the longest tile list
/// reaches (render_chunk_args.wgsl against its CPU mirror), for a scene whose
/// lists span many chunks and one whose lists all fit in the first.
#[test]
fn chunk_dispatches_follow_the_longest_tile_list() {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let mut r = rng(9);
    let (long_model, long_camera) = scene_past_the_loop_cap(&mut rng(7));
    let short_model = random_model(&mut r, 3_000, 1);
    let short_pose = random_pose(&mut r, 0.6);
    for (model, pose, camera) in [(&long_model, Se3::identity(), long_camera), (&short_model, short_pose, camera_for(96, 80, 0.6))] {
        let gpu_model = GpuModel::upload(ctx, model).expect("upload");
        let frame = renderer.render(ctx, &gpu_model, &pose, &camera, &RenderSettings::default()).expect("render");
        let longest = frame.read_tile_lists(ctx).expect("tile lists").iter().map(|list| list.len() as u32).max().unwrap_or(0);
        let m = frame.num_intersections();
        let tiles = frame.tile_size().tiles(camera.width, camera.height);
        let (forward, backward) = frame.read_chunk_workgroups(ctx).expect("chunk arguments");
        let forward_chunks = m.div_ceil(render::CHUNK_LEN).max(1);
        let backward_chunks = m.div_ceil(render::BACKWARD_CHUNK_LEN).max(1);
        assert_eq!(forward, render::chunk_workgroups(longest, forward_chunks, render::CHUNK_LEN, tiles), "forward, longest list {longest}");
        assert_eq!(backward, render::chunk_workgroups(longest, backward_chunks, render::BACKWARD_CHUNK_LEN, tiles), "backward");
        let busy = forward.iter().filter(|w| w[0] > 0).count() as u32;
        assert_eq!(busy, longest.div_ceil(render::CHUNK_LEN).max(1), "forward chunks with work, {m} intersections");
    }
}

/// A batch of poses renders each one exactly as it renders alone, to the
/// bit: at both tile sizes, into a garbage-filled frame, with a height that
/// is not a whole number of tiles (each view's band is padded to whole tile
/// rows), a view that shows nothing, and views whose splats run off the top
/// and the bottom of the image, where a band must not reach into its
/// neighbours. A batched frame has no single image.
#[test]
fn a_batch_of_poses_renders_each_as_it_renders_alone() {
    let mut r = rng(13);
    let model = random_model(&mut r, 6_000, 3);
    let camera = camera_for(90, 70, 0.6);
    let shifted = |pose: Se3, dy: f64| Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, dy, 0.0));
    let behind = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, -1.0));
    let poses = [random_pose(&mut r, 0.6), shifted(random_pose(&mut r, 0.6), 0.09), behind, shifted(random_pose(&mut r, 0.5), -0.08), random_pose(&mut r, 0.7)];
    let settings = RenderSettings { background: [0.2, 0.7, 0.4], ..Default::default() };
    let guard = gpu();
    let ctx = &guard.0;
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    for tile in [TileSize::Px8, TileSize::Px16] {
        let mut renderer = Renderer::with_tile_size(ctx, tile);
        let singles: Vec<RenderOutput> = poses
            .iter()
            .map(|pose| renderer.render(ctx, &gpu_model, pose, &camera, &settings).expect("render").read(ctx).expect("read back"))
            .collect();
        let edge_rows = |out: &RenderOutput, y: u32| (0..out.width).any(|x| out.alpha[(y * out.width + x) as usize] > 0.01);
        assert!(edge_rows(&singles[1], camera.height - 1) && edge_rows(&singles[3], 0), "views 2 and 4 must run off the image");
        assert!(singles[2].alpha.iter().all(|&a| a == 0.0));
        let mut frame = GpuFrame::new(ctx);
        frame.fill_with_garbage(ctx);
        renderer.render_views_into(ctx, &mut frame, &gpu_model, &poses, &camera, &settings).expect("batch");
        let views = frame.read_views(ctx).expect("read views");
        assert_eq!((views.len(), frame.views()), (poses.len(), poses.len() as u32));
        for (k, (batched, single)) in views.iter().zip(&singles).enumerate() {
            assert_identical(batched, single, &format!("{}-px tiles, view {k} of the batch and alone", tile.pixels()));
        }
        assert!(frame.camera().is_none() && frame.read(ctx).is_err(), "a batch has no single image");
        renderer.render_views_into(ctx, &mut frame, &gpu_model, &poses[..1], &camera, &settings).expect("one view");
        assert_identical(&frame.read(ctx).expect("read"), &singles[0], "a batch of one");
        assert!(matches!(renderer.render_views_into(ctx, &mut frame, &gpu_model, &[], &camera, &settings), Err(RenderError::InvalidSettings(_))));
        let mut nan = poses;
        nan[3].translation.x = f64::NAN;
        assert!(matches!(renderer.render_views_into(ctx, &mut frame, &gpu_model, &nan, &camera, &settings), Err(RenderError::NonFinitePose)));
    }
}
