//! The CPU reference renderer's forward pass against analytic images and
//! the invariants of `docs/renderer.md`.

mod reference_common;

use lie::{Se3, So3, Vector3};
use reference_common::{camera, model_of, pose_at_distance, random_scene, tilted_pose, Blob};
use splat::reference::{
    project, render, render_frame, tile_lists, CullReason, Projection, RasterImages, RenderError,
    TILE_SIZE,
};
use splat::{GaussianModel, RenderSettings};

fn images(
    model: &GaussianModel,
    pose: &Se3,
    cam: &lie::Camera,
    settings: &RenderSettings,
) -> RasterImages {
    render_frame(model, pose, cam, settings).unwrap().images
}

/// 3DGS's 2D low-pass dilation (pixels²).
const DILATION: f64 = 0.3;

/// The colour channel `ch` of a degree-0 Gaussian as the renderer computes it.
fn dc_colour(model: &GaussianModel, i: usize, ch: usize) -> f64 {
    (f64::from(model.sh[i][ch]) * splat::sh::C0 + 0.5).max(0.0)
}

/// The opacity and standard deviation the renderer reads for Gaussian `i`
/// (the model stores f32 logits and log-scales).
fn opacity_sigma(model: &GaussianModel, i: usize) -> (f64, f64) {
    let opacity = 1.0 / (1.0 + (-f64::from(model.opacity_logits[i])).exp());
    (opacity, f64::from(model.log_scales[i][0]).exp())
}

