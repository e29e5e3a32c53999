//! The error functions on a tiny tetrahedron, against values worked out by
//! hand from bop_toolkit's formulas (written out in the comments).

use std::f64::consts::{FRAC_PI_2, SQRT_2};

use approx::assert_relative_eq;
use bop::{ContinuousSymmetry, ModelInfo};
use eval::{
    rotation_error_deg, GtPose, sphere_projections_overlap, symmetry_transformations, translation_error_m,
    ModelPoints,
};
use lie::{Intrinsics, Se3, So3, Vector3};

/// Edge of the tetrahedron, metres; exact in f32, as mesh vertices are.
const S: f64 = 0.125;

/// O, A = S·x, B = S·y, C = S·z.
fn tetrahedron() -> ModelPoints {
    let s = S as f32;
    ModelPoints::new(
        1,
        &[[0.0, 0.0, 0.0], [s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]],
    )
    .unwrap()
}

/// The ground truth: the model 1 m in front of the camera, unrotated.
fn gt() -> GtPose {
    Se3::new(So3::identity(), Vector3::new(0.0, 0.0, 1.0)).into()
}

/// The ground truth turned 90° about the model's z axis:
/// O → O, A → (0, S, 0) = B, B → (−S, 0, 0), C → C.
fn turned() -> Se3 {
    Se3::new(
        So3::exp(&Vector3::new(0.0, 0.0, FRAC_PI_2)),
        Vector3::new(0.0, 0.0, 1.0),
    )
}

#[test]
fn add_and_adi_of_a_quarter_turn() {
    let model = tetrahedron();
    // ADD: O and C stay, A and B move by |(0,S,0) − (S,0,0)| = S·√2:
    // (0 + S√2 + S√2 + 0) / 4 = S·√2/2 = 0.08839.
    assert_relative_eq!(
        model.add(&turned(), &gt()),
        S * SQRT_2 / 2.0,
        epsilon = 1e-12
    );
    // ADI: the turned points are {O, B, (−S,0,0), C}; the nearest to the
    // ground-truth O, B and C are themselves, to A it is O (S):
    // (0 + S + 0 + 0) / 4 = 0.03125.
    assert_relative_eq!(model.adi(&turned(), &gt()), 0.03125, epsilon = 1e-12);
}

#[test]
fn add_and_adi_of_a_shift() {
    let model = tetrahedron();
    let shifted = Se3::new(So3::identity(), Vector3::new(-S, 0.0, 1.0));
    // Every point moves by S.
    assert_relative_eq!(model.add(&shifted, &gt()), S, epsilon = 1e-12);
    // The shifted points are {(−S,0,0), O, (−S,S,0), (−S,0,S)}: the
    // ground-truth O lies on one, A, B and C are S from O:
    // (0 + S + S + S) / 4 = 0.09375.
    assert_relative_eq!(model.adi(&shifted, &gt()), 0.09375, epsilon = 1e-12);
    assert_relative_eq!(
        translation_error_m(&shifted.translation, &gt().translation),
        S,
        epsilon = 1e-12
    );
    assert_relative_eq!(
        rotation_error_deg(shifted.rotation.matrix(), &gt().rotation),
        0.0,
        epsilon = 1e-12
    );
}

#[test]
fn mssd_takes_the_best_symmetry_of_the_largest_distance() {
    let model = tetrahedron();
    let quarter = So3::exp(&Vector3::new(0.0, 0.0, FRAC_PI_2));
    // Identity only: the largest move is A's or B's, S·√2.
    assert_relative_eq!(
        model.mssd(&turned(), &gt(), &[Se3::identity()]),
        S * SQRT_2,
        epsilon = 1e-12
    );
    // Declaring the quarter turn a symmetry makes gt·S equal the estimate.
    let syms = [Se3::identity(), Se3::new(quarter, Vector3::zeros())];
    assert!(model.mssd(&turned(), &gt(), &syms) < 1e-12);
    // A symmetry that does not fit: a shift by s = (0.03, 0, 0) leaves A
    // |R·A − A − s| = |(−0.155, 0.125, 0)| = 0.199 off, worse than the
    // identity's S·√2 = 0.177, so the minimum stays the identity's.
    let shift = [
        Se3::identity(),
        Se3::new(So3::identity(), Vector3::new(0.03, 0.0, 0.0)),
    ];
    assert_relative_eq!(
        model.mssd(&turned(), &gt(), &shift),
        S * SQRT_2,
        epsilon = 1e-12
    );
}

#[test]
fn mspd_of_a_quarter_turn() {
    let model = tetrahedron();
    let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0).unwrap();
    // u = 500·x/z + 320, v = 500·y/z + 240 with 500·S = 62.5:
    // ground truth: O, C → (320, 240), A → (382.5, 240), B → (320, 302.5);
    // turned: O, C → (320, 240), A → (320, 302.5), B → (257.5, 240).
    // A and B are both 62.5·√2 = 88.39 px off; O and C coincide.
    assert_relative_eq!(
        model.mspd(&turned(), &gt(), &k, &[Se3::identity()]),
        62.5 * SQRT_2,
        epsilon = 1e-9
    );
    // C projects to the same pixel however far along z it is: a shift along
    // the view axis through C changes only the others.
    let farther = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, 2.0));
    // A at z = 2: 320 + 62.5/2 = 351.25 vs 382.5 → 31.25 px; B likewise.
    assert_relative_eq!(
        model.mspd(&farther, &gt(), &k, &[Se3::identity()]),
        31.25,
        epsilon = 1e-9
    );
}

