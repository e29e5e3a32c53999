//! An object half hidden by something in front (RGB-D, a render of the
//! model itself, start 4° / 5 mm off): the refiner told where the occluder
//! is, with `occluders_unknown`, leaves those pixels out of its loss and
//! converges; blind to it, it reads the hidden half as empty background and
//! turns the object away.

mod common;

use common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use refine::{ObservedFrame, RefineOptions};

#[test]
fn pixels_hidden_by_an_occluder_do_not_pull_the_pose() {
    let mut gpu = gpu();
    let Some(RenderedApe { host, model, truth, mut target }) = rendered_ape(&mut gpu) else { return };
    let camera = camera();

    // A grey plate in front of the left half of the object's box.
    let width = camera.width as usize;
    let columns: Vec<usize> = (0..target.mask.len()).filter(|&p| target.mask[p]).map(|p| p % width).collect();
    let rows: Vec<usize> = (0..target.mask.len()).filter(|&p| target.mask[p]).map(|p| p / width).collect();
    let (left, right) = (*columns.iter().min().unwrap(), *columns.iter().max().unwrap());
    let (top, bottom) = (*rows.iter().min().unwrap(), *rows.iter().max().unwrap());
    let middle = (left + right) / 2;
    let plate: Vec<bool> = (0..target.mask.len())
        .map(|p| (left - 5..middle).contains(&(p % width)) && (top - 5..bottom + 5).contains(&(p / width)))
        .collect();
    for p in (0..plate.len()).filter(|&p| plate[p]) {
        target.rgb[p] = [0.5, 0.45, 0.4];
        target.mask[p] = false;
    }

    let init = perturb(&mut ChaCha8Rng::seed_from_u64(5), &truth, 4.0, 0.005, true);
    let options = RefineOptions { occluders_unknown: true, ..short_options(60, 64) };
    let mut refine = |occluders: Option<&[bool]>| {
        let observed =
            ObservedFrame { rgb: &target.rgb, depth: Some(&target.depth), mask: &target.mask, occluders, camera };
        let Gpu { ctx, refiner, .. } = &mut *gpu;
        let result = refiner.refine(ctx, &observed, &model, &host, init, &options).unwrap();
        pose_error(&result.cam_from_obj, &truth)
    };
    let (r_blind, t_blind) = refine(None);
    let (r_told, t_told) = refine(Some(&plate));
    let (r0, t0) = pose_error(&init, &truth);
    eprintln!(
        "start {r0:.2}° {:.1} mm; blind {r_blind:.2}° {:.2} mm; told {r_told:.2}° {:.2} mm",
        t0 * 1e3,
        t_blind * 1e3,
        t_told * 1e3
    );
    // Measured (60 iterations, 64 px, lavapipe): from 4.0° 5.0 mm, blind
    // 17.4° 7.8 mm, told 1.7° 1.3 mm.
    assert!(t_told < 2e-3 && r_told < r0, "told: {r_told:.2}° {:.2} mm", t_told * 1e3);
    assert!(
        t_blind > 2.0 * t_told && r_blind > 2.0 * r_told,
        "blind {r_blind:.2}° {:.2} mm, told {r_told:.2}° {:.2} mm: telling should matter",
        t_blind * 1e3,
        t_told * 1e3
    );
}