#[test]
fn isotropic_gaussian_gives_the_analytic_profile() {
    let cam = camera(48, 40, 100.0);
    let z = 2.0;
    // Offset so the centre falls between pixels: u = cx + f·x/z.
    let (x, y) = (0.006f32, -0.011f32);
    let colour = [0.9, 0.3, 0.1];
    let model = model_of(&[Blob::iso([x, y, 0.0], 0.03, 0.8, colour)]);
    let settings = RenderSettings {
        background: [0.1, 0.2, 0.3],
        ..RenderSettings::default()
    };
    let img = images(&model, &pose_at_distance(z), &cam, &settings);

    let (opacity, sigma) = opacity_sigma(&model, 0);
    let (x, y) = (f64::from(x), f64::from(y));
    let k = cam.intrinsics;
    let (u0, v0) = (k.cx + k.fx * x / z, k.cy + k.fy * y / z);
    // Σ2 = σ²·J·Jᵀ = (f·σ/z)²·[[1 + (x/z)², xy/z²], [xy/z², 1 + (y/z)²]], plus the dilation.
    let s2 = (k.fx * sigma / z).powi(2);
    let a = s2 * (1.0 + (x / z).powi(2)) + DILATION;
    let b = s2 * x * y / (z * z);
    let c = s2 * (1.0 + (y / z).powi(2)) + DILATION;
    let det = a * c - b * b;
    let mut peak = (0.0, 0, 0);
    for py in 0..cam.height {
        for px in 0..cam.width {
            let (dx, dy) = (u0 - f64::from(px), v0 - f64::from(py));
            let power = -0.5 * (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
            let raw = opacity * power.exp();
            let alpha = if raw < 1.0 / 255.0 { 0.0 } else { raw };
            let idx = (py * cam.width + px) as usize;
            assert!(
                (img.alpha[idx] - alpha).abs() < 1e-12,
                "alpha at ({px},{py}): {} vs {alpha}",
                img.alpha[idx]
            );
            for (ch, &bg) in settings.background.iter().enumerate() {
                let dc = dc_colour(&model, 0, ch);
                let expected = alpha * dc + (1.0 - alpha) * f64::from(bg);
                assert!(
                    (img.rgb[idx][ch] - expected).abs() < 1e-12,
                    "rgb at ({px},{py})"
                );
                assert!((dc - f64::from(colour[ch])).abs() < 1e-6);
            }
            assert!((img.depth[idx] - alpha * z).abs() < 1e-12);
            if img.alpha[idx] > peak.0 {
                peak = (img.alpha[idx], px, py);
            }
        }
    }
    assert_eq!((peak.1, peak.2), (u0.round() as u32, v0.round() as u32));
    assert!(peak.0 > 0.75, "peak alpha {}", peak.0);
}

#[test]
fn stacked_gaussians_blend_front_to_back_with_alpha_weighted_depth() {
    let cam = camera(32, 32, 50.0);
    let z = [2.0, 2.5, 3.0];
    let colours = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    // Listed back to front: the order must come from the depths.
    let blobs: Vec<Blob> = [2, 0, 1]
        .iter()
        .map(|&i| {
            Blob::iso(
                [0.0, 0.0, (z[i] - 2.0) as f32],
                0.3,
                [0.5, 0.6, 0.7][i],
                colours[i],
            )
        })
        .collect();
    let model = model_of(&blobs);
    let img = images(
        &model,
        &pose_at_distance(2.0),
        &cam,
        &RenderSettings::default(),
    );

    // Pixel (15, 15) is (0.5, 0.5) px from the centre (15.5, 15.5).
    let idx = (15 * cam.width + 15) as usize;
    let (mut t, mut depth, mut rgb) = (1.0, 0.0, [0.0; 3]);
    for i in 0..3 {
        let model_index = [1, 2, 0][i];
        let (opacity, sigma) = opacity_sigma(&model, model_index);
        let s2 = (sigma * 50.0 / z[i]).powi(2) + DILATION;
        let alpha = opacity * (-0.5 * 0.5 / s2).exp();
        depth += alpha * t * z[i];
        for (ch, c) in rgb.iter_mut().enumerate() {
            *c += alpha * t * dc_colour(&model, model_index, ch);
        }
        t *= 1.0 - alpha;
    }
    assert!(
        (img.alpha[idx] - (1.0 - t)).abs() < 1e-12,
        "{} vs {}",
        img.alpha[idx],
        1.0 - t
    );
    assert!((img.depth[idx] - depth).abs() < 1e-12);
    for (got, want) in img.rgb[idx].iter().zip(rgb) {
        assert!((got - want).abs() < 1e-12);
    }
    assert_eq!(img.last_contributor[idx], 3);
    assert!((img.final_transmittance[idx] - t).abs() < 1e-15);
    // Expected depth of the surface: between the first and second layers.
    let mean_depth = img.depth[idx] / img.alpha[idx];
    assert!(mean_depth > 2.0 && mean_depth < 2.5, "{mean_depth}");
}

#[test]
fn a_pixel_stops_before_transmittance_falls_below_1e_minus_4() {
    let cam = camera(16, 16, 50.0);
    // Four opaque layers (opacity 0.98, G = 1 exactly at the centre pixel):
    // T = 0.02, 4e-4, then 8e-6 < 1e-4, so only the first two contribute
    // and the walk stops there.
    let mut blobs: Vec<Blob> = (0..4)
        .map(|i| {
            Blob::iso(
                [0.5, 0.5, i as f32 * 0.1],
                0.5,
                0.98,
                [0.2 * i as f32, 0.5, 0.5],
            )
        })
        .collect();
    // Centre each layer exactly on pixel (8, 8): u = 7.5 + 50·x/z, so x = 0.5·z/50.
    for (i, b) in blobs.iter_mut().enumerate() {
        let zi = 2.0 + 0.1 * i as f32;
        b.mean = [0.5 * zi / 50.0, 0.5 * zi / 50.0, 0.1 * i as f32];
    }
    let model = model_of(&blobs);
    let img = images(
        &model,
        &pose_at_distance(2.0),
        &cam,
        &RenderSettings::default(),
    );
    let idx = (8 * cam.width + 8) as usize;
    let (o0, _) = opacity_sigma(&model, 0);
    let (o1, _) = opacity_sigma(&model, 1);
    assert_eq!(img.last_contributor[idx], 2);
    let t = (1.0 - o0) * (1.0 - o1);
    assert!(
        (img.final_transmittance[idx] - t).abs() < 1e-9,
        "{}",
        img.final_transmittance[idx]
    );
    for ch in 0..3 {
        let expected = o0 * dc_colour(&model, 0, ch) + (1.0 - o0) * o1 * dc_colour(&model, 1, ch);
        assert!((img.rgb[idx][ch] - expected).abs() < 1e-12);
    }
}

#[test]
fn contributions_below_1_over_255_are_skipped() {
    let cam = camera(32, 32, 50.0);
    // Too faint anywhere: the image is pure background.
    let faint = model_of(&[Blob::iso([0.0, 0.0, 0.0], 0.2, 0.003, [1.0, 1.0, 1.0])]);
    let settings = RenderSettings {
        background: [0.25, 0.5, 0.75],
        ..RenderSettings::default()
    };
    let img = images(&faint, &pose_at_distance(2.0), &cam, &settings);
    assert!(img.alpha.iter().all(|&a| a == 0.0));
    assert!(img.last_contributor.iter().all(|&l| l == 0));
    assert!(img.rgb.iter().all(|c| c == &[0.25, 0.5, 0.75]));

    // A visible one: alpha jumps from 0 to ≥ 1/255 at the edge of its disc,
    // and every nonzero alpha is at least 1/255.
    let model = model_of(&[Blob::iso([0.0, 0.0, 0.0], 0.2, 0.05, [1.0, 1.0, 1.0])]);
    let img = images(&model, &pose_at_distance(2.0), &cam, &settings);
    let (opacity, sigma) = opacity_sigma(&model, 0);
    let s2 = (sigma * 25.0).powi(2) + DILATION;
    let mut drawn = 0;
    for py in 0..cam.height {
        for px in 0..cam.width {
            let d2 = (f64::from(px) - 15.5).powi(2) + (f64::from(py) - 15.5).powi(2);
            let raw = opacity * (-0.5 * d2 / s2).exp();
            let a = img.alpha[(py * cam.width + px) as usize];
            if raw < 1.0 / 255.0 {
                assert_eq!(a, 0.0);
            } else {
                assert!((a - raw).abs() < 1e-12);
                drawn += 1;
            }
        }
    }
    assert!(drawn > 20 && drawn < 1000, "{drawn} pixels drawn");
}

#[test]
fn a_nearer_gaussian_occludes_and_ties_go_by_index() {
    let cam = camera(32, 32, 50.0);
    let red_near = Blob::iso([0.0, 0.0, -0.5], 0.3, 0.95, [1.0, 0.0, 0.0]);
    let green_far = Blob::iso([0.0, 0.0, 0.5], 0.3, 0.95, [0.0, 1.0, 0.0]);
    let pose = pose_at_distance(2.0);
    let settings = RenderSettings::default();
    let a = images(
        &model_of(&[red_near.clone(), green_far.clone()]),
        &pose,
        &cam,
        &settings,
    );
    let b = images(&model_of(&[green_far, red_near]), &pose, &cam, &settings);
    let idx = (16 * cam.width + 16) as usize;
    assert!(
        a.rgb[idx][0] > 0.9 && a.rgb[idx][1] < 0.1,
        "{:?}",
        a.rgb[idx]
    );
    assert_eq!(a.rgb, b.rgb);

    // Equal depth: the lower index is in front.
    let twins = model_of(&[
        Blob::iso([0.0, 0.0, 0.0], 0.3, 0.9, [1.0, 0.0, 0.0]),
        Blob::iso([0.0, 0.0, 0.0], 0.3, 0.9, [0.0, 0.0, 1.0]),
    ]);
    let projections = project(&twins, &pose, &cam, &settings).unwrap();
    let tiles = tile_lists(&projections, &cam, TILE_SIZE);
    assert!(tiles.lists.iter().all(|l| l == &[0, 1]));
    let img = images(&twins, &pose, &cam, &settings);
    assert!(img.rgb[idx][0] > img.rgb[idx][2]);
}

#[test]
fn tile_lists_are_sorted_by_depth_then_index_and_hold_the_reached_tiles_of_the_rectangles() {
    let cam = camera(64, 48, 60.0);
    let model = random_scene(7, 200, 0);
    let pose = tilted_pose(3.0);
    let projections = project(&model, &pose, &cam, &RenderSettings::default()).unwrap();
    let tiles = tile_lists(&projections, &cam, TILE_SIZE);
    assert_eq!((tiles.tiles_x, tiles.tiles_y), (4, 3));
    for (t, list) in tiles.lists.iter().enumerate() {
        let (tx, ty) = (t as u32 % tiles.tiles_x, t as u32 / tiles.tiles_x);
        let key = |i: &u32| (projections[*i as usize].visible().unwrap().depth, *i);
        assert!(
            list.windows(2).all(|w| key(&w[0]) < key(&w[1])),
            "tile {t} not in (depth, index) order"
        );
        let expected: Vec<u32> = (0..model.len() as u32)
            .filter(|&i| {
                projections[i as usize]
                    .visible()
                    .is_some_and(|g| g.tile_rect.contains(tx, ty) && g.reaches_tile(tx, ty, TILE_SIZE))
            })
            .collect();
        let mut got = list.clone();
        got.sort();
        assert_eq!(got, expected);
    }
    // Rectangle of a splat: tiles from floor((u − e)/16) to floor((u + e)/16) + 1,
    // e the half-width where alpha falls to 1/255.
    for g in projections.iter().filter_map(Projection::visible) {
        let tau = 2.0 * (255.0 * g.opacity).ln();
        let e = (tau * g.cov2d[0]).sqrt();
        assert!((g.extent[0] - e).abs() <= 1e-12 * e, "extent {:?} vs {e}", g.extent);
        let tile = f64::from(TILE_SIZE);
        let lo = ((g.mean2d[0] - e) / tile).floor().clamp(0.0, 4.0) as u32;
        let hi = ((g.mean2d[0] + e) / tile).floor().clamp(-1.0, 3.0) as u32 + 1;
        assert_eq!((g.tile_rect.x_min, g.tile_rect.x_max), (lo, hi));
    }
}

/// d² = Δᵀ·conic·Δ of a splat at pixel position `(x, y)`.
fn form_at(g: &splat::reference::ProjectedGaussian, x: f64, y: f64) -> f64 {
    let (dx, dy) = (x - g.mean2d[0], y - g.mean2d[1]);
    g.conic[0] * dx * dx + 2.0 * g.conic[1] * dx * dy + g.conic[2] * dy * dy
}

#[test]
fn reaches_rect_is_the_ellipse_rectangle_test() {
    // Elongated, turned splats against rectangles all around them: the test
    // must say yes where a point of the rectangle (a 161² grid of it) is
    // inside the alpha ≥ 1/255 ellipse, and no where the grid's least d² is
    // clearly outside (the grid overestimates the least value a little).
    let cam = camera(64, 48, 60.0);
    let mut model = random_scene(11, 300, 0);
    for s in &mut model.log_scales {
        s[0] += 1.5;
    }
    let projections = project(&model, &tilted_pose(3.0), &cam, &RenderSettings::default()).unwrap();
    let (mut yes, mut no) = (0, 0);
    for (n, g) in projections.iter().filter_map(Projection::visible).enumerate() {
        let tau = 2.0 * (255.0 * g.opacity).ln();
        for k in 0..12 {
            let turn = f64::from(k) * std::f64::consts::TAU / 12.0 + n as f64;
            let reach = g.extent[0].max(g.extent[1]) * (0.6 + 0.1 * f64::from(k % 5));
            let corner = [g.mean2d[0] + reach * turn.cos(), g.mean2d[1] + reach * turn.sin()];
            let size = [1.0 + f64::from(k % 4) * 3.0, 1.0 + f64::from(k % 3) * 5.0];
            let (lo, hi) = ([corner[0] - size[0] / 2.0, corner[1] - size[1] / 2.0], [corner[0] + size[0] / 2.0, corner[1] + size[1] / 2.0]);
            let sampled = (0..=160)
                .flat_map(|i| (0..=160).map(move |j| (f64::from(i) / 160.0, f64::from(j) / 160.0)))
                .map(|(i, j)| form_at(g, lo[0] + i * size[0], lo[1] + j * size[1]))
                .fold(f64::INFINITY, f64::min);
            let reaches = g.reaches_rect(lo, hi);
            if sampled <= tau {
                assert!(reaches, "splat {n}, rectangle {k}: a point at d² {sampled} ≤ τ {tau} is not reached");
            } else if sampled > tau * 1.05 + 0.05 {
                assert!(!reaches, "splat {n}, rectangle {k}: least d² ≈ {sampled} > τ {tau}, reached");
            }
            if reaches { yes += 1 } else { no += 1 }
        }
    }
    assert!(yes > 500 && no > 500, "both answers must be exercised: {yes} yes, {no} no");
}

#[test]
fn tile_lists_keep_every_tile_a_splat_draws_in_and_drop_most_of_the_others() {
    // Long turned splats, whose rectangles hold many tiles their ellipse misses.
    let cam = camera(128, 96, 120.0);
    let mut model = random_scene(5, 400, 0);
    for s in &mut model.log_scales {
        s[0] += 1.2;
        s[1] -= 0.5;
    }
    let projections = project(&model, &tilted_pose(3.0), &cam, &RenderSettings::default()).unwrap();
    let tiles = tile_lists(&projections, &cam, TILE_SIZE);
    let (mut rect_tiles, mut listed, mut drawn) = (0, 0, 0);
    for (i, g) in projections.iter().enumerate().filter_map(|(i, p)| p.visible().map(|g| (i as u32, g))) {
        let tau = 2.0 * (255.0 * g.opacity).ln();
        let r = g.tile_rect;
        for ty in r.y_min..r.y_max {
            for tx in r.x_min..r.x_max {
                rect_tiles += 1;
                let in_list = tiles.lists[(ty * tiles.tiles_x + tx) as usize].contains(&i);
                listed += usize::from(in_list);
                let pixels = (0..TILE_SIZE).flat_map(|y| (0..TILE_SIZE).map(move |x| (tx * TILE_SIZE + x, ty * TILE_SIZE + y)));
                let draws = pixels
                    .filter(|&(x, y)| x < cam.width && y < cam.height)
                    .any(|(x, y)| form_at(g, f64::from(x), f64::from(y)) <= tau);
                drawn += usize::from(draws);
                assert!(!draws || in_list, "Gaussian {i} draws in tile ({tx}, {ty}) but is not in its list");
            }
        }
    }
    eprintln!("{rect_tiles} tiles in the rectangles, {listed} listed, {drawn} drawn in");
    assert!(listed * 10 < rect_tiles * 8, "the ellipse test must drop a fifth of the rectangles' tiles at least");
    assert!((listed - drawn) * 50 < rect_tiles, "listed tiles nobody draws in must be rare (image edges, slack)");
}

#[test]
fn nocs_of_a_single_gaussian_is_its_normalised_centre_times_alpha() {
    let cam = camera(32, 32, 50.0);
    let mean = [0.01f32, -0.02, 0.3];
    let model = model_of(&[Blob::iso(mean, 0.2, 0.7, [0.5; 3])]);
    let nocs_box = ([-1.0f32, -0.5, 0.0], [1.0f32, 1.5, 0.5]);
    let settings = RenderSettings {
        nocs_box: Some(nocs_box),
        ..RenderSettings::default()
    };
    let img = images(&model, &pose_at_distance(2.0), &cam, &settings);
    let expected: [f64; 3] = std::array::from_fn(|a| {
        (f64::from(mean[a]) - f64::from(nocs_box.0[a]))
            / (f64::from(nocs_box.1[a]) - f64::from(nocs_box.0[a]))
    });
    let mut checked = 0;
    for (n, &alpha) in img.nocs.iter().zip(&img.alpha) {
        for a in 0..3 {
            assert!((n[a] - expected[a] * alpha).abs() < 1e-12);
        }
        checked += usize::from(alpha > 0.1);
    }
    assert!(checked > 10);

    // One Gaussian, default box: zero extent on every axis maps to 0.5.
    let img = images(
        &model,
        &pose_at_distance(2.0),
        &cam,
        &RenderSettings::default(),
    );
    for (n, &alpha) in img.nocs.iter().zip(&img.alpha) {
        assert!(n.iter().all(|&v| (v - 0.5 * alpha).abs() < 1e-12));
    }
}

#[test]
fn a_crop_equals_the_window_of_the_full_render() {
    let full_cam = camera(80, 64, 70.0);
    let (x0, y0, w, h) = (21, 13, 37, 29);
    let crop_cam = full_cam.crop(x0, y0, w, h).unwrap();
    let pose = tilted_pose(3.0);
    // Gaussians whose centres project well inside the crop window (so the
    // J clamp, whose limits move with the crop, is inactive in both), of any
    // opacity: a splat's tiles hold every pixel where its alpha reaches
    // 1/255, so the result cannot depend on which tiles it was listed in.
    let mut model = random_scene(3, 60, 1);
    let k = full_cam.intrinsics;
    for m in &mut model.means {
        let p = pose.transform(&Vector3::from(m.map(f64::from)));
        let target_u = f64::from(x0 as i32) + 8.0 + (p.x + 0.6) / 1.2 * (f64::from(w) - 16.0);
        let target_v = f64::from(y0 as i32) + 6.0 + (p.y + 0.6) / 1.2 * (f64::from(h) - 12.0);
        let cam_point = Vector3::new(
            (target_u - k.cx) / k.fx * p.z,
            (target_v - k.cy) / k.fy * p.z,
            p.z,
        );
        *m = pose
            .inverse()
            .transform(&cam_point)
            .map(|v| v as f32)
            .into();
    }
    let settings = RenderSettings {
        background: [0.3, 0.1, 0.6],
        ..RenderSettings::default()
    };
    let full = images(&model, &pose, &full_cam, &settings);
    let crop = images(&model, &pose, &crop_cam, &settings);
    assert!(crop.alpha.iter().filter(|&&a| a > 0.05).count() > 100);
    for y in 0..h {
        for x in 0..w {
            let c = (y * w + x) as usize;
            let f = ((y + y0 as u32) * full_cam.width + x + x0 as u32) as usize;
            for ch in 0..3 {
                assert!((crop.rgb[c][ch] - full.rgb[f][ch]).abs() < 1e-9);
                assert!((crop.nocs[c][ch] - full.nocs[f][ch]).abs() < 1e-9);
            }
            assert!((crop.depth[c] - full.depth[f]).abs() < 1e-9);
            assert!((crop.alpha[c] - full.alpha[f]).abs() < 1e-9);
        }
    }
}

#[test]
fn gaussians_behind_the_camera_change_nothing() {
    let cam = camera(32, 32, 40.0);
    let pose = tilted_pose(3.0);
    let settings = RenderSettings {
        background: [0.2, 0.4, 0.6],
        ..RenderSettings::default()
    };
    let model = random_scene(11, 12, 2);
    let base = images(&model, &pose, &cam, &settings);

    // Two more: one behind the camera, one between the camera and `near`.
    let mut with_hidden = model.clone();
    for z_cam in [-1.0, 0.5 * settings.near] {
        let p_obj = pose.inverse().transform(&Vector3::new(0.01, 0.02, z_cam));
        with_hidden.means.push(p_obj.map(|v| v as f32).into());
        with_hidden.log_scales.push([0.5f32.ln(); 3]);
        with_hidden.rotations.push([1.0, 0.0, 0.0, 0.0]);
        with_hidden.opacity_logits.push(5.0);
        with_hidden.sh.extend(std::iter::repeat_n([1.0; 3], 9));
    }
    // Keep the NOCS box of the original model (the hidden means would widen it).
    let bbox = model.bounding_box().unwrap();
    let settings = RenderSettings {
        nocs_box: Some(bbox),
        ..settings
    };
    let base_box = images(&model, &pose, &cam, &settings);
    let hidden = render_frame(&with_hidden, &pose, &cam, &settings).unwrap();
    assert_eq!(
        hidden.projections[12],
        Projection::Culled(CullReason::BehindNear)
    );
    assert_eq!(
        hidden.projections[13],
        Projection::Culled(CullReason::BehindNear)
    );
    assert_eq!(hidden.images, base_box);
    assert_eq!(base.rgb, base_box.rgb);
}

#[test]
fn empty_or_invisible_models_render_pure_background() {
    let cam = camera(20, 12, 30.0);
    let settings = RenderSettings {
        background: [0.5, 0.25, 1.0],
        ..RenderSettings::default()
    };
    let behind = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, -5.0));
    for (model, pose) in [
        (GaussianModel::default(), pose_at_distance(2.0)),
        (random_scene(5, 30, 1), behind),
    ] {
        let out = render(&model, &pose, &cam, &settings).unwrap();
        assert_eq!(out.rgb.len(), 240);
        assert!(out.rgb.iter().all(|c| c == &[0.5, 0.25, 1.0]));
        assert!(out.alpha.iter().chain(&out.depth).all(|&v| v == 0.0));
        assert!(out.nocs.iter().all(|c| c == &[0.0; 3]));
        assert!(out.final_transmittance.iter().all(|&t| t == 1.0));
    }
}

