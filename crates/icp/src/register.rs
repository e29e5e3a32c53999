//! Point-to-plane ICP between the ray-cast model points and the observed
//! depth, updating `cam_from_obj` by left perturbations `exp(τ)·T`
//! (τ = [ρ, φ] in the camera frame).
//!
//! Each stage of the coarse-to-fine schedule first re-casts the rays at the
//! current pose (the visible part of the model changes as the pose moves),
//! then iterates: nearest target point of every source point within the
//! stage's distance; the closest `trim_fraction` of those pairs; Tukey
//! weights on the point-to-plane residuals with a scale from their median
//! absolute value; one Gauss-Newton step on the 6×6 (or 3×3) normal
//! equations. A stage ends when the step is below the tolerances.

use lie::{point_wrt_left_twist, Se3, Vector3, Vector6};
use nalgebra::{Matrix3, Matrix6};
use rayon::prelude::*;

use crate::error::IcpError;
use crate::observation::Observation;
use crate::raycast::{check_pose, mask_pixels, GaussianRaycaster, SourceCloud};
use crate::target::{TargetCloud, TargetOptions};

/// Tukey's biweight constant for 95 % efficiency on Gaussian residuals.
const TUKEY_C: f64 = 4.685;
/// Median absolute residual → standard deviation, for Gaussian residuals.
const MAD_TO_SIGMA: f64 = 1.4826;

/// Which parts of the pose ICP may change.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Dof {
    /// Translation only: the paper's depth correction, with the rotation of
    /// the coarse pose kept.
    Translation,
    /// Rotation and translation.
    #[default]
    Full,
}

/// GS-ICP settings; [`IcpOptions::default`] is what the pipeline uses.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpOptions {
    pub dof: Dof,
    /// The first this many stages move only the translation, whatever
    /// `dof` says: far from the depth, a rotation fitted to wrong
    /// correspondences can swing the pose tens of degrees away.
    pub translation_only_stages: usize,
    /// Largest correspondence distance of each stage, coarse to fine,
    /// metres. The first must exceed the expected error of the initial pose.
    pub stage_distances_m: Vec<f64>,
    /// Gauss-Newton steps per stage at most.
    pub max_iterations: usize,
    /// Fraction of the correspondences (the closest ones) that each step
    /// uses: the rest is taken for occlusion, depth holes and mask errors.
    pub trim_fraction: f64,
    /// Lower bound of the Tukey kernel's width, metres, so that the scale
    /// estimate cannot collapse below the sensor noise once ICP converges.
    pub min_kernel_width_m: f64,
    /// A stage has converged when a step moves less than these.
    pub translation_tolerance_m: f64,
    pub rotation_tolerance_rad: f64,
    /// Rays are cast through every `ray_stride_px`-th mask pixel in x and y.
    pub ray_stride_px: u32,
    /// Fewer source points, target points or correspondences than this make
    /// the frame not registrable.
    pub min_points: usize,
    pub target: TargetOptions,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self {
            dof: Dof::Full,
            translation_only_stages: 0,
            stage_distances_m: vec![0.05, 0.025, 0.012, 0.006],
            max_iterations: 30,
            trim_fraction: 0.9,
            min_kernel_width_m: 0.003,
            translation_tolerance_m: 1e-5,
            rotation_tolerance_rad: 1e-5,
            ray_stride_px: 2,
            min_points: 30,
            target: TargetOptions::default(),
        }
    }
}

