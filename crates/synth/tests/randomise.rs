//! `synth::randomise` on small crops: occluders leave the NOCS target and
//! the mask together, jittered boxes stay near the box and in the frame,
//! only the input mask is noisy, and each degradation does what it says.

use bop::{BBox, Mask};
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use synth::randomise::{colour_jitter, jitter_box, jpeg_reencode, motion_blur, noisy_mask, procedural_texture, randomise_crop, sensor_noise};
use synth::{cut_crop, CropBackground, CropRandomisation, NocsCrop, SynthError};

/// A 32² crop of an 80×60 frame whose object is the rectangle
/// [20, 50) × [15, 45), with a distinct NOCS value per pixel.
fn crop() -> NocsCrop {
    let rgb = RgbImage::from_fn(80, 60, |x, y| image::Rgb([(3 * x) as u8, (4 * y) as u8, 90]));
    let inside: Vec<bool> = (0..60u32).flat_map(|y| (0..80u32).map(move |x| (20..50).contains(&x) && (15..45).contains(&y))).collect();
    let nocs: Vec<Option<[f32; 3]>> = (0..80 * 60).map(|i| inside[i].then(|| [(i % 80) as f32 / 80.0, (i / 80) as f32 / 60.0, 0.5])).collect();
    cut_crop(&rgb, &Mask { width: 80, height: 60, inside }, &nocs, &BBox::from([20, 15, 30, 30]), 1.2, 32)
}

/// The crop pixels off the object, standing for the background plane.
fn background(crop: &NocsCrop) -> Mask {
    Mask { width: 32, height: 32, inside: crop.mask.inside.iter().map(|m| !m).collect() }
}

fn count(mask: &Mask) -> usize {
    mask.inside.iter().filter(|&&m| m).count()
}

#[test]
fn occluded_object_pixels_leave_the_nocs_target_and_the_mask() {
    let config = CropRandomisation { occluder_p: 1.0, ..CropRandomisation::off() };
    let mut occluded = 0;
    for seed in 0..40 {
        let original = crop();
        let mut randomised = original.clone();
        let visib = randomise_crop(&mut randomised, &background(&original), 0.9, &config, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let (before, after) = (count(&original.mask), count(&randomised.mask));
        assert!(after as f64 >= 0.3 * before as f64 - 1e-9, "seed {seed}: occluders hid {} of {before} pixels, more than 70 %", before - after);
        assert!((visib - 0.9 * after as f64 / before as f64).abs() < 1e-12, "seed {seed}: visib_fract {visib} for {after}/{before} pixels left");
        let target = randomised.nocs_rgb8();
        for i in 0..32 * 32 {
            assert_eq!(randomised.nocs[i].is_some(), randomised.mask.inside[i], "seed {seed}, pixel {i}: NOCS exactly on the mask");
            if original.mask.inside[i] && !randomised.mask.inside[i] {
                assert_eq!(target.get_pixel(i as u32 % 32, i as u32 / 32).0, [0, 0, 0], "seed {seed}: occluded NOCS is 0");
            }
            if randomised.mask.inside[i] {
                assert_eq!(randomised.nocs[i], original.nocs[i], "seed {seed}: visible NOCS kept");
            }
        }
        assert_eq!(randomised.input_mask, randomised.mask, "no mask noise asked");
        occluded += usize::from(after < before);
    }
    assert!(occluded > 30, "only {occluded} of 40 crops got an occluder on the object");
}

#[test]
fn jittered_boxes_stay_near_the_box_and_in_the_frame() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (width, height) = (640, 480);
    for draw in 0..2000 {
        let (w, h) = (rng.random_range(1..200), rng.random_range(1..200));
        let bbox = BBox::from([rng.random_range(0..width - w), rng.random_range(0..height - h), w, h]);
        let got = jitter_box(&bbox, 0.15, [0.8, 1.25], width as u32, height as u32, &mut rng);
        let side = f64::from(w.max(h));
        for (centre, was, extent, size, limit) in [
            (f64::from(got.x) + 0.5 * f64::from(got.width), f64::from(bbox.x) + 0.5 * f64::from(w), got.width, w, width),
            (f64::from(got.y) + 0.5 * f64::from(got.height), f64::from(bbox.y) + 0.5 * f64::from(h), got.height, h, height),
        ] {
            assert!((centre - was).abs() <= 0.15 * side + 0.5, "draw {draw}: {bbox:?} → {got:?} moved too far");
            assert!((-0.5..=f64::from(limit) + 0.5).contains(&centre), "draw {draw}: {got:?} centred off the frame");
            let (lo, hi) = ((0.8 * f64::from(size) - 0.5).max(1.0), 1.25 * f64::from(size) + 0.5);
            assert!((lo..=hi).contains(&f64::from(extent)), "draw {draw}: {bbox:?} → {got:?} scaled out of [0.8, 1.25]");
        }
    }
}