#[test]
fn bad_input_is_an_error_not_a_nan_image() {
    let cam = camera(16, 16, 20.0);
    let pose = pose_at_distance(2.0);
    let settings = RenderSettings::default();
    let model = random_scene(1, 4, 1);

    let nan_pose = Se3::new(So3::identity(), Vector3::new(0.0, f64::NAN, 2.0));
    assert!(matches!(
        render(&model, &nan_pose, &cam, &settings),
        Err(RenderError::NonFinitePose)
    ));

    let mut nan_model = model.clone();
    nan_model.means[2][1] = f32::NAN;
    assert!(matches!(
        render(&nan_model, &pose, &cam, &settings),
        Err(RenderError::InvalidModel(_))
    ));

    let mut zero_q = model.clone();
    zero_q.rotations[0] = [0.0; 4];
    assert!(matches!(
        render(&zero_q, &pose, &cam, &settings),
        Err(RenderError::InvalidModel(_))
    ));

    let mut short = model.clone();
    short.opacity_logits.pop();
    assert!(matches!(
        render(&short, &pose, &cam, &settings),
        Err(RenderError::InvalidModel(_))
    ));

    let empty_cam = lie::Camera { width: 0, ..cam };
    assert!(matches!(
        render(&model, &pose, &empty_cam, &settings),
        Err(RenderError::EmptyCamera { .. })
    ));

    let bad_focal = lie::Camera {
        intrinsics: lie::Intrinsics {
            fx: -1.0,
            ..cam.intrinsics
        },
        ..cam
    };
    assert!(matches!(
        render(&model, &pose, &bad_focal, &settings),
        Err(RenderError::InvalidIntrinsics(_))
    ));

    let bad_near = RenderSettings {
        near: 0.0,
        ..RenderSettings::default()
    };
    assert!(matches!(
        render(&model, &pose, &cam, &bad_near),
        Err(RenderError::InvalidSettings(_))
    ));

    // Finite but absurd: a scale that overflows f64 is refused, not drawn as NaN.
    let mut huge = model.clone();
    huge.log_scales[1] = [800.0; 3];
    assert!(matches!(
        render(&huge, &pose, &cam, &settings),
        Err(RenderError::ProjectionOverflow { index: 1, .. })
    ));
}