impl IcpOptions {
    fn check(&self) -> Result<(), IcpError> {
        let bad = |what: String| Err(IcpError::InvalidOptions(what));
        if self.stage_distances_m.is_empty() || !self.stage_distances_m.iter().all(|d| d.is_finite() && *d > 0.0) {
            return bad(format!("stage_distances_m must be positive and non-empty, got {:?}", self.stage_distances_m));
        }
        if !(self.trim_fraction > 0.0 && self.trim_fraction <= 1.0) {
            return bad(format!("trim_fraction must be in (0, 1], got {}", self.trim_fraction));
        }
        for (name, value) in [
            ("min_kernel_width_m", self.min_kernel_width_m),
            ("translation_tolerance_m", self.translation_tolerance_m),
            ("rotation_tolerance_rad", self.rotation_tolerance_rad),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return bad(format!("{name} must be >= 0, got {value}"));
            }
        }
        if self.ray_stride_px == 0 || self.min_points < 6 {
            return bad(format!("ray_stride_px must be >= 1 and min_points >= 6, got {} and {}", self.ray_stride_px, self.min_points));
        }
        Ok(())
    }
}

/// The outcome of a registration; reject it on a low `inlier_fraction` or a
/// high `rmse_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct Registration {
    /// The registered pose, metres.
    pub cam_from_obj: Se3,
    /// Fraction of the source points (cast at the final pose) that have a
    /// target point within the last stage's distance.
    pub inlier_fraction: f64,
    /// Root mean square point-to-plane residual of those inliers, metres.
    pub rmse_m: f64,
    /// Gauss-Newton steps over all stages.
    pub iterations: usize,
    /// Whether the last stage ended by the tolerances rather than by
    /// `max_iterations`.
    pub converged: bool,
    /// Source points at the final pose, and target points.
    pub source_points: usize,
    pub target_points: usize,
}

/// GS-ICP: registers the model behind `raycaster` to the depth inside the
/// observation's mask, starting from `cam_from_obj`.
pub fn register(
    raycaster: &GaussianRaycaster,
    observation: &Observation,
    cam_from_obj: &Se3,
    options: &IcpOptions,
) -> Result<Registration, IcpError> {
    options.check()?;
    check_pose(cam_from_obj)?;
    let target = TargetCloud::from_observation(observation, &options.target, options.min_points)?;
    register_to(raycaster, observation, &target, cam_from_obj, options)
}

/// [`register`] against a target cloud built beforehand from `observation`
/// (with `options.target`): for several starts on one frame, which would
/// otherwise down-sample, clean and fit normals to the same depth each time.
pub fn register_to(
    raycaster: &GaussianRaycaster,
    observation: &Observation,
    target: &TargetCloud,
    cam_from_obj: &Se3,
    options: &IcpOptions,
) -> Result<Registration, IcpError> {
    options.check()?;
    check_pose(cam_from_obj)?;
    let camera = observation.camera();
    let pixels = mask_pixels(observation.mask(), camera.width, options.ray_stride_px);
    let cast = |stage: usize, pose: &Se3| -> Result<SourceCloud, IcpError> {
        let source = raycaster.cast(pose, &camera.intrinsics, &pixels)?;
        if source.len() < options.min_points {
            return Err(IcpError::TooFewSourcePoints { stage, found: source.len(), needed: options.min_points });
        }
        Ok(source)
    };

    let mut pose = *cam_from_obj;
    let mut iterations = 0;
    let mut converged = false;
    for (stage, &max_distance_m) in options.stage_distances_m.iter().enumerate() {
        let source = cast(stage, &pose)?;
        converged = false;
        for _ in 0..options.max_iterations {
            let pairs = correspondences(&source, target, &pose, max_distance_m);
            let pairs = trimmed(pairs, options.trim_fraction);
            if pairs.len() < options.min_points {
                let (found, needed) = (pairs.len(), options.min_points);
                return Err(IcpError::TooFewCorrespondences { stage, max_distance_m, found, needed });
            }
            let dof = if stage < options.translation_only_stages { Dof::Translation } else { options.dof };
            let step = gauss_newton_step(&pairs, dof, options.min_kernel_width_m).ok_or(IcpError::DegenerateSystem { stage })?;
            pose = pose.left_perturb(&step);
            iterations += 1;
            let (rho, phi) = (step.fixed_rows::<3>(0).norm(), step.fixed_rows::<3>(3).norm());
            if rho < options.translation_tolerance_m && phi < options.rotation_tolerance_rad {
                converged = true;
                break;
            }
        }
    }

    let last_stage = options.stage_distances_m.len() - 1;
    let final_distance_m = options.stage_distances_m[last_stage];
    let source = cast(last_stage, &pose)?;
    let inliers = correspondences(&source, target, &pose, final_distance_m);
    if inliers.is_empty() {
        let needed = options.min_points;
        return Err(IcpError::TooFewCorrespondences { stage: last_stage, max_distance_m: final_distance_m, found: 0, needed });
    }
    let rmse_m = (inliers.iter().map(|pair| pair.residual.powi(2)).sum::<f64>() / inliers.len() as f64).sqrt();
    Ok(Registration {
        cam_from_obj: pose,
        inlier_fraction: inliers.len() as f64 / source.len() as f64,
        rmse_m,
        iterations,
        converged,
        source_points: source.len(),
        target_points: target.len(),
    })
}

