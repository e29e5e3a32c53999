//! The refiner losses: SSIM against a closed form and finite differences,
//! the masked L1 terms, and the combined loss's image gradient.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use splat::loss::{sharpened_alpha, LossConfig, Observation};
use splat::reference::loss::{loss, LossError};
use splat::reference::RasterImages;
use splat::ssim::{masked_ssim, ssim};

fn random_image(rng: &mut ChaCha8Rng, n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|_| std::array::from_fn(|_| rng.random_range(0.0..1.0)))
        .collect()
}

/// A rendered image set with the given colour, alpha and depth.
fn rendered(
    width: u32,
    height: u32,
    rgb: Vec<[f64; 3]>,
    alpha: Vec<f64>,
    depth: Vec<f64>,
) -> RasterImages {
    let n = rgb.len();
    RasterImages {
        width,
        height,
        rgb,
        final_transmittance: alpha.iter().map(|a| 1.0 - a).collect(),
        alpha,
        depth,
        nocs: vec![[0.0; 3]; n],
        last_contributor: vec![0; n],
    }
}

#[test]
fn ssim_of_constant_images_matches_the_closed_form_with_zero_padding() {
    let (w, h) = (20usize, 16usize);
    let (ca, cb) = (0.7, 0.4);
    let a = vec![[ca; 3]; w * h];
    let b = vec![[cb; 3]; w * h];
    let (value, _) = ssim(&a, &b, w, h);

    // Inside the image the window's mass is 1; near the border zeros come in,
    // so the local mean is c·s and the local variance c²·s·(1 − s), where s
    // is the mass of the window that falls inside the image.
    let taps: Vec<f64> = (-5..=5)
        .map(|d: i32| (-f64::from(d * d) / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let total: f64 = taps.iter().sum();
    let mass = |i: usize, len: usize| -> f64 {
        (-5i64..=5)
            .filter(|d| (0..len as i64).contains(&(i as i64 + d)))
            .map(|d| taps[(d + 5) as usize] / total)
            .sum()
    };
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let mut expected = 0.0;
    for y in 0..h {
        for x in 0..w {
            let s = mass(x, w) * mass(y, h);
            let num = (2.0 * ca * cb * s * s + c1) * (2.0 * ca * cb * s * (1.0 - s) + c2);
            let den =
                ((ca * ca + cb * cb) * s * s + c1) * ((ca * ca + cb * cb) * s * (1.0 - s) + c2);
            expected += num / den;
        }
    }
    expected /= (w * h) as f64;
    assert!((value - expected).abs() < 1e-12, "{value} vs {expected}");
    assert!(
        value < 0.95,
        "zero padding lowers SSIM at the border: {value}"
    );
}

#[test]
fn ssim_of_an_image_with_itself_is_one_and_stationary() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let a = random_image(&mut rng, 15 * 12);
    let (value, grad) = ssim(&a, &a, 15, 12);
    assert!((value - 1.0).abs() < 1e-12);
    assert!(grad.iter().flatten().all(|g| g.abs() < 1e-12));
    let noisy: Vec<[f64; 3]> = a
        .iter()
        .map(|c| c.map(|v| v + rng.random_range(-0.2..0.2)))
        .collect();
    assert!(ssim(&noisy, &a, 15, 12).0 < 0.95);
}

#[test]
fn ssim_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (w, h) = (17, 13);
    let a = random_image(&mut rng, w * h);
    let b: Vec<[f64; 3]> = a
        .iter()
        .map(|c| c.map(|v| (v + rng.random_range(-0.3..0.3)).clamp(0.0, 1.0)))
        .collect();
    let (_, grad) = ssim(&a, &b, w, h);
    let step = 1e-6;
    for p in 0..w * h {
        for ch in 0..3 {
            let shifted = |d: f64| {
                let mut x = a.clone();
                x[p][ch] += d;
                ssim(&x, &b, w, h).0
            };
            let fd = (shifted(step) - shifted(-step)) / (2.0 * step);
            assert!(
                (grad[p][ch] - fd).abs() <= 1e-4 * fd.abs() + 1e-9,
                "pixel {p} channel {ch}: {} vs {fd}",
                grad[p][ch]
            );
        }
    }
}

