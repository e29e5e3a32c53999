//! Reverse mode of the renderer: image gradients → per-Gaussian 2D gradients
//! (the rasterizer's backward, as INRIA walks it: each pixel's list from its
//! last contributor back to the front, undoing T from the final transmittance)
//! → gradients of the model parameters and of the pose.
//!
//! The gradients are exact derivatives of the forward pass wherever it is
//! differentiable; the forward's hard cut-offs (1/255, the 0.99 cap, the
//! T < 1e-4 stop, the colour clamp, the J clamp) contribute their one-sided
//! derivative, which is zero for a capped alpha or a clamped channel.

use lie::{
    point_wrt_left_twist, point_wrt_right_twist, rotation_wrt_left_twist, rotation_wrt_right_twist,
};
use lie::{Se3, Vector6};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector3};
use rayon::prelude::*;

use super::project::ProjectedGaussian;
use super::raster::{splat_at, tile_pixels, MAX_ALPHA};
use super::{Frame, RenderError};
use crate::gradients::{Gradients, Gradients2d, ImageGradients, ModelGradients};
use crate::model::{sh_coeffs_for_degree, GaussianModel};
use crate::render_settings::{low_pass, LowPass};
use crate::sh;

impl ImageGradients {
    fn check_size(&self, expected: usize) -> Result<(), RenderError> {
        let sizes = [
            ("rgb", self.rgb.len()),
            ("depth", self.depth.len()),
            ("alpha", self.alpha.len()),
            ("nocs", self.nocs.len()),
        ];
        for (field, len) in sizes {
            if len != expected {
                return Err(RenderError::GradientShape {
                    field,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }
}

impl Gradients2d {
    fn add(&mut self, o: &Gradients2d) {
        for a in 0..2 {
            self.mean2d[a] += o.mean2d[a];
        }
        for a in 0..3 {
            self.conic[a] += o.conic[a];
            self.rgb[a] += o.rgb[a];
            self.nocs[a] += o.nocs[a];
        }
        self.opacity += o.opacity;
        self.depth += o.depth;
    }
}

/// Reverse mode of the whole render: `frame` must come from
/// [`render_frame`](super::render_frame) of this `model`.
pub fn backward(
    model: &GaussianModel,
    frame: &Frame,
    v_images: &ImageGradients,
) -> Result<Gradients, RenderError> {
    let per_gaussian_2d = backward_2d(frame, v_images)?;
    let (model_grads, left_twist, right_twist) = backward_3d(model, frame, &per_gaussian_2d)?;
    Ok(Gradients {
        model: model_grads,
        left_twist,
        right_twist,
        per_gaussian_2d,
    })
}

/// The rasterizer's backward: image gradients → one [`Gradients2d`] per Gaussian.
pub fn backward_2d(
    frame: &Frame,
    v_images: &ImageGradients,
) -> Result<Vec<Gradients2d>, RenderError> {
    v_images.check_size(frame.images.rgb.len())?;
    // Each tile accumulates into a buffer indexed by list position, and the
    // tiles are summed in order afterwards: deterministic, and no locks.
    let per_tile: Vec<Vec<Gradients2d>> = (0..frame.tiles.lists.len())
        .into_par_iter()
        .map(|t| tile_backward(frame, v_images, t))
        .collect();
    let mut out = vec![Gradients2d::default(); frame.projections.len()];
    for (list, grads) in frame.tiles.lists.iter().zip(&per_tile) {
        for (&gi, g) in list.iter().zip(grads) {
            out[gi as usize].add(g);
        }
    }
    Ok(out)
}

/// Number of blended channels: rgb, depth, nocs.
const CHANNELS: usize = 7;

fn blended_channels(g: &ProjectedGaussian) -> [f64; CHANNELS] {
    [
        g.rgb[0], g.rgb[1], g.rgb[2], g.depth, g.nocs[0], g.nocs[1], g.nocs[2],
    ]
}

fn tile_backward(frame: &Frame, v_images: &ImageGradients, tile: usize) -> Vec<Gradients2d> {
    let list = &frame.tiles.lists[tile];
    let mut grads = vec![Gradients2d::default(); list.len()];
    let background = frame.settings.background.map(f64::from);
    for (x, y) in tile_pixels(&frame.tiles, tile, &frame.camera) {
        let idx = y as usize * frame.camera.width as usize + x as usize;
        let final_t = frame.images.final_transmittance[idx];
        let v_rgb = v_images.rgb[idx];
        let v_nocs = v_images.nocs[idx];
        let v_pixel = [
            v_rgb[0],
            v_rgb[1],
            v_rgb[2],
            v_images.depth[idx],
            v_nocs[0],
            v_nocs[1],
            v_nocs[2],
        ];
        // dL/dT_final, through `T_final·background` and `alpha = 1 − T_final`;
        // each contributor then gets dT_final/dα = −T_final/(1 − α) of it.
        let v_final_t =
            (0..3).map(|ch| background[ch] * v_rgb[ch]).sum::<f64>() - v_images.alpha[idx];

        let mut t = final_t;
        // Blend of everything behind the current entry, as seen through it
        // (INRIA's `accum_rec`), and the entry just behind.
        let mut behind = [0.0; CHANNELS];
        let mut next_alpha = 0.0;
        let mut next_values = [0.0; CHANNELS];
        for j in (0..frame.images.last_contributor[idx] as usize).rev() {
            let Some(g) = frame.projections[list[j] as usize].visible() else {
                continue;
            };
            let Some(s) = splat_at(g, x, y) else { continue };
            t /= 1.0 - s.alpha;
            let values = blended_channels(g);
            let mut v_alpha = 0.0;
            for ch in 0..CHANNELS {
                behind[ch] = next_alpha * next_values[ch] + (1.0 - next_alpha) * behind[ch];
                v_alpha += (values[ch] - behind[ch]) * t * v_pixel[ch];
            }
            v_alpha += -final_t / (1.0 - s.alpha) * v_final_t;
            next_alpha = s.alpha;
            next_values = values;

            let w = s.alpha * t;
            let acc = &mut grads[j];
            for ch in 0..3 {
                acc.rgb[ch] += w * v_pixel[ch];
                acc.nocs[ch] += w * v_pixel[4 + ch];
            }
            acc.depth += w * v_pixel[3];
            if s.raw_alpha >= MAX_ALPHA {
                continue; // capped: alpha does not depend on opacity or shape here
            }
            acc.opacity += s.gauss * v_alpha;
            let v_power = v_alpha * g.opacity * s.gauss;
            let [dx, dy] = s.d;
            let [cx, cy, cz] = g.conic;
            acc.mean2d[0] += v_power * (-cx * dx - cy * dy);
            acc.mean2d[1] += v_power * (-cz * dy - cy * dx);
            acc.conic[0] += v_power * (-0.5 * dx * dx);
            acc.conic[1] += v_power * (-dx * dy);
            acc.conic[2] += v_power * (-0.5 * dy * dy);
        }
    }
    grads
}

/// Gradient with respect to the pose's matrix entries, before it is mapped
/// onto a twist: dL/dR (3×3) and dL/dt.
#[derive(Clone, Copy, Debug)]
struct PoseMatrixGradient {
    v_rotation: Matrix3<f64>,
    v_translation: Vector3<f64>,
}

/// One Gaussian's parameter gradients.
struct GaussianGradient {
    mean: Vector3<f64>,
    log_scale: Vector3<f64>,
    rotation: [f64; 4],
    opacity_logit: f64,
    sh: Vec<[f64; 3]>,
}

/// The projection's backward: per-Gaussian 2D gradients → model and pose
/// gradients (left and right twist). `v_2d` holds one entry per Gaussian.
pub fn backward_3d(
    model: &GaussianModel,
    frame: &Frame,
    v_2d: &[Gradients2d],
) -> Result<(ModelGradients, Vector6, Vector6), RenderError> {
    let n = model.len();
    for (field, len) in [
        ("number of projections", frame.projections.len()),
        ("number of 2D gradients", v_2d.len()),
    ] {
        if len != n {
            return Err(RenderError::FrameMismatch {
                field,
                len,
                expected: n,
            });
        }
    }
    if frame.sh_degree > model.sh_degree {
        return Err(RenderError::FrameMismatch {
            field: "SH degree of the frame",
            len: frame.sh_degree as usize,
            expected: model.sh_degree as usize,
        });
    }
    let low_pass = low_pass(frame.settings.pixel_scale).map_err(RenderError::InvalidSettings)?;
    let k_sh = model.sh_coeffs_per_gaussian();
    let per_gaussian: Vec<Option<(GaussianGradient, PoseMatrixGradient)>> = (0..n)
        .into_par_iter()
        .map(|i| {
            frame.projections[i]
                .visible()
                .map(|g| gaussian_backward(model, frame, &low_pass, i, g, &v_2d[i]))
        })
        .collect();

    let mut grads = ModelGradients {
        means: vec![[0.0; 3]; n],
        log_scales: vec![[0.0; 3]; n],
        rotations: vec![[0.0; 4]; n],
        opacity_logits: vec![0.0; n],
        sh: vec![[0.0; 3]; n * k_sh],
    };
    let mut pose = PoseMatrixGradient {
        v_rotation: Matrix3::zeros(),
        v_translation: Vector3::zeros(),
    };
    for (i, entry) in per_gaussian.into_iter().enumerate() {
        let Some((g, p)) = entry else { continue };
        grads.means[i] = g.mean.into();
        grads.log_scales[i] = g.log_scale.into();
        grads.rotations[i] = g.rotation;
        grads.opacity_logits[i] = g.opacity_logit;
        grads.sh[i * k_sh..(i + 1) * k_sh].copy_from_slice(&g.sh);
        pose.v_rotation += p.v_rotation;
        pose.v_translation += p.v_translation;
    }
    let (left, right) = pose_twist_gradients(&frame.cam_from_obj, &pose);
    Ok((grads, left, right))
}

/// Maps dL/dR, dL/dt onto the two twists at τ = 0.
fn pose_twist_gradients(cam_from_obj: &Se3, pose: &PoseMatrixGradient) -> (Vector6, Vector6) {
    let t = cam_from_obj.translation;
    // Under either perturbation the translation moves like the image of the
    // object origin: exp(τ)·t on the left, T·exp(τ)·0 on the right.
    let mut left = point_wrt_left_twist(&t).transpose() * pose.v_translation;
    let mut right =
        point_wrt_right_twist(cam_from_obj, &Vector3::zeros()).transpose() * pose.v_translation;
    let d_left = rotation_wrt_left_twist(&cam_from_obj.rotation);
    let d_right = rotation_wrt_right_twist(&cam_from_obj.rotation);
    for k in 0..3 {
        left[3 + k] += pose.v_rotation.dot(&d_left[k]);
        right[3 + k] += pose.v_rotation.dot(&d_right[k]);
    }
    (left, right)
}

fn gaussian_backward(
    model: &GaussianModel,
    frame: &Frame,
    low_pass: &LowPass,
    i: usize,
    g: &ProjectedGaussian,
    v2: &Gradients2d,
) -> (GaussianGradient, PoseMatrixGradient) {
    let k = frame.camera.intrinsics;
    let r = frame.cam_from_obj.rotation.matrix();
    let t = frame.cam_from_obj.translation;
    let mean = Vector3::from(model.means[i].map(f64::from));

    // Colour: rgb = max(Σ_k sh_k·Y_k(dir) + 0.5, 0), dir = normalize(μ − c_obj).
    let v_rgb: [f64; 3] =
        std::array::from_fn(|ch| if g.rgb_clamped[ch] { 0.0 } else { v2.rgb[ch] });
    let dir: [f64; 3] = g.view_dir.into();
    let basis = sh::basis(frame.sh_degree, dir);
    let basis_grad = sh::basis_gradient(frame.sh_degree, dir);
    let k_sh = model.sh_coeffs_per_gaussian();
    let coeffs = &model.sh[i * k_sh..(i + 1) * k_sh];
    let mut v_sh = vec![[0.0; 3]; k_sh];
    let mut v_dir = Vector3::zeros();
    for kk in 0..sh_coeffs_for_degree(frame.sh_degree) {
        v_sh[kk] = v_rgb.map(|v| basis[kk] * v);
        let v_y: f64 = (0..3).map(|ch| f64::from(coeffs[kk][ch]) * v_rgb[ch]).sum();
        v_dir += v_y * Vector3::from(basis_grad[kk]);
    }
    let v_view = (v_dir - g.view_dir * g.view_dir.dot(&v_dir)) / g.view_distance;
    let mut v_mean = v_view;
    let v_cam_centre = -v_view;

    // NOCS: the box is a constant of the render (see `Frame::nocs_box`).
    let (lo, hi) = frame.nocs_box;
    for a in 0..3 {
        // A zero-extent axis maps every mean to 0.5: no gradient.
        if hi[a] > lo[a] {
            v_mean[a] += v2.nocs[a] / (hi[a] - lo[a]);
        }
    }

    // 2D mean and depth from p.
    let p = g.p_cam;
    let z2 = p.z * p.z;
    let mut v_p = Vector3::new(
        k.fx / p.z * v2.mean2d[0],
        k.fy / p.z * v2.mean2d[1],
        -(k.fx * p.x * v2.mean2d[0] + k.fy * p.y * v2.mean2d[1]) / z2 + v2.depth,
    );

    // conic = (c, −b, a)/det of the dilated covariance (a, b, c).
    let [a, b, c] = g.cov2d;
    let det2 = (a * c - b * b).powi(2);
    let [vx, vy, vz] = v2.conic;
    let v_a = (-c * c * vx + b * c * vy - b * b * vz) / det2;
    let v_b = (2.0 * b * c * vx - (a * c + b * b) * vy + 2.0 * a * b * vz) / det2;
    let v_c = (-b * b * vx + a * b * vy - a * a * vz) / det2;
    // As a symmetric matrix: b sits in both off-diagonal entries.
    let mut v_cov2 = Matrix2::new(v_a, 0.5 * v_b, 0.5 * v_b, v_c);
    let sigmoid_opacity = g.opacity / g.opacity_scale;
    if low_pass.filters() {
        // opacity = σ·sqrt(det(Σ2 + native)/det(Σ2 + total)), and
        // d log det(M) = tr(M⁻¹·dM).
        // The projection kept (Σ2 + total)⁻¹ as the conic.
        let extra = [0, 1].map(|axis| low_pass.total[axis] - low_pass.native[axis]);
        let (an, cn) = (a - extra[0], c - extra[1]);
        let native_inv = Matrix2::new(cn, -b, -b, an) / (an * cn - b * b);
        let total_inv = Matrix2::new(g.conic[0], g.conic[1], g.conic[1], g.conic[2]);
        v_cov2 += (native_inv - total_inv) * (0.5 * v2.opacity * g.opacity);
    }

    // Σ2 = J·Σc·Jᵀ.
    let jac = g.jacobian;
    let v_cov_cam = jac.transpose() * v_cov2 * jac;
    let v_jac: Matrix2x3<f64> = 2.0 * v_cov2 * jac * g.cov_cam;

    // J = [[fx/z, 0, −fx·tx/z²], [0, fy/z, −fy·ty/z²]]; a clamped tx = z·limit.
    v_p.z += v_jac[(0, 0)] * (-k.fx / z2) + v_jac[(1, 1)] * (-k.fy / z2);
    for (row, f) in [(0, k.fx), (1, k.fy)] {
        let j_2 = jac[(row, 2)];
        if g.jacobian_clamped[row] {
            v_p.z += v_jac[(row, 2)] * (-j_2 / p.z);
        } else {
            v_p[row] += v_jac[(row, 2)] * (-f / z2);
            v_p.z += v_jac[(row, 2)] * (-2.0 * j_2 / p.z);
        }
    }

    // p = R·μ + t, Σc = R·Σ·Rᵀ, c_obj = −Rᵀ·t.
    v_mean += r.transpose() * v_p;
    let v_cov_obj = r.transpose() * v_cov_cam * r;
    let pose = PoseMatrixGradient {
        v_rotation: v_p * mean.transpose() + 2.0 * v_cov_cam * r * g.cov_obj
            - t * v_cam_centre.transpose(),
        v_translation: v_p - r * v_cam_centre,
    };

    // Σ = M·Mᵀ with M = Rg·diag(s).
    let m = g.rotation_obj * Matrix3::from_diagonal(&g.scales);
    let v_m = 2.0 * v_cov_obj * m;
    let v_scale = Vector3::from_fn(|col, _| v_m.column(col).dot(&g.rotation_obj.column(col)));
    let v_rotation_obj = v_m * Matrix3::from_diagonal(&g.scales);
    let v_unit_q = quaternion_matrix_vjp(g.unit_quaternion, &v_rotation_obj);
    let raw_norm = model.rotations[i]
        .iter()
        .map(|&v| f64::from(v).powi(2))
        .sum::<f64>()
        .sqrt();
    let q = g.unit_quaternion;
    let q_dot_v: f64 = (0..4).map(|a| q[a] * v_unit_q[a]).sum();

    let gradient = GaussianGradient {
        mean: v_mean,
        log_scale: v_scale.component_mul(&g.scales),
        rotation: std::array::from_fn(|a| (v_unit_q[a] - q[a] * q_dot_v) / raw_norm),
        opacity_logit: v2.opacity * g.opacity_scale * sigmoid_opacity * (1.0 - sigmoid_opacity),
        sh: v_sh,
    };
    (gradient, pose)
}

/// Vector-Jacobian product of [`quaternion_matrix`](super::project::quaternion_matrix):
/// dL/d(w, x, y, z) from dL/dRg.
fn quaternion_matrix_vjp([w, x, y, z]: [f64; 4], v: &Matrix3<f64>) -> [f64; 4] {
    let e = |r, c| v[(r, c)];
    [
        2.0 * (-z * e(0, 1) + y * e(0, 2) + z * e(1, 0) - x * e(1, 2) - y * e(2, 0) + x * e(2, 1)),
        2.0 * (y * e(0, 1) + z * e(0, 2) + y * e(1, 0) - 2.0 * x * e(1, 1) - w * e(1, 2)
            + z * e(2, 0)
            + w * e(2, 1)
            - 2.0 * x * e(2, 2)),
        2.0 * (-2.0 * y * e(0, 0) + x * e(0, 1) + w * e(0, 2) + x * e(1, 0) + z * e(1, 2)
            - w * e(2, 0)
            + z * e(2, 1)
            - 2.0 * y * e(2, 2)),
        2.0 * (-2.0 * z * e(0, 0) - w * e(0, 1) + x * e(0, 2) + w * e(1, 0) - 2.0 * z * e(1, 1)
            + y * e(1, 2)
            + x * e(2, 0)
            + y * e(2, 1)),
    ]
}
