//! The GPU image loss against the f64 CPU reference
//! (`splat::reference::loss`, with the exposure affine mirrored on the CPU
//! below), the exposure gradient against finite differences, SSIM(x, x),
//! garbage-filled buffers, refusals, and the loss of a GPU render. Runs on
//! lavapipe.

mod common;

use common::{camera_for, gpu, random_model, random_pose, rng};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use lie::Vector6;
use render::loss::{Exposure, ExposureGradient, GpuLoss, GpuLossBatch, GpuObservation, LossError, LossValues, RenderedPixels};
use render::{read_back, Backward, BackwardOptions, GpuContext, GpuFrame, GpuModel, PixelGradient, Span};
use splat::gradients::ImageGradients;
use splat::loss::{LossConfig, Observation};
use splat::reference::loss::loss;
use splat::reference::RasterImages;
use splat::RenderSettings;
use wgpu::util::DeviceExt;

/// `Pixel` of `shaders/render_common.wgsl` (what `GpuFrame::pixels` holds),
/// to hand the loss arbitrary images.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Pixel {
    rgb: [f32; 3],
    depth: f32,
    alpha: f32,
    nocs: [f32; 3],
    transmittance: f32,
    last_contributor: u32,
    done: u32,
}

/// A rendered image set and the observation it is compared with. The render
/// holds f32 values widened to f64, so the CPU and the GPU see the same inputs.
struct Case {
    rendered: RasterImages,
    observed_rgb: Vec<[f32; 3]>,
    observed_depth: Option<Vec<f32>>,
    mask: Option<Vec<bool>>,
    unknown: Option<Vec<bool>>,
    hidden: Option<Vec<bool>>,
    coverage: Option<Vec<f32>>,
}

impl Case {
    fn observation(&self) -> Observation<'_> {
        Observation {
            rgb: &self.observed_rgb,
            depth: self.observed_depth.as_deref(),
            mask: self.mask.as_deref(),
            unknown: self.unknown.as_deref(),
            hidden: self.hidden.as_deref(),
            coverage: self.coverage.as_deref(),
        }
    }

    fn size(&self) -> (u32, u32) {
        (self.rendered.width, self.rendered.height)
    }
}

fn f32_value(r: &mut ChaCha8Rng, range: std::ops::Range<f32>) -> f64 {
    f64::from(r.random_range(range))
}

/// Random colours and alpha (60 % of the pixels above 0.99), a depth sum of
/// alpha × 0.5..1.5, an observation that shares some structure with the
/// render, 20 % of observed depths missing, 80 % of the pixels in the mask.
fn random_case(r: &mut ChaCha8Rng, width: u32, height: u32, with_depth: bool, with_mask: bool) -> Case {
    let n = (width * height) as usize;
    let rgb: Vec<[f64; 3]> = (0..n).map(|_| std::array::from_fn(|_| f32_value(r, 0.0..1.0))).collect();
    let alpha: Vec<f64> =
        (0..n).map(|_| if r.random_bool(0.6) { f32_value(r, 0.99..1.0) } else { f32_value(r, 0.0..0.99) }).collect();
    let depth: Vec<f64> = alpha.iter().map(|&a| f64::from((a * f32_value(r, 0.5..1.5)) as f32)).collect();
    let observed_rgb =
        rgb.iter().map(|c| c.map(|v| (0.7 * v as f32 + 0.3 * r.random::<f32>()).clamp(0.0, 1.0))).collect();
    let observed_depth =
        with_depth.then(|| (0..n).map(|_| if r.random_bool(0.2) { 0.0 } else { r.random_range(0.5..1.5) }).collect());
    let mask = with_mask.then(|| (0..n).map(|_| r.random_bool(0.8)).collect());
    let rendered = RasterImages {
        width,
        height,
        rgb,
        final_transmittance: alpha.iter().map(|a| f64::from((1.0 - a) as f32)).collect(),
        alpha,
        depth,
        nocs: vec![[0.0; 3]; n],
        last_contributor: vec![0; n],
    };
    Case { rendered, observed_rgb, observed_depth, mask, unknown: None, hidden: None, coverage: None }
}