#[test]
fn l1_terms_count_only_masked_and_valid_pixels() {
    // Four pixels: rendered colour 0.5 everywhere, observed 0.2 / 0.9 / 0.5 / 0.0.
    let rgb = vec![[0.5; 3]; 4];
    let alpha = vec![1.0, 1.0, 0.5, 1.0];
    let depth = vec![2.0, 3.0, 1.0, 5.0];
    let img = rendered(2, 2, rgb.clone(), alpha, depth);
    let observed_rgb = [[0.2f32; 3], [0.9; 3], [0.5; 3], [0.0; 3]];
    let observed_depth = [2.5f32, 0.0, 1.0, 4.0];
    let mask = [true, true, true, false];
    let observation = Observation {
        rgb: &observed_rgb,
        depth: Some(&observed_depth),
        mask: Some(&mask),
        unknown: None,
        hidden: None, coverage: None,
    };
    let config = LossConfig {
        min_rendered_alpha: Some(0.9),
        ..LossConfig::default()
    };
    let (terms, grads) = loss(&img, &observation, &config).unwrap();
    // Colour: pixels 0 and 1 (2 is below the alpha threshold, 3 outside the mask).
    let l1 = ((0.5 - f64::from(0.2f32)) + (f64::from(0.9f32) - 0.5)) / 2.0;
    assert!((terms.l1 - l1).abs() < 1e-12, "{} vs {l1}", terms.l1);
    // Depth: pixels 0 (|2 − 2.5|) and 2 (|1 − 1|); 1 has no depth, 3 is outside the mask.
    assert!((terms.depth_l1 - 0.25).abs() < 1e-12);
    let dssim = 1.0 - ssim(&rgb, &observed_rgb.map(|c| c.map(f64::from)), 2, 2).0;
    assert!((terms.dssim - dssim).abs() < 1e-12);
    let total = 0.3 * terms.l1 + 0.7 * terms.dssim + 2e-5 * terms.depth_l1;
    assert!((terms.total - total).abs() < 1e-12);
    // Depth gradient: sign/count where counted.
    assert_eq!(grads.depth, vec![-2e-5 / 2.0, 0.0, 0.0, 0.0]);
    assert!(grads
        .alpha
        .iter()
        .chain(grads.nocs.iter().flatten())
        .all(|&g| g == 0.0));

    // No pixel counts: the terms are 0, not NaN.
    let nothing = Observation {
        rgb: &observed_rgb,
        depth: Some(&[0.0; 4]),
        mask: Some(&[false; 4]),
        unknown: None,
        hidden: None, coverage: None,
    };
    let (terms, _) = loss(&img, &nothing, &config).unwrap();
    assert_eq!((terms.l1, terms.depth_l1), (0.0, 0.0));
}