#[test]
fn only_the_input_mask_is_noisy() {
    let config = CropRandomisation { mask_noise_p: 1.0, occluder_p: 1.0, ..CropRandomisation::off() };
    for seed in 0..20 {
        let original = crop();
        let mut randomised = original.clone();
        randomise_crop(&mut randomised, &background(&original), 1.0, &config, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        assert_ne!(randomised.input_mask, randomised.mask, "seed {seed}: the input mask is exact");
        let support: Vec<bool> = randomised.nocs.iter().map(Option::is_some).collect();
        assert_eq!(support, randomised.mask.inside, "seed {seed}: the NOCS target is on the exact mask");
        // The exact mask lost the occluded pixels only.
        assert!(randomised.mask.inside.iter().zip(&original.mask.inside).all(|(&now, &was)| !now || was), "seed {seed}");
    }
    // Erosion or dilation by 1–3 px moves the boundary by at most 3 px
    // (plus the blobs and holes it may get).
    let exact = crop().mask;
    let noisy = noisy_mask(&exact, &mut ChaCha8Rng::seed_from_u64(1));
    let changed = exact.inside.iter().zip(&noisy.inside).filter(|(a, b)| a != b).count();
    assert!(changed > 0 && changed < count(&exact), "{changed} of {} pixels changed", count(&exact));
}

#[test]
fn off_changes_nothing_and_blank_blacks_out_all_but_the_input_mask() {
    let original = crop();
    let mut unchanged = original.clone();
    let visib = randomise_crop(&mut unchanged, &background(&original), 0.8, &CropRandomisation::off(), &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    assert_eq!((unchanged, visib), (original.clone(), 0.8));

    let config = CropRandomisation { background: CropBackground::Blank, mask_noise_p: 1.0, ..CropRandomisation::off() };
    let mut blank = original.clone();
    randomise_crop(&mut blank, &background(&original), 1.0, &config, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    for (i, pixel) in blank.rgb.pixels().enumerate() {
        if blank.input_mask.inside[i] {
            assert_eq!(pixel, original.rgb.get_pixel(i as u32 % 32, i as u32 / 32), "pixel {i} on the input mask kept");
        } else {
            assert_eq!(pixel.0, [0, 0, 0], "pixel {i} off the input mask blank");
        }
    }
}

#[test]
fn procedural_backgrounds_replace_the_background_only() {
    let config = CropRandomisation { background_p: 1.0, ..CropRandomisation::off() };
    let mut replaced = 0;
    for seed in 0..10 {
        let original = crop();
        let mut randomised = original.clone();
        randomise_crop(&mut randomised, &background(&original), 1.0, &config, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        for (i, (now, was)) in randomised.rgb.pixels().zip(original.rgb.pixels()).enumerate() {
            if original.mask.inside[i] {
                assert_eq!(now, was, "seed {seed}: object pixel {i} changed");
            } else {
                replaced += usize::from(now != was);
            }
        }
    }
    assert!(replaced > 10 * (32 * 32 - count(&crop().mask)) / 2, "{replaced} background pixels replaced");
    let varied = (0..10)
        .map(|seed| procedural_texture(24, 16, &mut ChaCha8Rng::seed_from_u64(seed)))
        .inspect(|t| assert_eq!(t.dimensions(), (24, 16)))
        .filter(|t| t.pixels().any(|p| p != t.get_pixel(0, 0)))
        .count();
    assert!(varied >= 8, "only {varied} of 10 textures are not one colour");
}

#[test]
fn motion_blur_spreads_a_point_along_its_direction() {
    let mut point = RgbImage::new(33, 33);
    point.put_pixel(16, 16, image::Rgb([255, 255, 255]));
    for (angle, along_x) in [(0.0, true), (std::f64::consts::FRAC_PI_2, false)] {
        let blurred = motion_blur(&point, 6.0, angle);
        assert_eq!(blurred.dimensions(), (33, 33));
        let lit: Vec<(u32, u32)> = blurred.enumerate_pixels().filter(|(_, _, p)| p.0[0] > 0).map(|(x, y, _)| (x, y)).collect();
        assert!(lit.iter().all(|&(x, y)| if along_x { y == 16 } else { x == 16 }), "angle {angle}: lit off the line: {lit:?}");
        let span = lit.iter().map(|&(x, y)| if along_x { x } else { y }).collect::<Vec<_>>();
        let (lo, hi) = (*span.iter().min().unwrap(), *span.iter().max().unwrap());
        assert!((12..=13).contains(&lo) && (19..=20).contains(&hi), "angle {angle}: spread over {lo}..={hi}, not ±3 px");
        assert!(blurred.get_pixel(16, 16).0[0] < 100, "the point's energy is spread");
    }
    assert_eq!(motion_blur(&point, 0.0, 1.0), point, "no length, no blur");
}

#[test]
fn sensor_noise_has_the_sigma_asked() {
    let mut image = RgbImage::from_pixel(64, 64, image::Rgb([128, 128, 128]));
    sensor_noise(&mut image, 0.02, &mut ChaCha8Rng::seed_from_u64(9));
    let deviations: Vec<f64> = image.iter().map(|&v| f64::from(v) - 128.0).collect();
    let mean = deviations.iter().sum::<f64>() / deviations.len() as f64;
    let sigma = (deviations.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / deviations.len() as f64).sqrt();
    assert!(mean.abs() < 0.3 && (sigma - 0.02 * 255.0).abs() < 0.3, "mean {mean}, σ {sigma} (asked {})", 0.02 * 255.0);
}

#[test]
fn jpeg_keeps_the_size_and_loses_more_at_low_quality() {
    let texture = procedural_texture(48, 40, &mut ChaCha8Rng::seed_from_u64(4));
    let mut noisy = texture.clone();
    sensor_noise(&mut noisy, 0.1, &mut ChaCha8Rng::seed_from_u64(5));
    let error = |quality| {
        let decoded = jpeg_reencode(&noisy, quality).unwrap();
        assert_eq!(decoded.dimensions(), (48, 40));
        decoded.iter().zip(noisy.iter()).map(|(&a, &b)| f64::from(a.abs_diff(b))).sum::<f64>() / noisy.len() as f64
    };
    let (low, high) = (error(30), error(95));
    assert!(high > 0.0 && low > 1.5 * high, "mean error {low} at quality 30, {high} at 95");
}

#[test]
fn grayscale_jitter_gives_grey_pixels() {
    let mut image = procedural_texture(32, 32, &mut ChaCha8Rng::seed_from_u64(6));
    colour_jitter(&mut image, 1.0, &mut ChaCha8Rng::seed_from_u64(7));
    assert!(image.pixels().all(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() <= 1), "grey up to rounding");
}

#[test]
fn bad_settings_are_named() {
    let err = CropRandomisation { occluder_p: 1.5, ..Default::default() }.validate().unwrap_err();
    assert!(matches!(err, SynthError::InvalidConfig { field: "randomise.occluder_p", .. }), "{err}");
    let err = CropRandomisation { jpeg_quality: [90, 20], ..Default::default() }.validate().unwrap_err();
    assert!(matches!(err, SynthError::InvalidConfig { field: "randomise.jpeg_quality", .. }), "{err}");
    let err = CropRandomisation::default().scaled(2.0).unwrap_err();
    assert!(matches!(err, SynthError::InvalidConfig { field: "randomise_strength", .. }), "{err}");
    CropRandomisation::default().validate().unwrap();
}

#[test]
fn every_step_at_once_keeps_the_crop_whole() {
    for seed in 0..40 {
        let mut original = crop();
        if seed % 10 == 0 {
            // An object the crop missed altogether.
            original.mask.inside.fill(false);
            original.nocs.fill(None);
        }
        let mut randomised = original.clone();
        let visib = randomise_crop(&mut randomised, &background(&original), 0.6, &CropRandomisation::default(), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        assert_eq!(randomised.rgb.dimensions(), (32, 32));
        assert_eq!((randomised.mask.inside.len(), randomised.input_mask.inside.len(), randomised.nocs.len()), (1024, 1024, 1024));
        assert!((0.0..=0.6).contains(&visib), "seed {seed}: visib_fract {visib}");
        assert_eq!(randomised.window, original.window, "seed {seed}: the window is the one cut");
    }
}
