//! The reference backward pass against central finite differences of the
//! reference forward pass, for every parameter group and both pose twists.
//!
//! The forward has hard cut-offs (alpha < 1/255 skipped, the 0.99 cap, the
//! T < 1e-4 stop, the colour clamp at 0, the J clamp), where it jumps or
//! kinks. The scenes keep away from most of them by construction (opacity
//! ≤ 0.6, so no cap and T stays far above 1e-4 with this few Gaussians; DC
//! colours well above 0), but a pixel can still sit on the 1/255 edge of a
//! splat. Each difference is therefore also taken one-sided on both sides:
//! where the two disagree the function is not smooth inside the step, and
//! the parameter is skipped (and counted: the test fails if more than a few
//! percent are).

mod reference_common;

use lie::{Se3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reference_common::{camera, random_scene, tilted_pose};
use splat::gradients::{Gradients, ImageGradients};
use splat::loss::{LossConfig, Observation};
use splat::reference::loss::loss;
use splat::reference::{backward, rasterize, render_frame, Projection, RasterImages};
use splat::{GaussianModel, RenderSettings};

type Objective = dyn Fn(&RasterImages) -> (f64, ImageGradients);

/// `Σ w·image` over every output image, with fixed random weights.
fn linear_objective(
    seed: u64,
    width: u32,
    height: u32,
) -> impl Fn(&RasterImages) -> (f64, ImageGradients) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut w = ImageGradients::zeros(width, height);
    let mut normal = || rng.random_range(-1.0..1.0);
    w.rgb.iter_mut().flatten().for_each(|v| *v = normal());
    w.nocs.iter_mut().flatten().for_each(|v| *v = normal());
    w.depth.iter_mut().for_each(|v| *v = normal());
    w.alpha.iter_mut().for_each(|v| *v = normal());
    move |img: &RasterImages| {
        let mut value = 0.0;
        for p in 0..img.rgb.len() {
            for ch in 0..3 {
                value += w.rgb[p][ch] * img.rgb[p][ch] + w.nocs[p][ch] * img.nocs[p][ch];
            }
            value += w.depth[p] * img.depth[p] + w.alpha[p] * img.alpha[p];
        }
        (value, w.clone())
    }
}

struct Setup {
    model: GaussianModel,
    pose: Se3,
    camera: lie::Camera,
    settings: RenderSettings,
}

impl Setup {
    fn new(model: GaussianModel) -> Self {
        let nocs_box = Some(([-0.7, -0.7, -0.7], [0.7, 0.7, 0.7]));
        let settings = RenderSettings {
            background: [0.2, 0.5, 0.8],
            nocs_box,
            ..RenderSettings::default()
        };
        Self {
            model,
            pose: tilted_pose(3.0),
            camera: camera(32, 32, 40.0),
            settings,
        }
    }

    fn eval(&self, model: &GaussianModel, pose: &Se3, objective: &Objective) -> f64 {
        objective(
            &render_frame(model, pose, &self.camera, &self.settings)
                .unwrap()
                .images,
        )
        .0
    }

    fn gradients(&self, objective: &Objective) -> Gradients {
        let frame = render_frame(&self.model, &self.pose, &self.camera, &self.settings).unwrap();
        let (_, v_images) = objective(&frame.images);
        backward(&self.model, &frame, &v_images).unwrap()
    }
}

/// Tallies of one gradient check.
#[derive(Default)]
struct Check {
    compared: usize,
    /// Parameters whose one-sided differences disagree (a cut-off inside the step).
    skipped: Vec<String>,
    failures: Vec<String>,
}

impl Check {
    /// Compares `analytic` with the difference quotients of `f` at the
    /// points `x_minus < x0 < x_plus` (given as offsets, since f32
    /// parameters can only move by representable steps).
    fn compare(
        &mut self,
        name: &str,
        analytic: f64,
        scale: f64,
        steps: [f64; 2],
        values: [f64; 3],
    ) {
        let ([h_minus, h_plus], [f_minus, f0, f_plus]) = (steps, values);
        let forward = (f_plus - f0) / h_plus;
        let backward = (f0 - f_minus) / h_minus;
        let central = (f_plus - f_minus) / (h_plus + h_minus);
        if (forward - backward).abs() > 1e-2 * forward.abs().max(backward.abs()) + 1e-7 * scale {
            self.skipped
                .push(format!("{name}: one-sided {backward:.4e} | {forward:.4e}"));
            return;
        }
        self.compared += 1;
        let tolerance = 1e-3 * analytic.abs().max(central.abs()) + 1e-6 * scale;
        if (analytic - central).abs() > tolerance {
            self.failures.push(format!(
                "{name}: analytic {analytic:.6e}, finite difference {central:.6e}"
            ));
        }
    }