#[test]
fn combined_loss_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (w, h) = (14u32, 12u32);
    let n = (w * h) as usize;
    let img = rendered(
        w,
        h,
        random_image(&mut rng, n),
        (0..n).map(|_| rng.random_range(0.0..1.0)).collect(),
        (0..n).map(|_| rng.random_range(1.0..3.0)).collect(),
    );
    let observed_rgb: Vec<[f32; 3]> = random_image(&mut rng, n)
        .iter()
        .map(|c| c.map(|v| v as f32))
        .collect();
    let observed_depth: Vec<f32> = (0..n)
        .map(|p| {
            if p % 4 == 0 {
                0.0
            } else {
                rng.random_range(1.0..3.0)
            }
        })
        .collect();
    let mask: Vec<bool> = (0..n).map(|p| p % 3 != 0).collect();
    // Some unknown pixels, inside the mask and outside it.
    let unknown: Vec<bool> = (0..n).map(|p| p % 7 == 0).collect();
    let coverage: Vec<f32> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
    let hidden: Vec<bool> = (0..n).map(|p| p % 5 == 0).collect();
    let observation = Observation {
        rgb: &observed_rgb,
        depth: Some(&observed_depth),
        mask: Some(&mask),
        unknown: Some(&unknown),
        hidden: Some(&hidden),
        coverage: Some(&coverage),
    };
    let config = LossConfig {
        depth_weight: 0.1,
        min_rendered_alpha: Some(0.5),
        silhouette_weight: 0.4,
        ..LossConfig::default()
    };
    let (_, grads) = loss(&img, &observation, &config).unwrap();
    let value = |img: &RasterImages| loss(img, &observation, &config).unwrap().0.total;
    let step = 1e-7;
    for p in 0..n {
        for ch in 0..5 {
            let shifted = |d: f64| {
                let mut x = img.clone();
                match ch {
                    3 => x.depth[p] += d,
                    4 => x.alpha[p] += d,
                    _ => x.rgb[p][ch] += d,
                }
                value(&x)
            };
            let fd = (shifted(step) - shifted(-step)) / (2.0 * step);
            let analytic = match ch {
                3 => grads.depth[p],
                4 => grads.alpha[p],
                _ => grads.rgb[p][ch],
            };
            assert!(
                (analytic - fd).abs() <= 1e-5 * fd.abs() + 1e-8,
                "pixel {p} channel {ch}: {analytic} vs {fd}"
            );
        }
    }
}

#[test]
fn unknown_pixels_count_in_no_term() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (w, h) = (14u32, 10u32);
    let n = (w * h) as usize;
    let rgb = random_image(&mut rng, n);
    // Alpha below 1 on most pixels, for the silhouette term.
    let alpha: Vec<f64> = (0..n).map(|p| 0.6 + 0.1 * (p % 5) as f64).collect();
    let img = rendered(w, h, rgb.clone(), alpha, vec![2.0; n]);
    let observed_rgb: Vec<[f32; 3]> = random_image(&mut rng, n)
        .iter()
        .map(|c| c.map(|v| v as f32))
        .collect();
    let observed_depth = vec![2.5f32; n];
    let mask = vec![true; n];
    // The left half is hidden by something else.
    let unknown: Vec<bool> = (0..n).map(|p| p % (w as usize) < 7).collect();
    let observation = Observation {
        rgb: &observed_rgb,
        depth: Some(&observed_depth),
        mask: Some(&mask),
        unknown: Some(&unknown),
        hidden: None, coverage: None,
    };
    let config = LossConfig {
        min_rendered_alpha: None,
        silhouette_weight: 0.5,
        ..LossConfig::default()
    };
    let (terms, grads) = loss(&img, &observation, &config).unwrap();
    // The L1s average the known pixels only.
    let known: Vec<usize> = (0..n).filter(|&p| !unknown[p]).collect();
    let l1 = known
        .iter()
        .map(|&p| {
            (0..3)
                .map(|c| (rgb[p][c] - f64::from(observed_rgb[p][c])).abs())
                .sum::<f64>()
        })
        .sum::<f64>()
        / (3 * known.len()) as f64;
    assert!((terms.l1 - l1).abs() < 1e-12, "{} vs {l1}", terms.l1);
    assert!((terms.depth_l1 - 0.5).abs() < 1e-6);
    assert!(known.iter().all(|&p| grads.depth[p] != 0.0));
    assert!((0..n)
        .filter(|&p| unknown[p])
        .all(|p| grads.depth[p] == 0.0));
    // D-SSIM is the mean of the map over the known pixels, not all of them.
    let observed64: Vec<[f64; 3]> = observed_rgb.iter().map(|c| c.map(f64::from)).collect();
    let masked = masked_ssim(
        &rgb,
        &observed64,
        w as usize,
        h as usize,
        &unknown.iter().map(|u| !u).collect::<Vec<_>>(),
    )
    .0;
    assert!((terms.dssim - (1.0 - masked)).abs() < 1e-12);
    // The silhouette: the mean of (s(alpha) − mask)² over the known pixels.
    let silhouette = known
        .iter()
        .map(|&p| (sharpened_alpha(img.alpha[p]).0 - f64::from(u8::from(mask[p]))).powi(2))
        .sum::<f64>()
        / known.len() as f64;
    assert!((terms.silhouette - silhouette).abs() < 1e-12);
    assert!((0..n).filter(|&p| unknown[p]).all(|p| grads.alpha[p] == 0.0));
    assert!(known.iter().any(|&p| grads.alpha[p] != 0.0));
    assert!(
        (masked - ssim(&rgb, &observed64, w as usize, h as usize).0).abs() > 1e-4,
        "the test must tell the two apart"
    );
    // A pixel far inside the unknown region (beyond the SSIM window's
    // reach of every known pixel) has no gradient at all.
    let far = 5 * w as usize;
    assert!(unknown[far] && grads.rgb[far] == [0.0; 3]);
    // Nothing known: every term is 0.
    let all = vec![true; n];
    let (terms, grads) = loss(
        &img,
        &Observation {
            unknown: Some(&all),
            ..observation
        },
        &config,
    )
    .unwrap();
    assert_eq!(
        (terms.l1, terms.dssim, terms.depth_l1, terms.silhouette, terms.total),
        (0.0, 0.0, 0.0, 0.0, 0.0)
    );
    assert!(grads.rgb.iter().flatten().chain(&grads.alpha).all(|&g| g == 0.0));
}