#[test]
fn render_output_is_the_f32_copy_of_the_f64_images() {
    let cam = camera(24, 20, 30.0);
    let model = random_scene(2, 10, 3);
    let pose = tilted_pose(3.0);
    let settings = RenderSettings::default();
    let frame = render_frame(&model, &pose, &cam, &settings).unwrap();
    let out = render(&model, &pose, &cam, &settings).unwrap();
    assert_eq!(out, frame.images.to_render_output());
    assert_eq!((out.width, out.height), (24, 20));
    assert!(out.alpha.iter().any(|&a| a > 0.3));
}

/// The trained donut from the INRIA PLY renders a plausible, non-empty image.
#[test]
fn real_donut_renders_a_nonempty_image() {
    // assets/ ships the donut unchanged, so this runs without the data folder.
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/models/donut_sh0.ply"
    );
    let model = GaussianModel::load_ply(path).unwrap();
    let (lo, hi) = model.bounding_box().unwrap();
    let centre: [f64; 3] = std::array::from_fn(|a| 0.5 * (f64::from(lo[a]) + f64::from(hi[a])));
    let size = (0..3).map(|a| f64::from(hi[a] - lo[a])).fold(0.0, f64::max);
    // Look at the box centre from 2 box sizes away, 96 × 96 px, a 40° view.
    let distance = 2.0 * size;
    let pose = Se3::new(
        So3::identity(),
        Vector3::new(-centre[0], -centre[1], -centre[2] + distance),
    );
    let cam = camera(96, 96, 48.0 / (20f64.to_radians()).tan());
    let frame = render_frame(&model, &pose, &cam, &RenderSettings::default()).unwrap();
    let img = &frame.images;
    let covered = img.alpha.iter().filter(|&&a| a > 0.5).count();
    assert!(
        covered > 200,
        "only {covered} of {} pixels covered",
        img.alpha.len()
    );
    assert!(img.rgb.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
    // Expected depth of covered pixels lies within the object's depth range.
    for (d, a) in img.depth.iter().zip(&img.alpha).filter(|(_, &a)| a > 0.5) {
        let z = d / a;
        assert!(z > distance - size && z < distance + size, "depth {z}");
    }
    let visible = frame
        .projections
        .iter()
        .filter(|p| p.visible().is_some())
        .count();
    assert!(visible > model.len() / 2);
}