    fn assert_ok(&self, what: &str) {
        assert!(
            self.failures.is_empty(),
            "{what}: {} mismatches:\n{}",
            self.failures.len(),
            self.failures.join("\n")
        );
        let total = self.compared + self.skipped.len();
        assert!(self.compared > 0, "{what}: nothing compared");
        assert!(
            self.skipped.len() * 20 <= total,
            "{what}: {} of {total} finite differences straddle a cut-off:\n{}",
            self.skipped.len(),
            self.skipped.join("\n")
        );
    }
}

/// A model parameter as a scalar: (group, Gaussian, component).
#[derive(Clone, Copy, Debug)]
enum Group {
    Means,
    LogScales,
    Rotations,
    OpacityLogits,
    Sh,
}

fn param_mut(model: &mut GaussianModel, group: Group, i: usize, c: usize) -> &mut f32 {
    let k = model.sh_coeffs_per_gaussian();
    match group {
        Group::Means => &mut model.means[i][c],
        Group::LogScales => &mut model.log_scales[i][c],
        Group::Rotations => &mut model.rotations[i][c],
        Group::OpacityLogits => &mut model.opacity_logits[i],
        Group::Sh => &mut model.sh[i * k + c / 3][c % 3],
    }
}

fn analytic(g: &Gradients, k_sh: usize, group: Group, i: usize, c: usize) -> f64 {
    let m = &g.model;
    match group {
        Group::Means => m.means[i][c],
        Group::LogScales => m.log_scales[i][c],
        Group::Rotations => m.rotations[i][c],
        Group::OpacityLogits => m.opacity_logits[i],
        Group::Sh => m.sh[i * k_sh + c / 3][c % 3],
    }
}

fn components(model: &GaussianModel, group: Group) -> usize {
    match group {
        Group::Means | Group::LogScales => 3,
        Group::Rotations => 4,
        Group::OpacityLogits => 1,
        Group::Sh => 3 * model.sh_coeffs_per_gaussian(),
    }
}

fn check_model_group(
    setup: &Setup,
    objective: &Objective,
    grads: &Gradients,
    group: Group,
) -> Check {
    let mut check = Check::default();
    let k_sh = setup.model.sh_coeffs_per_gaussian();
    let scale = (0..setup.model.len())
        .flat_map(|i| (0..components(&setup.model, group)).map(move |c| (i, c)))
        .map(|(i, c)| analytic(grads, k_sh, group, i, c).abs())
        .fold(0.0, f64::max);
    let f0 = setup.eval(&setup.model, &setup.pose, objective);
    for i in 0..setup.model.len() {
        for c in 0..components(&setup.model, group) {
            let mut model = setup.model.clone();
            let x0 = *param_mut(&mut model, group, i, c);
            let h = 1e-5 * x0.abs().max(0.1);
            let (x_plus, x_minus) = (x0 + h, x0 - h);
            *param_mut(&mut model, group, i, c) = x_plus;
            let f_plus = setup.eval(&model, &setup.pose, objective);
            *param_mut(&mut model, group, i, c) = x_minus;
            let f_minus = setup.eval(&model, &setup.pose, objective);
            let steps = [
                f64::from(x0) - f64::from(x_minus),
                f64::from(x_plus) - f64::from(x0),
            ];
            let name = format!("{group:?}[{i}][{c}]");
            check.compare(
                &name,
                analytic(grads, k_sh, group, i, c),
                scale,
                steps,
                [f_minus, f0, f_plus],
            );
        }
    }
    check
}

fn check_twists(setup: &Setup, objective: &Objective, grads: &Gradients) -> Check {
    let mut check = Check::default();
    let h = 1e-6;
    let f0 = setup.eval(&setup.model, &setup.pose, objective);
    for (side, analytic) in [("left", grads.left_twist), ("right", grads.right_twist)] {
        let scale = analytic.amax();
        for k in 0..6 {
            let tau = Vector6::ith(k, h);
            let perturb = |tau: &Vector6| match side {
                "left" => setup.pose.left_perturb(tau),
                _ => setup.pose.right_perturb(tau),
            };
            let f_plus = setup.eval(&setup.model, &perturb(&tau), objective);
            let f_minus = setup.eval(&setup.model, &perturb(&-tau), objective);
            check.compare(
                &format!("{side} twist[{k}]"),
                analytic[k],
                scale,
                [h, h],
                [f_minus, f0, f_plus],
            );
        }
    }
    check
}