#[test]
fn mismatched_sizes_are_an_error() {
    let img = rendered(2, 2, vec![[0.5; 3]; 4], vec![1.0; 4], vec![1.0; 4]);
    let short = [[0.0f32; 3]; 3];
    let observation = Observation {
        rgb: &short,
        depth: None,
        mask: None,
        unknown: None,
        hidden: None, coverage: None,
    };
    assert_eq!(
        loss(&img, &observation, &LossConfig::default()).unwrap_err(),
        LossError::SizeMismatch {
            field: "rgb",
            len: 3,
            expected: 4
        }
    );
}

#[test]
fn hidden_pixels_leave_the_silhouette_term_only_and_only_outside_the_mask() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (w, h) = (12u32, 12u32);
    let n = (w * h) as usize;
    let rgb = random_image(&mut rng, n);
    let alpha: Vec<f64> = (0..n).map(|_| rng.random_range(0.2..0.9)).collect();
    let img = rendered(w, h, rgb, alpha, vec![1.0; n]);
    let observed_rgb: Vec<[f32; 3]> = random_image(&mut rng, n)
        .iter()
        .map(|c| c.map(|v| v as f32))
        .collect();
    let mask: Vec<bool> = (0..n).map(|p| p % (w as usize) < 6).collect();
    // Every other row, on both sides of the mask's edge.
    let hidden: Vec<bool> = (0..n).map(|p| (p / w as usize) % 2 == 0).collect();
    let config = LossConfig {
        min_rendered_alpha: None,
        silhouette_weight: 1.0,
        ..LossConfig::default()
    };
    let plain = Observation {
        rgb: &observed_rgb,
        depth: None,
        mask: Some(&mask),
        unknown: None,
        hidden: None,
        coverage: None,
    };
    let with_hidden = Observation {
        hidden: Some(&hidden),
        ..plain
    };
    let (t0, g0) = loss(&img, &plain, &config).unwrap();
    let (t1, g1) = loss(&img, &with_hidden, &config).unwrap();
    assert_eq!((t0.l1, t0.dssim), (t1.l1, t1.dssim), "the colour terms count hidden pixels");
    assert_eq!(g0.rgb, g1.rgb);
    assert!(t1.silhouette < t0.silhouette);
    for p in 0..n {
        if hidden[p] && !mask[p] {
            assert_eq!(g1.alpha[p], 0.0, "pixel {p}: hidden outside the mask");
        } else {
            assert_eq!(g1.alpha[p], g0.alpha[p], "pixel {p}: the mask wins");
            assert!(g0.alpha[p] != 0.0);
        }
    }
}
