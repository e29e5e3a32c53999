//! The GPU binning of a render into a coarser crop, and its transpose on
//! image gradients, against their CPU mirrors in `splat::binning`, and the
//! refusals. Runs on lavapipe.

mod common;

use common::{camera_for, gpu, random_model, random_pose, rng};
use rand::Rng;
use render::{read_back, BinningError, GpuBinning, GpuImageGradients, GpuModel, Span};
use splat::binning::Binning;
use splat::gradients::ImageGradients;
use splat::RenderSettings;

/// Fine and coarse sizes: uneven bins of 1–3 pixels, one side not binned.
const CASES: [([u32; 2], [u32; 2]); 3] = [([53, 41], [20, 17]), ([64, 30], [64, 13]), ([97, 97], [32, 40])];

#[test]
fn binned_renders_match_the_cpu_mirror() {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let mut r = rng(71);
    let mut binning = GpuBinning::new(ctx);
    for (fine, coarse) in CASES {
        let host = random_model(&mut r, 400, 1);
        let model = GpuModel::upload(ctx, &host).unwrap();
        let camera = camera_for(fine[0], fine[1], 0.5);
        let pose = random_pose(&mut r, 0.5);
        let frame = renderer.render(ctx, &model, &pose, &camera, &RenderSettings::default()).unwrap();
        let layout = Binning::new(fine, coarse).unwrap();
        binning.bin(ctx, &frame, layout).unwrap();
        let gpu = binning.read(ctx).unwrap();
        let cpu = layout.bin(&frame.read(ctx).unwrap());
        assert_eq!((gpu.width, gpu.height), (coarse[0], coarse[1]));
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-6 + 1e-5 * b.abs();
        for p in 0..gpu.rgb.len() {
            let pairs = [gpu.rgb[p], gpu.nocs[p], [gpu.depth[p], gpu.alpha[p], gpu.final_transmittance[p]]]
                .into_iter()
                .flatten()
                .zip([cpu.rgb[p], cpu.nocs[p], [cpu.depth[p], cpu.alpha[p], cpu.final_transmittance[p]]].into_iter().flatten());
            for (g, c) in pairs {
                assert!(close(g, c), "{fine:?} → {coarse:?}, pixel {p}: {g} vs {c}");
            }
            assert_eq!(gpu.last_contributor[p], cpu.last_contributor[p]);
        }
        assert!(cpu.alpha.iter().any(|&a| a > 0.5), "{fine:?}: the object is in view");
    }
}

#[test]
fn spread_gradients_match_the_cpu_mirror() {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let mut r = rng(72);
    let mut binning = GpuBinning::new(ctx);
    let host = random_model(&mut r, 50, 0);
    let model = GpuModel::upload(ctx, &host).unwrap();
    for (fine, coarse) in CASES {
        let frame = renderer.render(ctx, &model, &random_pose(&mut r, 0.5), &camera_for(fine[0], fine[1], 0.5), &RenderSettings::default()).unwrap();
        let layout = Binning::new(fine, coarse).unwrap();
        binning.bin(ctx, &frame, layout).unwrap();
        let mut v = ImageGradients::zeros(coarse[0], coarse[1]);
        for p in 0..v.depth.len() {
            v.rgb[p] = std::array::from_fn(|_| r.random_range(-1.0..1.0));
            v.nocs[p] = std::array::from_fn(|_| r.random_range(-1.0..1.0));
            (v.depth[p], v.alpha[p]) = (r.random_range(-1.0..1.0), r.random_range(-1.0..1.0));
        }
        let v_coarse = GpuImageGradients::upload(ctx, &v, coarse[0], coarse[1]).unwrap();
        let v_fine = binning.spread(ctx, &v_coarse).unwrap();
        assert_eq!((v_fine.width(), v_fine.height()), (fine[0], fine[1]));
        let n = u64::from(fine[0] * fine[1]);
        let gpu: Vec<[f32; 8]> = read_back(ctx, &[Span { buffer: v_fine.buffer(), first: 0, count: n }]).unwrap();
        let cpu = layout.spread(&v);
        for (p, g) in gpu.iter().enumerate() {
            let c = [cpu.rgb[p][0], cpu.rgb[p][1], cpu.rgb[p][2], cpu.depth[p], cpu.alpha[p], cpu.nocs[p][0], cpu.nocs[p][1], cpu.nocs[p][2]];
            for (k, (&g, c)) in g.iter().zip(c).enumerate() {
                assert!((f64::from(g) - c).abs() < 1e-6, "{fine:?} → {coarse:?}, pixel {p}, field {k}: {g} vs {c}");
            }
        }
    }
}

#[test]
fn refuses_a_frame_or_gradients_of_another_size() {
    let mut guard = gpu();
    let (ctx, renderer) = &mut *guard;
    let mut r = rng(73);
    let mut binning = GpuBinning::new(ctx);
    let model = GpuModel::upload(ctx, &random_model(&mut r, 20, 0)).unwrap();
    let frame = renderer.render(ctx, &model, &random_pose(&mut r, 0.5), &camera_for(40, 30, 0.5), &RenderSettings::default()).unwrap();
    let wrong = Binning::new([41, 30], [20, 15]).unwrap();
    let err = binning.bin(ctx, &frame, wrong).unwrap_err();
    assert!(matches!(err, BinningError::FrameSize { frame_width: 40, fine_width: 41, .. }), "{err}");
    assert!(matches!(binning.read(ctx), Err(BinningError::NotBinned)));
    binning.bin(ctx, &frame, Binning::new([40, 30], [20, 15]).unwrap()).unwrap();
    let v = GpuImageGradients::zeros(ctx, 20, 16).unwrap();
    let err = binning.spread(ctx, &v).unwrap_err();
    assert!(matches!(err, BinningError::GradientSize { width: 20, height: 16, coarse_width: 20, coarse_height: 15 }), "{err}");
}