const GROUPS: [Group; 5] = [
    Group::Means,
    Group::LogScales,
    Group::Rotations,
    Group::OpacityLogits,
    Group::Sh,
];

fn check_everything(setup: &Setup, objective: &Objective) {
    let grads = setup.gradients(objective);
    for group in GROUPS {
        check_model_group(setup, objective, &grads, group).assert_ok(&format!("{group:?}"));
    }
    check_twists(setup, objective, &grads).assert_ok("pose twists");
}

#[test]
fn gradients_of_a_linear_loss_match_finite_differences() {
    for (seed, n) in [(21, 8), (22, 14)] {
        let setup = Setup::new(random_scene(seed, n, 3));
        check_everything(&setup, &linear_objective(seed, 32, 32));
    }
}

#[test]
fn gradients_through_the_jacobian_clamp_colour_clamp_and_alpha_cap() {
    let mut model = random_scene(31, 6, 1);
    // Two wide Gaussians centred beyond the clamp limits left and right of
    // the view (|x/z| > 0.4 + 0.15), large enough to reach into the image.
    let pose = tilted_pose(3.0);
    // (At different depths: swapping the order of two overlapping splats is a jump.)
    for (x_cam, z_cam) in [(-2.2, 3.0), (2.0, 3.3)] {
        let p = pose
            .inverse()
            .transform(&lie::Vector3::new(x_cam, 0.1, z_cam));
        model.means.push(p.map(|v| v as f32).into());
        model
            .log_scales
            .push([1.0f32.ln(), 0.5f32.ln(), 0.3f32.ln()]);
        model.rotations.push([0.9, 0.1, 0.3, -0.2]);
        model.opacity_logits.push(reference_common::logit(0.4));
        model.sh.extend([
            [0.3, 0.2, 0.1],
            [0.05, -0.05, 0.1],
            [0.1, 0.0, -0.1],
            [-0.1, 0.1, 0.0],
        ]);
    }
    // One whose red channel is clamped at 0 everywhere, and one so opaque
    // that its alpha is capped at 0.99 near its centre.
    model.sh[0] = [-3.0, 0.3, 0.3];
    model.opacity_logits[1] = reference_common::logit(0.9999);
    model.log_scales[1] = [0.5f32.ln(), 0.4f32.ln(), 0.45f32.ln()];

    let setup = Setup::new(model);
    let frame = render_frame(&setup.model, &setup.pose, &setup.camera, &setup.settings).unwrap();
    for i in [6, 7] {
        let g = frame.projections[i]
            .visible()
            .expect("wide Gaussian is visible");
        assert!(g.jacobian_clamped[0], "Gaussian {i} should hit the x clamp");
    }
    let clamped = frame.projections[0].visible().unwrap();
    assert_eq!(clamped.rgb_clamped, [true, false, false]);
    let opaque = frame.projections[1].visible().unwrap();
    let capped_pixels = (0..32 * 32)
        .filter(|p| {
            let d = [
                opaque.mean2d[0] - f64::from(p % 32),
                opaque.mean2d[1] - f64::from(p / 32),
            ];
            let [a, b, c] = opaque.conic;
            let power = -0.5 * (a * d[0] * d[0] + c * d[1] * d[1]) - b * d[0] * d[1];
            opaque.opacity * power.exp() > 0.99
        })
        .count();
    assert!(capped_pixels > 0, "no pixel reaches the 0.99 cap");
    let objective = linear_objective(5, 32, 32);
    check_everything(&setup, &objective);
    let grads = setup.gradients(&objective);
    assert_eq!(
        grads.model.sh[0][0], 0.0,
        "a clamped channel has no colour gradient"
    );
}

#[test]
fn a_lower_rendered_sh_degree_has_no_gradient_above_it() {
    let mut setup = Setup::new(random_scene(41, 6, 3));
    setup.settings.sh_degree = Some(1);
    let objective = linear_objective(6, 32, 32);
    let grads = setup.gradients(&objective);
    for i in 0..setup.model.len() {
        assert!(grads.model.sh[i * 16 + 4..(i + 1) * 16]
            .iter()
            .flatten()
            .all(|&v| v == 0.0));
        assert!(grads.model.sh[i * 16 + 1..i * 16 + 4]
            .iter()
            .flatten()
            .any(|&v| v != 0.0));
    }
    check_model_group(&setup, &objective, &grads, Group::Sh).assert_ok("SH at degree 1");
}