/// A source point (camera frame, at the current pose) and its target plane.
struct Pair {
    p_cam: Vector3<f64>,
    normal: Vector3<f64>,
    distance: f64,
    /// `normal · (p − q)`, metres.
    residual: f64,
}

fn correspondences(source: &SourceCloud, target: &TargetCloud, cam_from_obj: &Se3, max_distance_m: f64) -> Vec<Pair> {
    source
        .points_obj
        .par_iter()
        .filter_map(|p_obj| {
            let p_cam = cam_from_obj.transform(p_obj);
            let (j, distance) = target.nearest(&p_cam);
            (distance <= max_distance_m).then(|| {
                let normal = target.normals_cam[j];
                Pair { p_cam, normal, distance, residual: normal.dot(&(p_cam - target.points_cam[j])) }
            })
        })
        .collect()
}

/// The closest `fraction` of the pairs.
fn trimmed(mut pairs: Vec<Pair>, fraction: f64) -> Vec<Pair> {
    let keep = ((pairs.len() as f64 * fraction).ceil() as usize).min(pairs.len());
    if keep > 0 && keep < pairs.len() {
        pairs.select_nth_unstable_by(keep - 1, |a, b| a.distance.total_cmp(&b.distance));
        pairs.truncate(keep);
    }
    pairs
}

/// The Gauss-Newton step τ for the Tukey-weighted point-to-plane residuals;
/// `None` when the system has no finite solution.
fn gauss_newton_step(pairs: &[Pair], dof: Dof, min_kernel_width_m: f64) -> Option<Vector6> {
    let mut abs_residuals: Vec<f64> = pairs.iter().map(|pair| pair.residual.abs()).collect();
    let middle = abs_residuals.len() / 2;
    let (_, median, _) = abs_residuals.select_nth_unstable_by(middle, f64::total_cmp);
    let kernel_width = (TUKEY_C * MAD_TO_SIGMA * *median).max(min_kernel_width_m);

    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    for pair in pairs {
        let u = pair.residual / kernel_width;
        if u.abs() >= 1.0 {
            continue;
        }
        let weight = (1.0 - u * u).powi(2);
        let jacobian = pair.normal.transpose() * point_wrt_left_twist(&pair.p_cam);
        h += weight * jacobian.transpose() * jacobian;
        g += weight * jacobian.transpose() * pair.residual;
    }
    // A little damping keeps directions the surface does not constrain
    // (sliding along a plane, spinning a cylinder) at a zero step instead of
    // making the system singular.
    let damping = 1e-9 * h.trace().max(f64::MIN_POSITIVE);
    let step = match dof {
        Dof::Full => (h + Matrix6::identity() * damping).cholesky()?.solve(&-g),
        Dof::Translation => {
            let h_rho: Matrix3<f64> = h.fixed_view::<3, 3>(0, 0).into_owned();
            let rho = (h_rho + Matrix3::identity() * damping).cholesky()?.solve(&-g.fixed_rows::<3>(0).into_owned());
            Vector6::new(rho.x, rho.y, rho.z, 0.0, 0.0, 0.0)
        }
    };
    step.iter().all(|v| v.is_finite()).then_some(step)
}
