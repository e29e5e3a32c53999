//! The whole evaluation on the real LM-O copy (8 objects, 100 images, 728
//! targets), with results made from its ground truth by known changes
//! whose scores follow from bop_toolkit's definitions by hand.

mod common;

use bop::Target;
use common::{gt_results, lmo, run, Lmo, NO_DEPTH};
use eval::{evaluate, EvalOptions, GtValidity, Metric, ModelPoints, Scores};
use lie::{Se3, So3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SYMMETRIC: [u32; 2] = [10, 11];

fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn diameter_m(lmo: &Lmo, obj_id: u32) -> f64 {
    lmo.dataset.models_info().unwrap()[&obj_id].diameter_m
}

/// What the CLI does on the GT of LM-O: the poses written as a BOP results
/// CSV, read back, evaluated with every metric (VSD is skipped: this copy
/// has no depth images).
#[test]
fn ground_truth_poses_from_a_csv_score_one_everywhere() {
    let Some(lmo) = lmo() else { return };
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("gt_lmo-test.csv");
    bop::write_results(&csv, &gt_results(&lmo, |_, gt| *gt)).unwrap();
    let results = bop::read_results(&csv).unwrap();
    let report = run(&lmo, &results, &Metric::ALL);

    assert_eq!(report.overall.n, 728);
    assert_eq!(
        report.objects.keys().copied().collect::<Vec<_>>(),
        [1, 5, 6, 8, 9, 10, 11, 12]
    );
    assert_eq!(report.objects.values().map(|s| s.n).sum::<usize>(), 728);
    let ones = |n| Scores {
        n,
        ad: Some(1.0),
        re5: Some(1.0),
        re5_te1cm: Some(1.0),
        mssd: Some(1.0),
        mspd: Some(1.0),
        ar_mssd: Some(1.0),
        ar_mspd: Some(1.0),
        ar_vsd: None,
        ar: None,
    };
    // Rotation errors are bop_toolkit's, against the annotated matrices,
    // which are up to 9.4e-3 off orthonormal: the annotation projected onto
    // SO(3), which is what a CSV holds, is ≥ 5° from the annotation as
    // written for 42 of the 728 targets (bop_toolkit's `re` in numpy gives
    // the same 42: 31 of the 100 cans, 11 of the 100 holepunchers). Every
    // other metric is exact.
    let rough = 686.0 / 728.0;
    assert_eq!(report.overall, Scores { re5: Some(rough), re5_te1cm: Some(rough), ..ones(728) });
    for (obj_id, scores) in &report.objects {
        let exact_but_rotation = Scores { re5: scores.re5, re5_te1cm: scores.re5, ..ones(scores.n) };
        assert_eq!(*scores, exact_but_rotation, "object {obj_id}");
    }
    assert_eq!(report.objects[&1].re5, Some(1.0), "the ape's annotations are all within 5°");
    assert_eq!(
        report.missing_depth,
        Some(lmo.dataset.root().join("test/000002/depth"))
    );

    // The JSON has exactly the two maps, objects keyed by their id as
    // text, and exactly these keys (what was not computed is left out).
    let json: serde_json::Value = serde_json::from_str(&report.to_json()).unwrap();
    let top: Vec<&String> = json.as_object().unwrap().keys().collect();
    assert_eq!(top, ["objects", "overall"]);
    let keys = [
        "ad",
        "ar_mspd",
        "ar_mssd",
        "mspd",
        "mssd",
        "n",
        "re5",
        "re5_te1cm",
    ];
    let overall_keys: Vec<&String> = json["overall"].as_object().unwrap().keys().collect();
    assert_eq!(overall_keys, keys);
    let ape_keys: Vec<&String> = json["objects"]["1"].as_object().unwrap().keys().collect();
    assert_eq!(ape_keys, keys);
    assert_eq!(json["overall"]["n"], 728);
    assert_eq!(json["objects"]["10"]["mssd"], 1.0);

    // The table has a row per object and one for all, and says why VSD is missing.
    let table = report.to_string();
    assert!(table.contains("VSD skipped"), "{table}");
    assert!(
        table
            .lines()
            .any(|l| l.trim_start().starts_with("all") && l.contains("728")),
        "{table}"
    );
}

#[test]
fn a_six_degree_rotation_fails_re5_and_four_degrees_passes() {
    let Some(lmo) = lmo() else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut turn = |degrees: f64| {
        let delta = So3::exp(&(random_unit(&mut rng) * degrees.to_radians()));
        move |_: u32, gt: &Se3| Se3::new(gt.rotation * delta, gt.translation)
    };
    let six = run(&lmo, &gt_results(&lmo, turn(6.0)), &[Metric::Rete]);
    assert_eq!(six.overall.re5, Some(0.0));
    assert_eq!(six.overall.re5_te1cm, Some(0.0));
    // 4° from the annotation projected onto SO(3) is 4° ± its distance
    // (0–6.7°) from the annotation as written: most pass, not all (the
    // geodesic angle to the projection would pass them all).
    let four = run(&lmo, &gt_results(&lmo, turn(4.0)), &[Metric::Rete]);
    let re5 = four.overall.re5.unwrap();
    assert!((0.8..1.0).contains(&re5), "{re5}");
    assert_eq!(four.overall.re5_te1cm, Some(re5));
}

#[test]
fn shifts_around_a_tenth_of_the_diameter() {
    let Some(lmo) = lmo() else { return };
    let info = lmo.dataset.models_info().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // A pure shift moves every point by its length: ADD = 0.11·d > 0.1·d.
    // MSSD = 0.11 (of d) for the identity and larger for a symmetry, so it
    // is correct at 0.2·d and at the 8 thresholds 0.15..0.50 of 10: AR 0.8.
    // The shift is ≥ 1.1 cm (every LM-O diameter is > 10 cm): re5_te1cm = 0.
    let far = run(
        &lmo,
        &gt_results(&lmo, |obj_id, gt| {
            Se3::new(
                gt.rotation,
                gt.translation + random_unit(&mut rng) * 0.11 * info[&obj_id].diameter_m,
            )
        }),
        &NO_DEPTH,
    );
    // A shift leaves the rotation errors what the annotations' roughness
    // makes them (see the first test).
    let unshifted = run(&lmo, &gt_results(&lmo, |_, gt| *gt), &NO_DEPTH);
    for (obj_id, scores) in &far.objects {
        if !SYMMETRIC.contains(obj_id) {
            assert_eq!(scores.ad, Some(0.0), "object {obj_id}");
        }
        assert_eq!(scores.re5, unshifted.objects[obj_id].re5, "object {obj_id}");
        assert_eq!(scores.re5_te1cm, Some(0.0), "object {obj_id}");
        assert_eq!(scores.mssd, Some(1.0), "object {obj_id}");
        assert_eq!(scores.ar_mssd, Some(0.8), "object {obj_id}");
    }
    // 0.09·d along the optical axis: ADD = 0.09·d < 0.1·d, and ADD-S ≤ ADD.
    let near = run(
        &lmo,
        &gt_results(&lmo, |obj_id, gt| {
            Se3::new(
                gt.rotation,
                gt.translation + Vector3::z() * 0.09 * info[&obj_id].diameter_m,
            )
        }),
        &[Metric::Ad],
    );
    assert_eq!(near.overall.ad, Some(1.0));
    assert!(near.objects.values().all(|s| s.ad == Some(1.0)));
}

#[test]
fn a_discrete_symmetry_is_no_error_for_add_s_and_mssd() {
    let Some(lmo) = lmo() else { return };
    let info = lmo.dataset.models_info().unwrap();
    let frame_gt = {
        let scene = lmo.split.scene(2).unwrap();
        scene.frames()[0].gt.clone()
    };
    for obj_id in SYMMETRIC {
        let sym = info[&obj_id].symmetries_discrete[0];
        let d = info[&obj_id].diameter_m;
        let model =
            ModelPoints::new(obj_id, &lmo.dataset.eval_model(obj_id).unwrap().vertices_m).unwrap();
        let gt = frame_gt
            .iter()
            .find(|g| g.obj_id == obj_id)
            .unwrap()
            .cam_from_obj;
        let est = gt * sym;
        let gt = eval::GtPose::from(gt);
        let syms = eval::symmetry_transformations(&info[&obj_id], eval::BOP19_MAX_SYM_DISC_STEP);
        // The symmetry turns the model half round: plain ADD is more than
        // twice its threshold (0.27·d for the glue, 0.62·d for the eggbox)...
        assert!(
            model.add(&est, &gt) > 0.2 * d,
            "object {obj_id}: ADD {}",
            model.add(&est, &gt)
        );
        // ...while every point lands near another: ADD-S is about the
        // spacing of the evaluation vertices (2.1 mm = 0.013·d for the
        // eggbox), far below the 0.1·d threshold.
        assert!(
            model.adi(&est, &gt) < 0.02 * d,
            "object {obj_id}: ADD-S {}",
            model.adi(&est, &gt)
        );
        // MSSD minimises over the symmetries, among them exactly this one.
        assert!(model.mssd(&est, &gt, &syms) < 1e-9, "object {obj_id}");
    }
    let report = run(
        &lmo,
        &gt_results(&lmo, |obj_id, gt| {
            match info[&obj_id].symmetries_discrete.first() {
                Some(sym) => *gt * *sym,
                None => *gt,
            }
        }),
        &[Metric::Ad, Metric::Mssd, Metric::Mspd],
    );
    for obj_id in SYMMETRIC {
        let scores = report.objects[&obj_id];
        assert_eq!(
            [
                scores.ad,
                scores.mssd,
                scores.ar_mssd,
                scores.mspd,
                scores.ar_mspd
            ],
            [Some(1.0); 5],
            "object {obj_id}"
        );
    }
}

#[test]
fn a_target_without_an_estimate_is_a_miss() {
    let Some(lmo) = lmo() else { return };
    // Drop the estimates of the first three can (object 5) targets: their
    // instances stay in the denominators and count as not found.
    let dropped: Vec<(u32, u32)> = lmo
        .targets
        .iter()
        .filter(|t| t.obj_id == 5)
        .take(3)
        .map(|t| (t.scene_id, t.im_id))
        .collect();
    let mut results = gt_results(&lmo, |_, gt| *gt);
    results.retain(|r| !(r.obj_id == 5 && dropped.contains(&(r.scene_id, r.im_id))));
    let report = run(&lmo, &results, &NO_DEPTH);

    let can = report.objects[&5];
    let n = can.n as f64;
    assert!(can.n > 3);
    let found = Some((n - 3.0) / n);
    assert_eq!([can.ad, can.mssd, can.mspd], [found; 3]);
    // Rotation errors see the annotations' roughness (see the test above
    // this file's first): the three are gone from the hits too.
    let all = run(&lmo, &gt_results(&lmo, |_, gt| *gt), &NO_DEPTH).objects[&5];
    assert!(can.re5.unwrap() < all.re5.unwrap(), "{:?} vs {:?}", can.re5, all.re5);
    // Every threshold of the AR grids misses the same three.
    for ar in [can.ar_mssd, can.ar_mspd] {
        approx::assert_relative_eq!(ar.unwrap(), (n - 3.0) / n, epsilon = 1e-12);
    }
    assert_eq!(report.overall.n, 728);
    assert_eq!(report.overall.ad, Some(725.0 / 728.0));
    assert_eq!(report.objects[&1].ad, Some(1.0));
}

#[test]
fn only_the_inst_count_highest_scored_estimates_count() {
    let Some(lmo) = lmo() else { return };
    let target = *lmo.targets.iter().find(|t| t.obj_id == 1).unwrap();
    let is_target = |r: &bop::ResultRow| {
        (r.scene_id, r.im_id, r.obj_id) == (target.scene_id, target.im_id, target.obj_id)
    };
    let mut results = gt_results(&lmo, |_, gt| *gt);
    let right = *results.iter().find(|r| is_target(r)).unwrap();
    let wrong = bop::ResultRow {
        cam_from_obj: Se3::new(
            right.cam_from_obj.rotation,
            right.cam_from_obj.translation + Vector3::x() * 0.5 * diameter_m(&lmo, 1),
        ),
        ..right
    };
    let n = lmo.targets.iter().filter(|t| t.obj_id == 1).count() as f64;
    let ape_ad = |results: &[bop::ResultRow], targets: &[Target]| {
        let report = evaluate(
            &lmo.dataset,
            &lmo.split,
            results,
            targets,
            &EvalOptions::bop19(&[Metric::Ad]),
        )
        .unwrap();
        report.objects[&1].ad.unwrap()
    };

    // inst_count is 1: the wrong estimate, scored higher, takes the place.
    results.retain(|r| !is_target(r));
    results.push(bop::ResultRow {
        score: 0.5,
        ..right
    });
    results.push(bop::ResultRow {
        score: 0.9,
        ..wrong
    });
    assert_eq!(ape_ad(&results, &lmo.targets), (n - 1.0) / n);
    // Scored lower, it is not evaluated at all.
    let last = results.len() - 1;
    results[last].score = 0.1;
    assert_eq!(ape_ad(&results, &lmo.targets), 1.0);
    // With inst_count 2 both are evaluated; the one instance there is
    // matches the right estimate, and the targets stay one per instance.
    results[last].score = 0.9;
    let mut targets = lmo.targets.clone();
    targets
        .iter_mut()
        .find(|t| **t == target)
        .unwrap()
        .inst_count = 2;
    assert_eq!(ape_ad(&results, &targets), 1.0);
}

#[test]
fn instances_below_a_visibility_minimum_drop_out_of_the_targets() {
    let Some(lmo) = lmo() else { return };
    // BOP19 counts the inst_count most visible instances: all 728. Six
    // targets of this copy have their only instance below 10 % visible in
    // scene_gt_info.json (BOP recomputed visibility after making the targets),
    // so bop_toolkit's visib_gt_min = 0.1 would count 722.
    let options = EvalOptions {
        gt_validity: GtValidity::MinVisibFract(0.1),
        ..EvalOptions::bop19(&[Metric::Ad])
    };
    let report = evaluate(
        &lmo.dataset,
        &lmo.split,
        &gt_results(&lmo, |_, gt| *gt),
        &lmo.targets,
        &options,
    )
    .unwrap();
    assert_eq!(report.overall.n, 722);
    assert_eq!(report.overall.ad, Some(1.0));
}