#[test]
fn gradients_of_the_refiner_loss_match_finite_differences() {
    let setup = Setup::new(random_scene(51, 10, 1));
    // The observation: the same scene from a slightly different pose, with
    // a mask and holes in the depth.
    let moved = setup
        .pose
        .left_perturb(&Vector6::new(0.02, -0.01, 0.05, 0.01, 0.02, -0.01));
    let observed = render_frame(&setup.model, &moved, &setup.camera, &setup.settings)
        .unwrap()
        .images;
    let obs_rgb: Vec<[f32; 3]> = observed.rgb.iter().map(|c| c.map(|v| v as f32)).collect();
    let obs_depth: Vec<f32> = observed
        .depth
        .iter()
        .zip(&observed.alpha)
        .enumerate()
        .map(|(p, (d, a))| {
            if p % 7 == 0 || *a < 0.2 {
                0.0
            } else {
                (d / a) as f32
            }
        })
        .collect();
    let mask: Vec<bool> = (0..obs_rgb.len()).map(|p| p % 5 != 0).collect();
    // The rendered-alpha mask would switch pixels in and out under the
    // perturbation (a jump), so this check uses the observed mask only.
    // The silhouette term carries ∂L/∂alpha into the backward.
    let config = LossConfig {
        depth_weight: 0.05,
        min_rendered_alpha: None,
        silhouette_weight: 0.5,
        ..LossConfig::default()
    };
    let objective = move |img: &RasterImages| {
        let obs = Observation {
            rgb: &obs_rgb,
            depth: Some(&obs_depth),
            mask: Some(&mask),
            unknown: None,
            hidden: None, coverage: None,
        };
        let (terms, grads) = loss(img, &obs, &config).unwrap();
        (terms.total, grads)
    };
    check_everything(&setup, &objective);
}

/// The 2D gradients directly: perturb the projected quantities and rasterize
/// again with the same tile lists.
#[test]
fn gradients_2d_match_finite_differences_of_the_rasterizer() {
    let setup = Setup::new(random_scene(61, 12, 0));
    let objective = linear_objective(8, 32, 32);
    let frame = render_frame(&setup.model, &setup.pose, &setup.camera, &setup.settings).unwrap();
    let grads = setup.gradients(&objective);
    let eval = |projections: &[Projection]| {
        objective(&rasterize(
            projections,
            &frame.tiles,
            &setup.camera,
            &setup.settings,
        ))
        .0
    };
    let f0 = eval(&frame.projections);
    let mut check = Check::default();
    let h = 1e-7;
    for i in 0..setup.model.len() {
        if frame.projections[i].visible().is_none() {
            continue;
        }
        let g2 = grads.per_gaussian_2d[i];
        let fields: [(&str, f64); 13] = [
            ("mean2d.x", g2.mean2d[0]),
            ("mean2d.y", g2.mean2d[1]),
            ("conic.x", g2.conic[0]),
            ("conic.y", g2.conic[1]),
            ("conic.z", g2.conic[2]),
            ("opacity", g2.opacity),
            ("rgb.r", g2.rgb[0]),
            ("rgb.g", g2.rgb[1]),
            ("rgb.b", g2.rgb[2]),
            ("depth", g2.depth),
            ("nocs.x", g2.nocs[0]),
            ("nocs.y", g2.nocs[1]),
            ("nocs.z", g2.nocs[2]),
        ];
        for (field, (name, analytic)) in fields.into_iter().enumerate() {
            let shifted = |delta: f64| {
                let mut p = frame.projections.clone();
                let Projection::Visible(g) = &mut p[i] else {
                    unreachable!()
                };
                let slot = match field {
                    0 | 1 => &mut g.mean2d[field],
                    2..=4 => &mut g.conic[field - 2],
                    5 => &mut g.opacity,
                    6..=8 => &mut g.rgb[field - 6],
                    9 => &mut g.depth,
                    _ => &mut g.nocs[field - 10],
                };
                *slot += delta;
                eval(&p)
            };
            check.compare(
                &format!("{name}[{i}]"),
                analytic,
                1.0,
                [h, h],
                [shifted(-h), f0, shifted(h)],
            );
        }
    }
    check.assert_ok("2D gradients");
}

/// With `pixel_scale` above 1 the opacity depends on the 2D covariance
/// (the low-pass's opacity scale): that path too.
#[test]
fn gradients_with_the_box_filtered_low_pass_match_finite_differences() {
    let mut setup = Setup::new(random_scene(71, 10, 1));
    setup.settings.pixel_scale = [2.5, 1.6];
    let frame = render_frame(&setup.model, &setup.pose, &setup.camera, &setup.settings).unwrap();
    assert!(
        frame
            .projections
            .iter()
            .filter_map(Projection::visible)
            .all(|g| g.opacity_scale < 0.999),
        "every splat should be dimmed by the box filter"
    );
    check_everything(&setup, &linear_objective(9, 32, 32));
}
