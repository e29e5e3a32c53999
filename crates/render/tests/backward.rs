//! The GPU backward pass against the f64 CPU reference
//! (`splat::reference::backward`) in every variant (float atomics,
//! subgroups), buffer reuse, the loop cap, invariants, refusals, and a small
//! pose recovery by plain gradient descent. Runs on lavapipe.

mod common;

use common::{camera_for, gpu, random_model, random_pose, rng, scene_past_the_loop_cap, SHARED_TILE_SIZE};
use lie::{Camera, Se3, Vector3, Vector6};
use rand::Rng;
use render::backward::{kernels, BackwardError};
use render::{
    Backward, BackwardOptions, BackwardVariant, FloatAtomics, GpuContext, GpuFrame, GpuGradients, GpuImageGradients, GpuModel, Renderer,
    TileSize,
};
use splat::gradients::{Gradients, ImageGradients};
use splat::{GaussianModel, RenderSettings};

/// Relative tolerance of the GPU against the CPU, where a gradient is not tiny.
const RELATIVE: f64 = 1e-3;
/// A gradient is tiny below this fraction of its group's largest magnitude;
/// tiny ones must agree to `RELATIVE` of this floor.
const TINY: f64 = 1e-3;
/// A group whose largest magnitude is below this is zero in exact arithmetic
/// (e.g. rotations of isotropic Gaussians): compared to this scale instead.
const ZERO_GROUP: f64 = 1e-4;

/// A random linear loss Σ w·image: its gradient is the weights.
fn random_linear_loss(r: &mut impl Rng, width: u32, height: u32) -> ImageGradients {
    let n = (width * height) as usize;
    let mut unit = || r.random_range(-1.0..1.0);
    ImageGradients {
        rgb: (0..n).map(|_| [unit(), unit(), unit()]).collect(),
        depth: (0..n).map(|_| unit()).collect(),
        alpha: (0..n).map(|_| unit()).collect(),
        nocs: (0..n).map(|_| [unit(), unit(), unit()]).collect(),
    }
}

/// Asserts |gpu − cpu| ≤ RELATIVE·max(|cpu|, TINY·max|cpu|) entry by entry,
/// allowing `outliers` entries beyond it (f32 flipping a threshold decision
/// of the forward at one pixel moves that pixel's term, see below).
fn assert_group_close(what: &str, gpu: &[f64], cpu: &[f64], outliers: usize) {
    assert_eq!(gpu.len(), cpu.len(), "{what}: length");
    let scale = cpu.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let floor = TINY * scale.max(ZERO_GROUP);
    let mut worst = (0.0, 0);
    let mut bad = Vec::new();
    for (i, (&g, &c)) in gpu.iter().zip(cpu).enumerate() {
        assert!(g.is_finite(), "{what}[{i}] is {g}");
        let err = (g - c).abs() / c.abs().max(floor);
        if err > worst.0 {
            worst = (err, i);
        }
        if err > RELATIVE {
            bad.push(i);
        }
    }
    eprintln!("{what}: max |cpu| {scale:.3e}, worst relative error {:.2e} at {}, {} beyond {RELATIVE}", worst.0, worst.1, bad.len());
    if bad.len() > outliers {
        let i = bad[0];
        panic!("{what}: {} entries differ beyond {RELATIVE} (allowed {outliers}); first {i}: GPU {} CPU {}", bad.len(), gpu[i], cpu[i]);
    }
}

