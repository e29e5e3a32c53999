//! The gradients of a render's reverse-mode pass, as the CPU reference and
//! the GPU backward both return them: dL/d(output images) in, dL/d(each
//! projected Gaussian), dL/d(model parameters) and dL/d(pose twists) out.

use lie::Vector6;

/// dL/d(each output image) per pixel, row-major: what a loss hands to the backward pass.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageGradients {
    pub rgb: Vec<[f64; 3]>,
    pub depth: Vec<f64>,
    pub alpha: Vec<f64>,
    pub nocs: Vec<[f64; 3]>,
}

impl ImageGradients {
    /// All-zero gradients for a `width × height` image.
    pub fn zeros(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self {
            rgb: vec![[0.0; 3]; n],
            depth: vec![0.0; n],
            alpha: vec![0.0; n],
            nocs: vec![[0.0; 3]; n],
        }
    }
}

/// Gradient of the loss with respect to one Gaussian's projected (2D)
/// quantities: the interface between the rasterizer's backward and the
/// projection's backward. Zero for culled Gaussians.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gradients2d {
    /// dL/d`mean2d`, per pixel of displacement.
    pub mean2d: [f64; 2],
    /// dL/d`conic` as the three numbers `(x, y, z)` appear in
    /// `power = −½(x·dx² + z·dy²) − y·dx·dy` (so `y` is twice INRIA's
    /// `dL_dconic2D.y`, which is taken per off-diagonal entry).
    pub conic: [f64; 3],
    /// dL/d`opacity` (after the sigmoid).
    pub opacity: f64,
    /// dL/d`rgb` (the clamped colour; the clamp is applied later, in the projection's backward).
    pub rgb: [f64; 3],
    /// dL/d`depth` (camera z).
    pub depth: f64,
    /// dL/d`nocs`.
    pub nocs: [f64; 3],
}

/// Gradients of the loss with respect to the model's parameters, laid out as
/// [`GaussianModel`](crate::GaussianModel)'s fields (rotations: of the raw,
/// unnormalised quaternion).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelGradients {
    pub means: Vec<[f64; 3]>,
    pub log_scales: Vec<[f64; 3]>,
    pub rotations: Vec<[f64; 4]>,
    pub opacity_logits: Vec<f64>,
    /// `sh[i * K + k]`, as [`GaussianModel::sh`](crate::GaussianModel::sh);
    /// zero above the evaluated degree.
    pub sh: Vec<[f64; 3]>,
}

/// Everything a backward pass computes.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradients {
    pub model: ModelGradients,
    /// dL/dτ at τ = 0 for `cam_from_obj ← exp(τ)·cam_from_obj` (camera frame).
    pub left_twist: Vector6,
    /// dL/dτ at τ = 0 for `cam_from_obj ← cam_from_obj·exp(τ)` (object frame).
    pub right_twist: Vector6,
    /// The intermediate per-Gaussian gradients, one per Gaussian.
    pub per_gaussian_2d: Vec<Gradients2d>,
}