/// A render whose pixels each span 3 × 3 native pixels (`pixel_scale`)
/// against the native render averaged over those pixels, for an object of
/// splats smaller than a render pixel: with the box-filtered low-pass it
/// keeps their coverage; the plain one (as if the render were native)
/// inflates every splat to 0.3 of its own, 9 times larger, pixels.
#[test]
fn a_downscaled_render_matches_the_native_render_averaged_down() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let blobs: Vec<Blob> = (0..600)
        .map(|_| {
            let mean = std::array::from_fn(|_| rng.random_range(-0.25f32..0.25));
            let rgb = std::array::from_fn(|_| rng.random_range(0.2f32..0.9));
            Blob::iso(
                mean,
                rng.random_range(0.002..0.006),
                rng.random_range(0.3..0.9),
                rgb,
            )
        })
        .collect();
    let model = model_of(&blobs);
    let pose = tilted_pose(2.0);
    let (native_cam, low_cam) = (camera(96, 96, 240.0), camera(32, 32, 80.0));
    let native = images(&model, &pose, &native_cam, &RenderSettings::default());
    let averaged: Vec<f64> = (0..32 * 32)
        .map(|p| {
            let (x, y) = (p % 32, p / 32);
            let block = (0..9).map(|k| native.alpha[(3 * y + k / 3) * 96 + 3 * x + k % 3]);
            block.sum::<f64>() / 9.0
        })
        .collect();
    let error = |pixel_scale: [f64; 2]| {
        let settings = RenderSettings {
            pixel_scale,
            ..RenderSettings::default()
        };
        let low = images(&model, &pose, &low_cam, &settings);
        let coverage = low.alpha.iter().sum::<f64>() / averaged.iter().sum::<f64>() - 1.0;
        let mean_abs = low
            .alpha
            .iter()
            .zip(&averaged)
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
            / averaged.len() as f64;
        (coverage, mean_abs)
    };
    let (plain, filtered) = (error([1.0; 2]), error([3.0; 2]));
    eprintln!("coverage error, mean |Δalpha|: plain {plain:.4?}, box-filtered {filtered:.4?}");
    assert!(
        plain.0 > 0.15,
        "the plain low-pass should inflate the splats: {plain:?}"
    );
    assert!(
        filtered.0.abs() < 0.2 * plain.0,
        "{filtered:?} vs {plain:?}"
    );
    assert!(filtered.1 < 0.5 * plain.1, "{filtered:?} vs {plain:?}");
}