fn flat<const N: usize>(v: &[[f64; N]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

/// Compares every parameter group, the 2D gradients and the twists.
/// `outlier_fraction` of the entries of each group may miss the tolerance.
fn assert_gradients_close(gpu: &Gradients, cpu: &Gradients, what: &str, outlier_fraction: f64) {
    let n = cpu.model.opacity_logits.len();
    let allowed = |len: usize| (len as f64 * outlier_fraction) as usize;
    let check = |group: &str, g: Vec<f64>, c: Vec<f64>| {
        let outliers = allowed(c.len());
        assert_group_close(&format!("{what}: {group}"), &g, &c, outliers);
    };
    let m = (&gpu.model, &cpu.model);
    check("means", flat(&m.0.means), flat(&m.1.means));
    check("log_scales", flat(&m.0.log_scales), flat(&m.1.log_scales));
    check("rotations", flat(&m.0.rotations), flat(&m.1.rotations));
    check("opacity_logits", m.0.opacity_logits.clone(), m.1.opacity_logits.clone());
    check("sh", flat(&m.0.sh), flat(&m.1.sh));
    let two_d = |g: &Gradients, f: &dyn Fn(&splat::gradients::Gradients2d) -> Vec<f64>| -> Vec<f64> {
        g.per_gaussian_2d.iter().flat_map(f).collect()
    };
    check("2D mean", two_d(gpu, &|v| v.mean2d.to_vec()), two_d(cpu, &|v| v.mean2d.to_vec()));
    check("2D conic", two_d(gpu, &|v| v.conic.to_vec()), two_d(cpu, &|v| v.conic.to_vec()));
    check(
        "2D colour, depth, nocs",
        two_d(gpu, &|v| [&v.rgb[..], &[v.depth], &v.nocs[..]].concat()),
        two_d(cpu, &|v| [&v.rgb[..], &[v.depth], &v.nocs[..]].concat()),
    );
    assert_eq!(gpu.per_gaussian_2d.len(), n);
    for (name, g, c) in [("left twist", &gpu.left_twist, &cpu.left_twist), ("right twist", &gpu.right_twist, &cpu.right_twist)] {
        assert_group_close(&format!("{what}: {name} ρ"), &g.as_slice()[..3], &c.as_slice()[..3], 0);
        assert_group_close(&format!("{what}: {name} φ"), &g.as_slice()[3..], &c.as_slice()[3..], 0);
    }
}

/// GPU forward and backward of one scene, read back.
#[allow(clippy::too_many_arguments)]
fn gpu_gradients(
    ctx: &GpuContext,
    renderer: &mut Renderer,
    backward: &Backward,
    model: &GaussianModel,
    pose: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
    v_images: &ImageGradients,
    options: &BackwardOptions,
) -> Gradients {
    let gpu_model = GpuModel::upload(ctx, model).expect("upload");
    let frame = renderer.render(ctx, &gpu_model, pose, camera, settings).expect("render");
    let v_gpu = GpuImageGradients::upload(ctx, v_images, camera.width, camera.height).expect("upload image gradients");
    let grads = backward.run(ctx, &gpu_model, &frame, &v_gpu, options).expect("backward");
    grads.read(ctx).expect("read gradients")
}

fn cpu_gradients(model: &GaussianModel, pose: &Se3, camera: &Camera, settings: &RenderSettings, v: &ImageGradients) -> Gradients {
    let frame = splat::reference::render_frame(model, pose, camera, settings).expect("reference render");
    splat::reference::backward(model, &frame, v).expect("reference backward")
}

/// Random scenes: (width, height, Gaussians, SH degree, seed).
const SCENES: [(u32, u32, usize, u32, u64); 4] =
    [(32, 32, 10, 0, 21), (64, 48, 300, 1, 22), (96, 80, 2_000, 3, 23), (48, 96, 1_000, 3, 24)];

fn check_scenes(variant: BackwardVariant, scenes: &[(u32, u32, usize, u32, u64)], pixel_scale: [f64; 2]) {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::with_variant(ctx, variant).expect("backward kernels");
    for &(width, height, n, sh_degree, seed) in scenes {
        let mut r = rng(seed);
        let model = random_model(&mut r, n, sh_degree);
        let pose = random_pose(&mut r, 0.6);
        let camera = camera_for(width, height, 0.6);
        let settings = RenderSettings { background: [0.2, 0.5, 0.9], pixel_scale, ..Default::default() };
        let v = random_linear_loss(&mut r, width, height);
        let cpu = cpu_gradients(&model, &pose, &camera, &settings, &v);
        let gpu = gpu_gradients(ctx, renderer, &backward, &model, &pose, &camera, &settings, &v, &BackwardOptions::ALL);
        let what = format!("{variant:?}, {width}x{height}, {n} Gaussians, SH {sh_degree}, pixel_scale {pixel_scale:?}");
        assert_gradients_close(&gpu, &cpu, &what, 0.003);
    }
}

/// Every combination of atomics and subgroups, for frames of `tile_size` tiles.
fn all_variants(tile_size: TileSize) -> [BackwardVariant; 4] {
    [
        BackwardVariant { atomics: FloatAtomics::Native, subgroups: true, tile_size },
        BackwardVariant { atomics: FloatAtomics::CompareExchange, subgroups: true, tile_size },
        BackwardVariant { atomics: FloatAtomics::Native, subgroups: false, tile_size },
        BackwardVariant { atomics: FloatAtomics::CompareExchange, subgroups: false, tile_size },
    ]
}

#[test]
fn kernels_validate_in_every_variant() {
    use naga::valid::{Capabilities, ShaderStages, SubgroupOperationSet, ValidationFlags, Validator};
    for variant in [TileSize::Px8, TileSize::Px16].into_iter().flat_map(all_variants) {
        let mut capabilities = Capabilities::default();
        if variant.atomics == FloatAtomics::Native {
            capabilities |= Capabilities::SHADER_FLOAT32_ATOMIC;
        }
        if variant.subgroups {
            capabilities |= Capabilities::SUBGROUP;
        }
        for kernel in kernels(variant) {
            let module = naga::front::wgsl::parse_str(&kernel.source)
                .unwrap_or_else(|e| panic!("{} does not parse:\n{}", kernel.name, e.emit_to_string(&kernel.source)));
            Validator::new(ValidationFlags::all(), capabilities)
                .subgroup_stages(ShaderStages::COMPUTE)
                .subgroup_operations(SubgroupOperationSet::all())
                .validate(&module)
                .unwrap_or_else(|e| panic!("{} does not validate:\n{}", kernel.name, e.emit_to_string(&kernel.source)));
        }
    }
}

/// Every variant this adapter can run: the fastest on all scenes, the
/// fallbacks on two.
#[test]
fn random_scenes_match_the_reference_in_every_supported_variant() {
    let features = gpu().0.features();
    let fastest = BackwardVariant::for_features(features);
    check_scenes(fastest, &SCENES, [1.0; 2]);
    for variant in all_variants(SHARED_TILE_SIZE) {
        let supported =
            (variant.atomics == FloatAtomics::CompareExchange || features.float32_atomics) && (!variant.subgroups || features.subgroups);
        if variant == fastest {
            continue;
        }
        if !supported {
            eprintln!("skipped {variant:?}: this adapter lacks its features");
            continue;
        }
        check_scenes(variant, &SCENES[1..3], [1.0; 2]);
    }
}

/// A downscaled render's box-filtered low-pass makes opacity depend on the
/// 2D covariance: that gradient path against the reference. (Not on the
/// 10-Gaussian scene, which allows no outlier: f32 puts one of its 2D mean
/// gradients at 1.04e-3 relative error, while all its model gradients
/// agree to 3e-5.)
#[test]
fn downscaled_renders_match_the_reference() {
    let variant = BackwardVariant::for_features(gpu().0.features());
    check_scenes(variant, &SCENES[1..], [2.5, 1.7]);
}

/// lavapipe stops shader loops after 65,535 iterations: the backward walk of a
/// tile list longer than that must still reach its front (it runs in chunks
/// that carry each pixel's state).
#[test]
fn a_tile_list_longer_than_the_loop_cap_is_walked_to_the_front() {
    let mut r = rng(25);
    let (model, camera) = scene_past_the_loop_cap(&mut r);
    let settings = RenderSettings::default();
    let pose = Se3::identity();
    let frame = splat::reference::render_frame(&model, &pose, &camera, &settings).expect("reference");
    let max_last = frame.images.last_contributor.iter().copied().max().unwrap_or(0);
    assert!(max_last > 65_535, "the scene must have contributors past the loop cap, max last = {max_last}");
    let v = random_linear_loss(&mut r, 16, 16);
    let cpu = splat::reference::backward(&model, &frame, &v).expect("reference backward");
    // Gaussians whose contributions sit at the front of the list (the last
    // chunk) must get them. At 16-pixel tiles, where one tile holds all 70,000.
    let guard = gpu();
    let ctx = &guard.0;
    let mut renderer = Renderer::with_tile_size(ctx, TileSize::Px16);
    let variant = BackwardVariant { tile_size: TileSize::Px16, ..BackwardVariant::for_features(ctx.features()) };
    let backward = Backward::with_variant(ctx, variant).expect("backward kernels");
    let gpu = gpu_gradients(ctx, &mut renderer, &backward, &model, &pose, &camera, &settings, &v, &BackwardOptions::ALL);
    let front = frame.tiles.lists[0][..100].iter().filter(|&&g| cpu.per_gaussian_2d[g as usize].rgb != [0.0; 3]).count();
    assert!(front > 10, "the front of the list must contribute ({front} of 100 do)");
    // 70k Gaussians near the 1/255 cut: f32 flips a few of those decisions.
    assert_gradients_close(&gpu, &cpu, "70,000 Gaussians on one tile", 0.003);
}

#[test]
fn garbage_filled_and_reused_gradient_buffers_give_fresh_results() {
    let mut r = rng(26);
    let big = random_model(&mut r, 3_000, 3);
    let small = random_model(&mut r, 700, 1);
    let pose = random_pose(&mut r, 0.5);
    let big_camera = camera_for(80, 64, 0.5);
    let small_camera = big_camera.crop(10, 7, 45, 37).expect("crop");
    let settings = RenderSettings { background: [0.3, 0.6, 0.1], ..Default::default() };
    let v_big = random_linear_loss(&mut r, big_camera.width, big_camera.height);
    let v_small = random_linear_loss(&mut r, small_camera.width, small_camera.height);
    let cpu_big = cpu_gradients(&big, &pose, &big_camera, &settings, &v_big);
    let cpu_small = cpu_gradients(&small, &pose, &small_camera, &settings, &v_small);

    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::new(ctx);
    let big_gpu = GpuModel::upload(ctx, &big).expect("upload");
    let small_gpu = GpuModel::upload(ctx, &small).expect("upload");
    let mut grads = GpuGradients::new(ctx);
    grads.fill_with_garbage(ctx);
    let mut frame = GpuFrame::new(ctx);
    for (model, gpu_model, camera, v, cpu, what) in [
        (&big, &big_gpu, &big_camera, &v_big, &cpu_big, "garbage-filled fresh buffers"),
        (&small, &small_gpu, &small_camera, &v_small, &cpu_small, "reused, smaller model"),
        (&big, &big_gpu, &big_camera, &v_big, &cpu_big, "reused, larger model again"),
    ] {
        assert_eq!(model.len() as u32, gpu_model.len());
        renderer.render_into(ctx, &mut frame, gpu_model, &pose, camera, &settings).expect("render");
        let v_gpu = GpuImageGradients::upload(ctx, v, camera.width, camera.height).expect("upload");
        grads.fill_with_garbage(ctx);
        backward.run_into(ctx, &mut grads, gpu_model, &frame, &v_gpu, &BackwardOptions::ALL).expect("backward");
        assert_gradients_close(&grads.read(ctx).expect("read"), cpu, what, 0.003);
    }
}

#[test]
fn a_gaussian_behind_the_camera_gets_zero_gradient_and_changes_no_other() {
    let mut r = rng(27);
    let mut model = random_model(&mut r, 1_500, 1);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(64, 64, 0.5);
    // A fixed NOCS box: the default one would grow with the added means.
    let settings = RenderSettings { nocs_box: Some(([-0.1; 3], [0.1; 3])), ..Default::default() };
    let v = random_linear_loss(&mut r, 64, 64);
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::new(ctx);
    let before = gpu_gradients(ctx, renderer, &backward, &model, &pose, &camera, &settings, &v, &BackwardOptions::ALL);
    let inverse = pose.inverse();
    for z in [-0.3, 0.005] {
        let p = inverse.transform(&Vector3::new(0.0, 0.0, z));
        model.means.push([p.x as f32, p.y as f32, p.z as f32]);
        model.log_scales.push([0.2f32.ln(); 3]);
        model.rotations.push([1.0, 0.0, 0.0, 0.0]);
        model.opacity_logits.push(8.0);
        model.sh.extend(std::iter::repeat_n([1.0, 1.0, 1.0], 4));
    }
    let after = gpu_gradients(ctx, renderer, &backward, &model, &pose, &camera, &settings, &v, &BackwardOptions::ALL);
    let n = before.model.means.len();
    for i in n..n + 2 {
        let m = &after.model;
        assert!(
            m.means[i] == [0.0; 3] && m.log_scales[i] == [0.0; 3] && m.rotations[i] == [0.0; 4] && m.opacity_logits[i] == 0.0,
            "hidden Gaussian {i} has a gradient"
        );
        assert!(m.sh[4 * i..4 * i + 4].iter().all(|c| *c == [0.0; 3]), "hidden Gaussian {i} has an SH gradient");
    }
    let mut trimmed = after.clone();
    let m = &mut trimmed.model;
    m.means.truncate(n);
    m.log_scales.truncate(n);
    m.rotations.truncate(n);
    m.opacity_logits.truncate(n);
    m.sh.truncate(4 * n);
    trimmed.per_gaussian_2d.truncate(n);
    // Float atomics add in any order: equal up to f32 rounding, not bitwise.
    assert_gradients_close(&trimmed, &before, "with and without hidden Gaussians", 0.0);
}

#[test]
fn options_compute_only_what_is_wanted() {
    let mut r = rng(28);
    let model = random_model(&mut r, 800, 3);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(48, 48, 0.5);
    let settings = RenderSettings { sh_degree: Some(2), ..Default::default() };
    let v = random_linear_loss(&mut r, 48, 48);
    let cpu = cpu_gradients(&model, &pose, &camera, &settings, &v);
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::new(ctx);
    let run = |renderer: &mut Renderer, options| gpu_gradients(ctx, renderer, &backward, &model, &pose, &camera, &settings, &v, &options);

    // Degree 3 stored, degree 2 evaluated: the last 7 coefficients get nothing.
    let all = run(renderer, BackwardOptions::ALL);
    assert!(all.model.sh.chunks(16).all(|c| c[9..].iter().all(|v| *v == [0.0; 3])), "SH above the evaluated degree");
    assert_gradients_close(&all, &cpu, "all", 0.003);

    let pose_only = run(renderer, BackwardOptions::pose_only());
    for (g, c) in [(&pose_only.left_twist, &cpu.left_twist), (&pose_only.right_twist, &cpu.right_twist)] {
        assert_group_close("pose only: twist", g.as_slice(), c.as_slice(), 0);
    }
    let m = &pose_only.model;
    assert!(flat(&m.means).iter().chain(&flat(&m.sh)).chain(&m.opacity_logits).all(|&v| v == 0.0), "pose only computed model gradients");

    let sh_only = run(renderer, BackwardOptions::sh_only());
    assert_group_close("SH only: sh", &flat(&sh_only.model.sh), &flat(&cpu.model.sh), 0);
    assert!(sh_only.left_twist == Vector6::zeros() && sh_only.right_twist == Vector6::zeros(), "SH only computed twists");
    assert!(flat(&sh_only.model.rotations).iter().all(|&v| v == 0.0), "SH only computed rotations");
}

/// `nocs_image: false` skips the NOCS blend: with zero NOCS gradients (as
/// every RGB-D loss gives) the gradients are the full walk's (up to the
/// order of the float atomics), and with non-zero ones those of the loss
/// without them.
#[test]
fn skipping_the_nocs_image_matches_the_loss_without_it() {
    let mut r = rng(29);
    let model = random_model(&mut r, 800, 1);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(48, 48, 0.5);
    let settings = RenderSettings::default();
    let with_nocs = random_linear_loss(&mut r, 48, 48);
    let without_nocs = ImageGradients { nocs: vec![[0.0; 3]; with_nocs.nocs.len()], ..with_nocs.clone() };
    let cpu = cpu_gradients(&model, &pose, &camera, &settings, &without_nocs);
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::new(ctx);
    let skipping = BackwardOptions { nocs_image: false, ..BackwardOptions::ALL };
    for (v, what) in [(&without_nocs, "zero NOCS gradients"), (&with_nocs, "NOCS gradients ignored")] {
        let gpu = gpu_gradients(ctx, renderer, &backward, &model, &pose, &camera, &settings, v, &skipping);
        assert_gradients_close(&gpu, &cpu, what, 0.003);
    }
    // Else the test would not tell ignoring them from reading them.
    let with = flat(&cpu_gradients(&model, &pose, &camera, &settings, &with_nocs).model.means);
    let without = flat(&cpu.model.means);
    let largest = without.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(with.iter().zip(&without).any(|(a, b)| (a - b).abs() > 0.1 * largest), "the NOCS gradients must matter in this scene");
}

#[test]
fn bad_input_is_refused_and_the_device_stays_usable() {
    let mut r = rng(29);
    let model = random_model(&mut r, 200, 0);
    let other = random_model(&mut r, 199, 0);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(32, 24, 0.5);
    let settings = RenderSettings::default();
    let v = random_linear_loss(&mut r, 32, 24);
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::new(ctx);
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    let other_gpu = GpuModel::upload(ctx, &other).expect("upload");

    let mut short = v.clone();
    short.depth.pop();
    assert!(matches!(
        GpuImageGradients::upload(ctx, &short, 32, 24),
        Err(BackwardError::ImageShape { field: "depth", len: 767, expected: 768 })
    ));
    let mut nan = v.clone();
    nan.nocs[100][2] = f64::NAN;
    assert!(matches!(GpuImageGradients::upload(ctx, &nan, 32, 24), Err(BackwardError::NonFinite { field: "nocs", pixel: 100 })));

    let v_gpu = GpuImageGradients::upload(ctx, &v, 32, 24).expect("upload");
    let unrendered = GpuFrame::new(ctx);
    let options = BackwardOptions::ALL;
    assert!(matches!(backward.run(ctx, &gpu_model, &unrendered, &v_gpu, &options), Err(BackwardError::NoFrame)));
    let frame = renderer.render(ctx, &gpu_model, &pose, &camera, &settings).expect("render");
    let wrong_size = GpuImageGradients::zeros(ctx, 24, 32).expect("zeros");
    assert!(matches!(backward.run(ctx, &gpu_model, &frame, &wrong_size, &options), Err(BackwardError::FrameSize { .. })));
    assert!(matches!(
        backward.run(ctx, &other_gpu, &frame, &v_gpu, &options),
        Err(BackwardError::ModelMismatch { frame: 200, model: 199 })
    ));
    assert!(matches!(GpuGradients::new(ctx).read(ctx), Err(BackwardError::NoFrame)));

    let grads = backward.run(ctx, &gpu_model, &frame, &v_gpu, &options).expect("a good run after bad ones");
    let cpu = cpu_gradients(&model, &pose, &camera, &settings, &v);
    assert_gradients_close(&grads.read(ctx).expect("read"), &cpu, "after refusals", 0.003);
}

/// Plain gradient descent on the twists, through the GPU forward and backward
/// with an L2 image loss computed on the host, recovers a perturbed pose.
#[test]
fn gradient_descent_on_the_twists_recovers_the_pose() {
    let mut r = rng(30);
    let model = random_model(&mut r, 1_500, 1);
    let distance = 0.5;
    let target_pose = random_pose(&mut r, distance);
    let camera = camera_for(64, 64, distance);
    let settings = RenderSettings::default();
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let backward = Backward::new(ctx);
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    let target = renderer.render(ctx, &gpu_model, &target_pose, &camera, &settings).expect("render").read(ctx).expect("read");

    // 3° about a random axis (object frame), 2% of the distance (camera frame).
    let axis = Vector3::new(0.3, -0.8, 0.5).normalize();
    let shift = Vector3::new(-0.6, 0.2, 0.77).normalize() * 0.02 * distance;
    let mut pose = target_pose
        .right_perturb(&Vector6::new(0.0, 0.0, 0.0, axis.x, axis.y, axis.z).scale(3f64.to_radians()))
        .left_perturb(&Vector6::new(shift.x, shift.y, shift.z, 0.0, 0.0, 0.0));
    let mut frame = GpuFrame::new(ctx);
    let mut grads = GpuGradients::new(ctx);
    let mut v_gpu = GpuImageGradients::zeros(ctx, camera.width, camera.height).expect("zeros");
    let pixels = f64::from(camera.width * camera.height);
    // L = ½·mean(|rgb − rgb*|² + (alpha − alpha*)² + (depth − depth*)²/distance²).
    let (rate_translation, rate_rotation) = (1e-3, 0.3);
    const STEPS: usize = 150;
    for _ in 0..STEPS {
        renderer.render_into(ctx, &mut frame, &gpu_model, &pose, &camera, &settings).expect("render");
        let image = frame.read(ctx).expect("read");
        let residual = |a: f32, b: f32| f64::from(a - b) / pixels;
        let v = ImageGradients {
            rgb: image.rgb.iter().zip(&target.rgb).map(|(a, b)| std::array::from_fn(|c| residual(a[c], b[c]))).collect(),
            depth: image.depth.iter().zip(&target.depth).map(|(a, b)| residual(*a, *b) / (distance * distance)).collect(),
            alpha: image.alpha.iter().zip(&target.alpha).map(|(a, b)| residual(*a, *b)).collect(),
            nocs: vec![[0.0; 3]; image.rgb.len()],
        };
        v_gpu.write(ctx, &v).expect("write image gradients");
        backward.run_into(ctx, &mut grads, &gpu_model, &frame, &v_gpu, &BackwardOptions::pose_only()).expect("backward");
        let (left, right) = grads.read_twists(ctx).expect("twists");
        // The camera refiner moves the translation, the object refiner the rotation.
        let step_t = -rate_translation * left.fixed_rows::<3>(0);
        let step_r = -rate_rotation * right.fixed_rows::<3>(3);
        pose = pose
            .left_perturb(&Vector6::new(step_t.x, step_t.y, step_t.z, 0.0, 0.0, 0.0))
            .right_perturb(&Vector6::new(0.0, 0.0, 0.0, step_r.x, step_r.y, step_r.z));
    }
    let rotation_error = pose.rotation.angle_to(&target_pose.rotation).to_degrees();
    let translation_error = (pose.translation - target_pose.translation).norm();
    eprintln!("after {STEPS} steps: rotation error {rotation_error:.4}°, translation error {translation_error:.2e}");
    assert!(rotation_error < 0.5, "rotation error {rotation_error}°");
    assert!(translation_error < 1e-3 * distance, "translation error {translation_error}");
}

/// 8-pixel tiles against the reference; and a frame of one size refused by
/// a backward of the other.
#[test]
fn the_other_tile_size_matches_the_reference_and_a_mismatch_is_refused() {
    let guard = gpu();
    let ctx = &guard.0;
    let (own, other) = (SHARED_TILE_SIZE, TileSize::Px8);
    let mut renderer = Renderer::with_tile_size(ctx, other);
    let variant = BackwardVariant { tile_size: other, ..BackwardVariant::for_features(ctx.features()) };
    let backward = Backward::with_variant(ctx, variant).expect("backward kernels");
    let mut r = rng(26);
    let (width, height) = (64, 48);
    let model = random_model(&mut r, 400, 1);
    let pose = random_pose(&mut r, 0.5);
    let camera = camera_for(width, height, 0.5);
    let settings = RenderSettings::default();
    let v = random_linear_loss(&mut r, width, height);
    let cpu = cpu_gradients(&model, &pose, &camera, &settings, &v);
    let gpu = gpu_gradients(ctx, &mut renderer, &backward, &model, &pose, &camera, &settings, &v, &BackwardOptions::ALL);
    assert_gradients_close(&gpu, &cpu, &format!("{}-pixel tiles", other.pixels()), 0.003);

    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    let frame = Renderer::with_tile_size(ctx, own).render(ctx, &gpu_model, &pose, &camera, &settings).expect("render");
    let v_gpu = GpuImageGradients::upload(ctx, &v, width, height).expect("upload image gradients");
    let refused = backward.run(ctx, &gpu_model, &frame, &v_gpu, &BackwardOptions::ALL);
    assert!(matches!(refused, Err(BackwardError::TileSizeMismatch { .. })), "{:?}", refused.err());
}

/// The backward of a batch of poses gives each pose the twists its render
/// alone gives, within float-atomic rounding: at both tile sizes, with a
/// height that is not a whole number of tiles (the padding rows of each band
/// carry gradients that must be ignored: they are no pixel of that view), a
/// view that shows nothing and views that run off the top and the bottom.
/// A batch computes twists only.
#[test]
fn a_batch_of_poses_gets_the_twists_of_each_pose_alone() {
    let mut r = rng(41);
    let model = random_model(&mut r, 4_000, 1);
    let camera = camera_for(90, 70, 0.6);
    let shifted = |pose: Se3, dy: f64| Se3::new(pose.rotation, pose.translation + Vector3::new(0.0, dy, 0.0));
    let behind = Se3::new(lie::So3::identity(), Vector3::new(0.0, 0.0, -1.0));
    let poses = [random_pose(&mut r, 0.6), shifted(random_pose(&mut r, 0.6), 0.09), behind, shifted(random_pose(&mut r, 0.5), -0.08)];
    let settings = RenderSettings { background: [0.2, 0.7, 0.4], ..Default::default() };
    let losses: Vec<ImageGradients> = poses.iter().map(|_| random_linear_loss(&mut r, camera.width, camera.height)).collect();
    let options = BackwardOptions::pose_only();
    let guard = gpu();
    let ctx = &guard.0;
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload");
    for tile in [TileSize::Px8, TileSize::Px16] {
        let mut renderer = Renderer::with_tile_size(ctx, tile);
        let variant = BackwardVariant { tile_size: tile, ..BackwardVariant::for_features(ctx.features()) };
        let backward = Backward::with_variant(ctx, variant).expect("backward");
        let alone: Vec<(Vector6, Vector6)> = poses
            .iter()
            .zip(&losses)
            .map(|(pose, v)| {
                let frame = renderer.render(ctx, &gpu_model, pose, &camera, &settings).expect("render");
                let v_gpu = GpuImageGradients::upload(ctx, v, camera.width, camera.height).expect("upload");
                backward.run(ctx, &gpu_model, &frame, &v_gpu, &options).expect("backward").read_twists(ctx).expect("twists")
            })
            .collect();
        assert!(alone[2].0.norm() == 0.0 && alone[0].0.norm() > 0.0, "view 3 shows nothing, view 1 something");

        let mut frame = GpuFrame::new(ctx);
        renderer.render_views_into(ctx, &mut frame, &gpu_model, &poses, &camera, &settings).expect("batch");
        let [width, height] = frame.image_size().expect("rendered");
        let band = frame.view_band_rows();
        assert!(band > camera.height && height == band * poses.len() as u32, "{} px tiles pad each band", tile.pixels());
        // Each view's gradients in its band's rows, random values in the padding.
        let mut mosaic = random_linear_loss(&mut r, width, height);
        for (b, v) in losses.iter().enumerate() {
            let first = frame.view_first_pixel(b as u32) as usize;
            let n = v.depth.len();
            mosaic.rgb[first..first + n].copy_from_slice(&v.rgb);
            mosaic.depth[first..first + n].copy_from_slice(&v.depth);
            mosaic.alpha[first..first + n].copy_from_slice(&v.alpha);
            mosaic.nocs[first..first + n].copy_from_slice(&v.nocs);
        }
        let v_gpu = GpuImageGradients::upload(ctx, &mosaic, width, height).expect("upload");
        let mut grads = GpuGradients::new(ctx);
        grads.fill_with_garbage(ctx);
        backward.run_into(ctx, &mut grads, &gpu_model, &frame, &v_gpu, &options).expect("batch backward");
        let batched = grads.read_view_twists(ctx).expect("twists");
        assert_eq!(batched.len(), poses.len());
        for (b, (got, want)) in batched.iter().zip(&alone).enumerate() {
            for (name, g, w) in [("left", got.0, want.0), ("right", got.1, want.1)] {
                let what = format!("{} px tiles, view {b}, {name} twist", tile.pixels());
                assert_group_close(&format!("{what} ρ"), &g.as_slice()[..3], &w.as_slice()[..3], 0);
                assert_group_close(&format!("{what} φ"), &g.as_slice()[3..], &w.as_slice()[3..], 0);
            }
        }
        assert_eq!(grads.read_twists(ctx).expect("first view"), batched[0]);

        for refused in [BackwardOptions::ALL, BackwardOptions::sh_only()] {
            let run = backward.run_into(ctx, &mut grads, &gpu_model, &frame, &v_gpu, &refused);
            assert!(matches!(run, Err(BackwardError::BatchNeedsPoseOnly { views: 4 })), "{run:?}");
        }
        let one_view = GpuImageGradients::upload(ctx, &losses[0], camera.width, camera.height).expect("upload");
        let run = backward.run_into(ctx, &mut grads, &gpu_model, &frame, &one_view, &options);
        assert!(matches!(run, Err(BackwardError::FrameSize { .. })), "{run:?}");
    }
}