#[test]
fn rotation_error_in_degrees() {
    assert_relative_eq!(
        rotation_error_deg(turned().rotation.matrix(), &gt().rotation),
        90.0,
        epsilon = 1e-10
    );
    let r = So3::exp(&Vector3::new(0.3, -0.2, 0.5));
    let six = So3::exp(&(Vector3::new(1.0, 2.0, -2.0).normalize() * 6f64.to_radians()));
    // R_e = R_g·Δ: the error is Δ's angle, whichever side Δ is on.
    assert_relative_eq!(rotation_error_deg((r * six).matrix(), r.matrix()), 6.0, epsilon = 1e-9);
    assert_relative_eq!(rotation_error_deg((six * r).matrix(), r.matrix()), 6.0, epsilon = 1e-9);
    // The geodesic angle agrees on proper rotations.
    assert_relative_eq!(
        rotation_error_deg((r * six).matrix(), r.matrix()),
        r.angle_to(&(r * six)).to_degrees(),
        epsilon = 1e-6
    );
    // A ground truth off orthonormal (as annotations are) is inverted, not
    // transposed: R_g = 1.01·R_e gives tr(I/1.01) = 2.9703, 9.887°
    // (the transpose would give tr(1.01·I) = 3.03, clamped to 0°).
    let expected = ((3.0 / 1.01 - 1.0) / 2.0f64).acos().to_degrees();
    assert_relative_eq!(
        rotation_error_deg(r.matrix(), &(r.matrix() * 1.01)),
        expected,
        epsilon = 1e-9
    );
    assert!(expected > 9.8);
}

#[test]
fn empty_model_is_an_error() {
    let err = ModelPoints::new(7, &[]).unwrap_err();
    assert!(
        matches!(err, eval::EvalError::EmptyModel { obj_id: 7 }),
        "{err}"
    );
}

#[test]
fn sphere_projection_overlap() {
    let a = Vector3::new(0.0, 0.0, 1.0);
    // Centres 0.1 apart at 1 m: images of spheres of radius r overlap when
    // 0.1 < r·(1/1 + 1/1).
    assert!(sphere_projections_overlap(
        0.06,
        &a,
        &Vector3::new(0.1, 0.0, 1.0)
    ));
    assert!(!sphere_projections_overlap(
        0.04,
        &a,
        &Vector3::new(0.1, 0.0, 1.0)
    ));
    // One behind the other overlaps however far apart.
    assert!(sphere_projections_overlap(
        0.01,
        &a,
        &Vector3::new(0.0, 0.0, 5.0)
    ));
    assert!(!sphere_projections_overlap(
        1.0,
        &a,
        &Vector3::new(0.0, 0.0, 0.0)
    ));
}

fn info_with(discrete: Vec<Se3>, continuous: Vec<ContinuousSymmetry>) -> ModelInfo {
    ModelInfo {
        diameter_m: 0.1,
        min_m: Vector3::zeros(),
        size_m: Vector3::repeat(0.1),
        symmetries_discrete: discrete,
        symmetries_continuous: continuous,
    }
}

#[test]
fn discrete_symmetries_are_listed_after_the_identity() {
    let flip = Se3::new(
        So3::exp(&Vector3::new(std::f64::consts::PI, 0.0, 0.0)),
        Vector3::new(0.0, 0.0, 0.02),
    );
    let syms = symmetry_transformations(&info_with(vec![flip], vec![]), 0.01);
    assert_eq!(syms, [Se3::identity(), flip]);
}

#[test]
fn continuous_symmetries_are_discretised_as_bop_toolkit_does() {
    let offset_m = Vector3::new(0.01, -0.02, 0.0);
    let axis = Vector3::z();
    let flip = Se3::new(
        So3::exp(&Vector3::new(std::f64::consts::PI, 0.0, 0.0)),
        Vector3::zeros(),
    );
    let info = info_with(vec![flip], vec![ContinuousSymmetry { axis, offset_m }]);
    let syms = symmetry_transformations(&info, 0.01);
    // ceil(π / 0.01) = 315 rotations for each of the identity and the flip.
    assert_eq!(syms.len(), 2 * 315);
    let step = 2.0 * std::f64::consts::PI / 315.0;
    for (i, sym) in syms[..315].iter().enumerate() {
        // Rotations about the axis through `offset`, by i·step.
        assert!((sym.transform(&offset_m) - offset_m).norm() < 1e-15);
        let angle = sym.rotation.log();
        assert_relative_eq!(
            angle.norm(),
            (i as f64 * step).min(2.0 * std::f64::consts::PI - i as f64 * step),
            epsilon = 1e-9
        );
    }
    // The second half is each rotation composed with the flip: C·D.
    assert_relative_eq!(
        syms[315 + 7].matrix(),
        (syms[7] * flip).matrix(),
        epsilon = 1e-15
    );
}