#[test]
fn pixel_scale_below_one_is_refused() {
    let settings = RenderSettings {
        pixel_scale: [1.0, 0.5],
        ..RenderSettings::default()
    };
    let err = render(
        &random_scene(1, 3, 0),
        &tilted_pose(3.0),
        &camera(16, 16, 20.0),
        &settings,
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .contains("pixel_scale must be finite and ≥ 1"),
        "{err}"
    );
}

#[test]
fn the_images_do_not_depend_on_the_tile_size() {
    use splat::reference::render_frame_tiled;
    let cam = camera(72, 52, 60.0);
    let model = random_scene(11, 300, 1);
    let pose = tilted_pose(2.0);
    let settings = RenderSettings::default();
    let at = |size| render_frame_tiled(&model, &pose, &cam, &settings, size).unwrap();
    let (small, large) = (at(8), at(TILE_SIZE));
    assert_eq!((small.tiles.tiles_x, small.tiles.tiles_y, small.tiles.tile_size), (9, 7, 8));
    let (a, b) = (&small.images, &large.images);
    let close = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| (p - q).abs() <= 1e-12);
    assert!(close(&a.alpha, &b.alpha) && close(&a.depth, &b.depth));
    assert!(a.rgb.iter().zip(&b.rgb).all(|(p, q)| close(p, q)) && a.nocs.iter().zip(&b.nocs).all(|(p, q)| close(p, q)));
    // A pixel's last contributor is a position in its own tile's list: the
    // smaller tiles' lists are shorter.
    let covered = (0..a.alpha.len()).filter(|&i| a.alpha[i] > 0.5).count();
    assert!(covered > 500, "the scene must cover the image ({covered} px)");
    let shorter = (0..a.alpha.len()).filter(|&i| a.last_contributor[i] < b.last_contributor[i]).count();
    assert!(shorter * 2 > covered, "{shorter} of {covered} covered pixels have an earlier last contributor at 8 px");
    assert!(render_frame_tiled(&model, &pose, &cam, &settings, 0).is_err(), "a tile size of 0 is refused");
}