fn upload_rendered(ctx: &GpuContext, images: &RasterImages) -> wgpu::Buffer {
    let pixels: Vec<Pixel> = (0..images.rgb.len())
        .map(|p| Pixel {
            rgb: images.rgb[p].map(|v| v as f32),
            depth: images.depth[p] as f32,
            alpha: images.alpha[p] as f32,
            nocs: images.nocs[p].map(|v| v as f32),
            transmittance: images.final_transmittance[p] as f32,
            last_contributor: images.last_contributor[p],
            done: 1,
        })
        .collect();
    ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("test pixels"),
        contents: bytemuck::cast_slice(&pixels),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

/// The CPU reference with the exposure affine in front: x = scale·rgb + offset,
/// ∂L/∂rgb = scale·∂L/∂x, ∂L/∂scale = Σ ∂L/∂x·rgb, ∂L/∂offset = Σ ∂L/∂x.
/// Also returns Σ|∂L/∂x·rgb| and Σ|∂L/∂x| per channel, the scale of the
/// exposure sums' rounding.
fn cpu_loss(case: &Case, config: &LossConfig, exposure: &Exposure) -> (LossValues, ImageGradients, ExposureGradient) {
    let scale = exposure.scale.map(f64::from);
    let offset = exposure.offset.map(f64::from);
    let mut exposed = case.rendered.clone();
    for c in &mut exposed.rgb {
        *c = std::array::from_fn(|k| scale[k] * c[k] + offset[k]);
    }
    let (terms, mut grads) = loss(&exposed, &case.observation(), config).expect("CPU loss");
    let mut v_exposure = ExposureGradient::default();
    let mut magnitude = ExposureGradient::default();
    for (v, rgb) in grads.rgb.iter_mut().zip(&case.rendered.rgb) {
        for k in 0..3 {
            v_exposure.v_scale[k] += v[k] * rgb[k];
            v_exposure.v_offset[k] += v[k];
            magnitude.v_scale[k] += (v[k] * rgb[k]).abs();
            magnitude.v_offset[k] += v[k].abs();
            v[k] *= scale[k];
        }
    }
    (LossValues { terms, v_exposure }, grads, magnitude)
}

fn gpu_loss(
    ctx: &GpuContext,
    loss: &mut GpuLoss,
    rendered: &wgpu::Buffer,
    observed: &GpuObservation,
    config: &LossConfig,
    exposure: &Exposure,
) -> (LossValues, ImageGradients) {
    let rendered = RenderedPixels::new(rendered, observed.width(), observed.height()).expect("pixel buffer");
    let values = loss.evaluate(ctx, rendered, observed, config, exposure).expect("GPU loss");
    (values, loss.read_gradients(ctx).expect("read gradients"))
}

fn flat(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// The tolerances, and why:
/// - L1 and depth L1: f32 sums of n non-negative values in a fixed tree
///   (8 serial, then 8 + 2 tree levels at most here) err by ~20 ulp: 1e-5
///   relative.
/// - D-SSIM: each pixel's SSIM comes from variances E[x²] − μ² that cancel
///   in f32 (absolute error ~1e-7, against C2 = 9e-4 in flat windows), so
///   each 1 − s may be off by ~1e-6 absolute and their mean by as much:
///   2e-6 absolute (≤ 3e-5 relative for these images, whose D-SSIM ≥ 0.09).
/// - ∂L/∂rgb: each entry is the blur's adjoint of the SSIM map's derivatives
///   (~363 f32 terms of size ~1/(3n) that partly cancel) plus the L1's
///   ±λ/(3·count); measured against the image's largest entry: 1e-4 of it.
/// - ∂L/∂depth: exactly ±β/count or 0 in both: 1e-6 relative.
/// - ∂L/∂scale, ∂L/∂offset: sums of n·3 signed terms; f32 rounding scales
///   with Σ|term|: 1e-5 of that.
fn assert_matches(
    gpu: &(LossValues, ImageGradients),
    cpu: &(LossValues, ImageGradients, ExposureGradient),
    what: &str,
) {
    let ((g, gv), (c, cv, magnitude)) = (gpu, cpu);
    let (gt, ct) = (g.terms, c.terms);
    let error = |a: f64, b: f64| {
        if b == 0.0 {
            (a - b).abs()
        } else {
            ((a - b) / b).abs()
        }
    };
    eprintln!(
        "{what}: relative error l1 {:.1e}, depth_l1 {:.1e}, total {:.1e}; D-SSIM {:.6} |Δ| {:.1e}",
        error(gt.l1, ct.l1),
        error(gt.depth_l1, ct.depth_l1),
        error(gt.total, ct.total),
        ct.dssim,
        (gt.dssim - ct.dssim).abs()
    );
    let relative = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * b.abs();
    assert!(relative(gt.l1, ct.l1, 1e-5), "{what}: l1 {} vs {}", gt.l1, ct.l1);
    assert!(relative(gt.depth_l1, ct.depth_l1, 1e-5), "{what}: depth_l1 {} vs {}", gt.depth_l1, ct.depth_l1);
    assert!((gt.dssim - ct.dssim).abs() <= 2e-6, "{what}: dssim {} vs {}", gt.dssim, ct.dssim);
    assert!(relative(gt.silhouette, ct.silhouette, 1e-5), "{what}: silhouette {} vs {}", gt.silhouette, ct.silhouette);
    assert!(relative(gt.total, ct.total, 1e-5), "{what}: total {} vs {}", gt.total, ct.total);

    let (g_rgb, c_rgb) = (flat(&gv.rgb), flat(&cv.rgb));
    let scale = max_abs(&c_rgb);
    let worst = g_rgb.iter().zip(&c_rgb).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("{what}: ∂L/∂rgb max |cpu| {scale:.3e}, max |Δ| {:.2e} of it", worst / scale);
    for (i, (a, b)) in g_rgb.iter().zip(&c_rgb).enumerate() {
        assert!((a - b).abs() <= 1e-4 * scale, "{what}: ∂L/∂rgb[{}][{}] GPU {a} CPU {b}", i / 3, i % 3);
    }
    for (p, (a, b)) in gv.depth.iter().zip(&cv.depth).enumerate() {
        assert!(relative(*a, *b, 1e-6), "{what}: ∂L/∂depth[{p}] GPU {a} CPU {b}");
    }
    // ∂L/∂alpha = 2σ(s − coverage)·s′/count, s(alpha) through one f32 exp.
    let alpha_scale = max_abs(&cv.alpha);
    for (p, (a, b)) in gv.alpha.iter().zip(&cv.alpha).enumerate() {
        assert!((a - b).abs() <= 1e-5 * alpha_scale, "{what}: ∂L/∂alpha[{p}] GPU {a} CPU {b}");
    }
    assert!(flat(&gv.nocs).iter().all(|&v| v == 0.0), "{what}: ∂L/∂nocs is 0");

    let pairs = [
        (g.v_exposure.v_scale, c.v_exposure.v_scale, magnitude.v_scale, "scale"),
        (g.v_exposure.v_offset, c.v_exposure.v_offset, magnitude.v_offset, "offset"),
    ];
    for (gpu, cpu, magnitude, name) in pairs {
        for k in 0..3 {
            assert!(
                (gpu[k] - cpu[k]).abs() <= 1e-5 * magnitude[k],
                "{what}: ∂L/∂{name}[{k}] GPU {} CPU {} (Σ|terms| {})",
                gpu[k],
                cpu[k],
                magnitude[k]
            );
        }
    }
}

#[test]
fn random_images_match_the_reference() {
    let guard = gpu();
    let ctx = &guard.0;
    // One loss for all cases: its buffers grow and are reused across sizes.
    let mut gpu_loss_state = GpuLoss::new(ctx);
    let tinted = Exposure { scale: [1.1, 0.9, 1.05], offset: [-0.02, 0.03, 0.0] };
    let no_threshold = LossConfig { min_rendered_alpha: None, ..LossConfig::default() };
    let half = LossConfig { min_rendered_alpha: Some(0.5), depth_weight: 0.1, ..LossConfig::default() };
    let silhouette = LossConfig { silhouette_weight: 0.8, ..LossConfig::default() };
    // (width, height, depth, mask, unknown, config, exposure)
    let cases = [
        (37, 29, false, false, false, LossConfig::default(), Exposure::default()),
        (64, 64, true, true, false, LossConfig::default(), tinted),
        (128, 96, true, true, false, no_threshold, Exposure::global(0.9, 0.05)),
        (128, 96, true, false, false, half.clone(), tinted),
        (37, 29, false, true, false, LossConfig::default(), Exposure::default()),
        (64, 64, true, true, true, LossConfig::default(), tinted),
        (96, 72, true, false, true, half, Exposure::default()),
        // The silhouette term: against the mask's 0/1, then against a coverage.
        (64, 48, false, true, true, silhouette.clone(), tinted),
        (48, 64, true, true, true, silhouette.clone(), Exposure::default()),
        (37, 29, false, false, false, silhouette, Exposure::default()),
        // Narrower and shorter than the 11-pixel window, and than a blur run.
        (7, 3, false, true, false, LossConfig::default(), Exposure::default()),
    ];
    for (seed, (width, height, with_depth, with_mask, with_unknown, config, exposure)) in cases.into_iter().enumerate()
    {
        let mut case = random_case(&mut rng(seed as u64), width, height, with_depth, with_mask);
        // A block hidden by another object, plus scattered pixels.
        case.unknown = with_unknown.then(|| {
            (0..width * height).map(|p| (p % width < width / 3 && p / width > height / 2) || p % 11 == 0).collect()
        });
        // Pixels another object may hide, for the silhouette term to leave out
        // where the mask does not claim them.
        case.hidden = (config.silhouette_weight > 0.0).then(|| (0..width * height).map(|p| p % 13 < 3).collect());
        // The coverage (a mask binned from a finer one) on the even cases.
        case.coverage = (config.silhouette_weight > 0.0 && seed % 2 == 0).then(|| {
            let mut r = rng(100 + seed as u64);
            (0..width * height).map(|_| if r.random_bool(0.5) { f32::from(r.random_bool(0.5)) } else { r.random() }).collect()
        });
        let what = format!(
            "{width}x{height}, depth {with_depth}, mask {with_mask}, unknown {with_unknown}, coverage {}, {config:?}, {exposure:?}",
            case.coverage.is_some()
        );
        let observed = gpu_loss_state.upload_observation(ctx, width, height, &case.observation()).expect("upload");
        let rendered = upload_rendered(ctx, &case.rendered);
        let gpu = gpu_loss(ctx, &mut gpu_loss_state, &rendered, &observed, &config, &exposure);
        assert_matches(&gpu, &cpu_loss(&case, &config, &exposure), &what);
    }
}

#[test]
fn exposure_gradient_matches_finite_differences() {
    let guard = gpu();
    let ctx = &guard.0;
    let mut loss = GpuLoss::new(ctx);
    let mut r = rng(10);
    let (width, height) = (48, 40);
    let mut case = random_case(&mut r, width, height, false, true);
    // A darker observation keeps x − y ≥ 0.03·rgb > 0, so the steps below
    // cross no kink of the L1 and the loss is smooth in the exposure.
    for c in &mut case.rendered.rgb {
        *c = c.map(|v| v.max(0.1));
    }
    for (o, c) in case.observed_rgb.iter_mut().zip(&case.rendered.rgb) {
        *o = std::array::from_fn(|k| (0.5 * c[k] * (1.0 + 0.4 * r.random::<f64>())) as f32);
    }
    let config = LossConfig::default();
    let base = Exposure { scale: [1.0, 0.95, 1.05], offset: [0.01, 0.0, -0.01] };
    let observed = loss.upload_observation(ctx, width, height, &case.observation()).expect("upload");
    let rendered = upload_rendered(ctx, &case.rendered);
    let (values, _) = gpu_loss(ctx, &mut loss, &rendered, &observed, &config, &base);
    let total = |loss: &mut GpuLoss, exposure: Exposure| {
        gpu_loss(ctx, loss, &rendered, &observed, &config, &exposure).0.terms.total
    };
    // f32 sums make the total noisy at ~1e-7; a step of 1e-2 keeps that far
    // below the derivatives (~1e-1) while the O(step²) error stays ~1e-5.
    let step = 1e-2;
    let scale_of = |v: &ExposureGradient| v.v_scale.iter().chain(&v.v_offset).fold(0.0f64, |m, x| m.max(x.abs()));
    let largest = scale_of(&values.v_exposure);
    for k in 0..6 {
        let shifted = |d: f32| {
            let mut e = base;
            if k < 3 {
                e.scale[k] += d;
            } else {
                e.offset[k - 3] += d;
            }
            e
        };
        let fd = (total(&mut loss, shifted(step)) - total(&mut loss, shifted(-step))) / (2.0 * f64::from(step));
        let analytic = if k < 3 { values.v_exposure.v_scale[k] } else { values.v_exposure.v_offset[k - 3] };
        eprintln!("parameter {k}: analytic {analytic:.6e}, finite difference {fd:.6e}");
        assert!(
            (analytic - fd).abs() <= 2e-3 * largest,
            "parameter {k}: analytic {analytic} vs finite difference {fd}"
        );
    }
    let (v_scale, v_offset) = values.v_exposure.global();
    assert_eq!(v_scale, values.v_exposure.v_scale.iter().sum::<f64>());
    assert_eq!(v_offset, values.v_exposure.v_offset.iter().sum::<f64>());
}

#[test]
fn ssim_of_an_image_with_itself_is_one_with_zero_gradient() {
    let guard = gpu();
    let ctx = &guard.0;
    let mut loss = GpuLoss::new(ctx);
    let (width, height) = (40, 33);
    let mut case = random_case(&mut rng(11), width, height, false, false);
    case.observed_rgb = case.rendered.rgb.iter().map(|c| c.map(|v| v as f32)).collect();
    let observed = loss.upload_observation(ctx, width, height, &case.observation()).expect("upload");
    let rendered = upload_rendered(ctx, &case.rendered);
    let config = LossConfig::default();
    let (values, grads) = gpu_loss(ctx, &mut loss, &rendered, &observed, &config, &Exposure::default());
    assert_eq!(values.terms.l1, 0.0);
    eprintln!("D-SSIM(x, x) = {:.2e}", values.terms.dssim);
    assert!(values.terms.dssim.abs() < 1e-6, "D-SSIM {}", values.terms.dssim);

    // Against the gradient of a slightly different observation: the
    // stationary point leaves f32 rounding only.
    let mut noisy = case.observed_rgb.clone();
    let mut r = rng(12);
    for c in &mut noisy {
        *c = c.map(|v| v + r.random_range(-0.05..0.05));
    }
    let perturbed = loss
        .upload_observation(ctx, width, height, &Observation { rgb: &noisy, depth: None, mask: None, unknown: None, hidden: None, coverage: None })
        .expect("upload");
    let (_, noisy_grads) = gpu_loss(ctx, &mut loss, &rendered, &perturbed, &config, &Exposure::default());
    let (at_minimum, away) = (max_abs(&flat(&grads.rgb)), max_abs(&flat(&noisy_grads.rgb)));
    eprintln!("max |∂L/∂rgb| at x = y: {at_minimum:.2e}, with noise: {away:.2e}");
    assert!(at_minimum <= 1e-4 * away, "∂L/∂rgb at x = y is {at_minimum}, {away} with noise");
}

#[test]
fn garbage_in_fresh_buffers_changes_nothing() {
    let guard = gpu();
    let ctx = &guard.0;
    let case = random_case(&mut rng(13), 70, 45, true, true);
    let (width, height) = case.size();
    let config = LossConfig::default();
    let exposure = Exposure { scale: [1.2, 1.0, 0.8], offset: [0.0, 0.1, -0.1] };
    let rendered = upload_rendered(ctx, &case.rendered);
    let bits = |(values, grads): &(LossValues, ImageGradients)| {
        let t = values.terms;
        let mut v = vec![t.total, t.l1, t.dssim, t.depth_l1];
        v.extend(values.v_exposure.v_scale.iter().chain(&values.v_exposure.v_offset));
        v.extend(flat(&grads.rgb).iter().chain(&grads.depth).chain(&grads.alpha).chain(&flat(&grads.nocs)));
        v.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    };

    let mut loss = GpuLoss::new(ctx);
    let observed = loss.upload_observation(ctx, width, height, &case.observation()).expect("upload");
    let first = gpu_loss(ctx, &mut loss, &rendered, &observed, &config, &exposure);
    assert_matches(&first, &cpu_loss(&case, &config, &exposure), "before garbage");
    loss.fill_with_garbage(ctx);
    let again = gpu_loss(ctx, &mut loss, &rendered, &observed, &config, &exposure);
    assert_eq!(bits(&first), bits(&again), "same inputs, same bits, whatever the buffers held");

    // A fresh loss whose buffers are sized by a larger image and then filled
    // with garbage, and the observation uploaded through it.
    let mut fresh = GpuLoss::new(ctx);
    let large = random_case(&mut rng(14), 90, 80, true, true);
    let large_observed = fresh.upload_observation(ctx, 90, 80, &large.observation()).expect("upload");
    let large_rendered = upload_rendered(ctx, &large.rendered);
    gpu_loss(ctx, &mut fresh, &large_rendered, &large_observed, &config, &exposure);
    fresh.fill_with_garbage(ctx);
    let observed = fresh.upload_observation(ctx, width, height, &case.observation()).expect("upload");
    let from_fresh = gpu_loss(ctx, &mut fresh, &rendered, &observed, &config, &exposure);
    assert_eq!(bits(&first), bits(&from_fresh), "a grown, garbage-filled loss gives the same bits");
}

#[test]
fn bad_inputs_are_typed_errors() {
    let guard = gpu();
    let ctx = &guard.0;
    let mut loss = GpuLoss::new(ctx);
    let case = random_case(&mut rng(15), 9, 7, true, true);
    let (width, height) = case.size();
    assert!(matches!(loss.read_values(ctx), Err(LossError::NotEvaluated)));
    assert!(matches!(loss.image_gradients(), Err(LossError::NotEvaluated)));

    let short_rgb = &case.observed_rgb[1..];
    let err = loss.upload_observation(ctx, width, height, &Observation { rgb: short_rgb, ..case.observation() });
    assert!(matches!(err, Err(LossError::SizeMismatch { field: "rgb", len: 62, expected: 63, .. })), "{err:?}");
    let short_mask = &case.mask.as_deref().expect("mask")[..10];
    let err =
        loss.upload_observation(ctx, width, height, &Observation { mask: Some(short_mask), ..case.observation() });
    assert!(matches!(err, Err(LossError::SizeMismatch { field: "mask", len: 10, .. })), "{err:?}");
    let err = loss.upload_observation(
        ctx,
        width,
        height,
        &Observation { unknown: Some(&[false; 62][..]), ..case.observation() },
    );
    assert!(matches!(err, Err(LossError::SizeMismatch { field: "unknown", len: 62, .. })), "{err:?}");
    let err = loss.upload_observation(
        ctx,
        width,
        height,
        &Observation { depth: Some(&[1.0f32; 64][..]), ..case.observation() },
    );
    assert!(matches!(err, Err(LossError::SizeMismatch { field: "depth", len: 64, .. })), "{err:?}");
    assert!(matches!(
        loss.upload_observation(ctx, 0, 7, &case.observation()),
        Err(LossError::ImageSize { width: 0, .. })
    ));

    // The first bad pixel, in row-major order, is the one reported.
    let mut nan_rgb = case.observed_rgb.clone();
    nan_rgb[3 * width as usize + 4][1] = f32::NAN;
    nan_rgb[5 * width as usize][0] = f32::NAN;
    let err = loss.upload_observation(ctx, width, height, &Observation { rgb: &nan_rgb, ..case.observation() });
    assert!(matches!(err, Err(LossError::NonFinite { field: "rgb", x: 4, y: 3, .. })), "{err:?}");
    let mut bad_depth = case.observed_depth.clone().expect("depth");
    bad_depth[2 * width as usize + 8] = f32::INFINITY;
    let err =
        loss.upload_observation(ctx, width, height, &Observation { depth: Some(&bad_depth), ..case.observation() });
    assert!(matches!(err, Err(LossError::NonFinite { field: "depth", x: 8, y: 2, .. })), "{err:?}");
    let err = loss.upload_observation(
        ctx,
        width,
        height,
        &Observation { coverage: Some(&[0.5f32; 62][..]), ..case.observation() },
    );
    assert!(matches!(err, Err(LossError::SizeMismatch { field: "coverage", len: 62, .. })), "{err:?}");
    for bad in [1.5f32, -0.1, f32::NAN] {
        let mut coverage = vec![0.5f32; 63];
        coverage[width as usize + 2] = bad;
        let err =
            loss.upload_observation(ctx, width, height, &Observation { coverage: Some(&coverage), ..case.observation() });
        assert!(matches!(err, Err(LossError::CoverageRange { x: 2, y: 1, .. })), "{bad}: {err:?}");
    }

    let observed = loss.upload_observation(ctx, width, height, &case.observation()).expect("upload");
    let other = random_case(&mut rng(16), 7, 9, false, false);
    let other_rendered = upload_rendered(ctx, &other.rendered);
    let rendered = RenderedPixels::new(&other_rendered, 7, 9).expect("pixel buffer");
    let err = loss.evaluate(ctx, rendered, &observed, &LossConfig::default(), &Exposure::default());
    assert!(matches!(err, Err(LossError::FrameSize { observed_width: 9, rendered_width: 7, .. })), "{err:?}");
    assert!(matches!(RenderedPixels::new(&other_rendered, 9, 9), Err(LossError::PixelBufferTooSmall { .. })));
    assert!(matches!(RenderedPixels::of_frame(&GpuFrame::new(ctx)), Err(LossError::NoRender)));

    let rendered_buffer = upload_rendered(ctx, &case.rendered);
    let rendered = RenderedPixels::new(&rendered_buffer, width, height).expect("pixel buffer");
    let nan_weight = LossConfig { l1_weight: f64::NAN, ..LossConfig::default() };
    let err = loss.evaluate(ctx, rendered, &observed, &nan_weight, &Exposure::default());
    assert!(matches!(err, Err(LossError::NonFiniteSetting { field: "l1_weight", .. })), "{err:?}");
    let err = loss.evaluate(ctx, rendered, &observed, &LossConfig::default(), &Exposure::global(f32::INFINITY, 0.0));
    assert!(matches!(err, Err(LossError::NonFiniteSetting { field: "exposure scale", .. })), "{err:?}");
    assert!(matches!(loss.read_values(ctx), Err(LossError::NotEvaluated)), "a refused call invalidates the results");
    // The refusals left the loss usable.
    loss.evaluate(ctx, rendered, &observed, &LossConfig::default(), &Exposure::default()).expect("a good evaluation");
}

#[test]
fn loss_of_a_gpu_render_matches_the_cpu_loss_of_its_images() {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let mut r = rng(17);
    let model = random_model(&mut r, 3_000, 1);
    let pose = random_pose(&mut r, 0.6);
    let camera = camera_for(96, 80, 0.6);
    let settings = RenderSettings { background: [0.2, 0.1, 0.3], ..Default::default() };
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload model");
    let frame = renderer.render(ctx, &gpu_model, &pose, &camera, &settings).expect("render");
    let images = frame.read(ctx).expect("read back");
    let widen = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
    let rendered = RasterImages {
        width: images.width,
        height: images.height,
        rgb: images.rgb.iter().map(|c| c.map(f64::from)).collect(),
        depth: widen(&images.depth),
        alpha: widen(&images.alpha),
        nocs: images.nocs.iter().map(|c| c.map(f64::from)).collect(),
        final_transmittance: widen(&images.final_transmittance),
        last_contributor: images.last_contributor.clone(),
    };
    let covered = images.alpha.iter().filter(|&&a| a > 0.99).count();
    assert!(covered > 500, "the render should cover part of the image ({covered} px opaque)");

    // The observation: the render seen through another exposure and noise.
    let n = rendered.rgb.len();
    let observed_rgb: Vec<[f32; 3]> =
        images.rgb.iter().map(|c| c.map(|v| (0.9 * v + 0.05 + r.random_range(-0.05..0.05)).clamp(0.0, 1.0))).collect();
    let observed_depth: Vec<f32> =
        (0..n).map(|p| if images.alpha[p] > 0.5 { images.depth[p] / images.alpha[p] + 0.01 } else { 0.0 }).collect();
    let mask: Vec<bool> = images.alpha.iter().map(|&a| a > 0.3).collect();
    let case = Case { rendered, observed_rgb, observed_depth: Some(observed_depth), mask: Some(mask), unknown: None, hidden: None, coverage: None };
    let config = LossConfig::default();
    let exposure = Exposure::global(1.1, -0.03);

    let mut loss = GpuLoss::new(ctx);
    let observed = loss.upload_observation(ctx, camera.width, camera.height, &case.observation()).expect("upload");
    let values = loss
        .evaluate(ctx, RenderedPixels::of_frame(&frame).expect("a rendered frame"), &observed, &config, &exposure)
        .expect("GPU loss");
    let gpu = (values, loss.read_gradients(ctx).expect("read gradients"));
    assert_matches(&gpu, &cpu_loss(&case, &config, &exposure), "GPU render");
    let v_images = loss.image_gradients().expect("gradients");
    assert_eq!((v_images.width(), v_images.height()), (camera.width, camera.height));
}

/// The batched loss gives every view of a batch render, each under its own
/// exposure, the loss and the image gradients that view gets alone, to the
/// bit, in that view's band of one gradient image; the batched backward of
/// those gradients gives each view its own twists. A wrong number of
/// exposures is refused and leaves nothing readable.
#[test]
fn a_batch_of_views_gets_the_loss_of_each_view_alone() {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let mut r = rng(23);
    let model = random_model(&mut r, 3_000, 1);
    let camera = camera_for(90, 70, 0.6);
    let poses = [random_pose(&mut r, 0.6), random_pose(&mut r, 0.6), random_pose(&mut r, 0.55)];
    let exposures = [Exposure::global(1.0, 0.0), Exposure::global(1.2, -0.05), Exposure { scale: [0.9, 1.0, 1.1], offset: [0.02, 0.0, -0.01] }];
    let settings = RenderSettings { background: [0.2, 0.1, 0.3], ..Default::default() };
    let gpu_model = GpuModel::upload(ctx, &model).expect("upload model");
    // The observation: a render at another pose, with depth and a mask.
    let seen = renderer.render(ctx, &gpu_model, &random_pose(&mut r, 0.6), &camera, &settings).expect("render").read(ctx).expect("read");
    let depth: Vec<f32> = seen.depth.iter().zip(&seen.alpha).map(|(&d, &a)| if a > 0.5 { d / a } else { 0.0 }).collect();
    let mask: Vec<bool> = seen.alpha.iter().map(|&a| a > 0.3).collect();
    let observation =
        Observation { rgb: &seen.rgb, depth: Some(&depth), mask: Some(&mask), unknown: None, hidden: None, coverage: None };
    let config = LossConfig { depth_weight: 0.5, ..LossConfig::default() };
    let backward = Backward::new(ctx);
    let options = BackwardOptions::pose_only();

    let mut loss = GpuLoss::new(ctx);
    let observed = loss.upload_observation(ctx, camera.width, camera.height, &observation).expect("upload");
    let alone: Vec<(LossValues, Vec<PixelGradient>, (Vector6, Vector6))> = poses
        .iter()
        .zip(&exposures)
        .map(|(pose, exposure)| {
            let frame = renderer.render(ctx, &gpu_model, pose, &camera, &settings).expect("render");
            let values = loss.evaluate(ctx, RenderedPixels::of_frame(&frame).expect("frame"), &observed, &config, exposure).expect("loss");
            let v_images = loss.image_gradients().expect("gradients");
            let count = u64::from(camera.width * camera.height);
            let pixels = read_back(ctx, &[Span { buffer: v_images.buffer(), first: 0, count }]).expect("read gradients");
            let twists = backward.run(ctx, &gpu_model, &frame, v_images, &options).expect("backward").read_twists(ctx).expect("twists");
            (values, pixels, twists)
        })
        .collect();
    assert!(alone.windows(2).all(|w| w[0].0.terms.total != w[1].0.terms.total), "the views differ");

    let mut batch = GpuLossBatch::new(ctx);
    assert!(matches!(batch.image_gradients(), Err(LossError::NotEvaluated)));
    let observed = batch.upload_observation(ctx, camera.width, camera.height, &observation).expect("upload");
    let mut frame = GpuFrame::new(ctx);
    renderer.render_views_into(ctx, &mut frame, &gpu_model, &poses, &camera, &settings).expect("batch");
    for _ in 0..2 {
        // The second evaluation reuses every buffer.
        let values = batch.evaluate(ctx, &frame, &observed, &config, &exposures).expect("batch loss");
        let v_images = batch.image_gradients().expect("gradients");
        let [width, height] = frame.image_size().expect("rendered");
        assert_eq!((v_images.width(), v_images.height()), (width, height));
        let twists = backward.run(ctx, &gpu_model, &frame, v_images, &options).expect("backward").read_view_twists(ctx).expect("twists");
        for (b, (want, got)) in alone.iter().zip(values.iter().zip(&twists)).enumerate() {
            assert_eq!(got.0, &want.0, "view {b}: loss and exposure gradient");
            let first = u64::from(frame.view_first_pixel(b as u32));
            let pixels: Vec<PixelGradient> =
                read_back(ctx, &[Span { buffer: v_images.buffer(), first, count: want.1.len() as u64 }]).expect("read");
            assert!(pixels == want.1, "view {b}: image gradients");
            for (name, g, w) in [("left", got.1 .0, want.2 .0), ("right", got.1 .1, want.2 .1)] {
                let err = (g - w).norm() / w.norm();
                assert!(err < 1e-4, "view {b}, {name} twist: relative error {err:.2e}, batch {g:?} alone {w:?}");
            }
        }
    }
    let refused = batch.evaluate(ctx, &frame, &observed, &config, &exposures[..2]);
    assert!(matches!(refused, Err(LossError::ExposureCount { exposures: 2, views: 3 })), "{refused:?}");
    assert!(matches!(batch.image_gradients(), Err(LossError::NotEvaluated)));
}
