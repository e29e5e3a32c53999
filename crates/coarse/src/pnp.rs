//! PnP inside RANSAC: SQPnP on minimal samples, inlier counting by
//! reprojection error, then Levenberg-Marquardt on SE(3) over the inliers.

use lie::{Intrinsics, Se3, So3, Vector6};
use nalgebra::{Matrix2x3, Matrix3, Matrix6, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::correspondences::Correspondence;
use crate::error::{CoarseError, Result};

/// RANSAC and refinement settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RansacOptions {
    /// Points per hypothesis; SQPnP needs at least 4.
    pub sample_size: usize,
    /// A correspondence is an inlier when its reprojection error is below this, pixels.
    pub inlier_threshold_px: f64,
    /// Stop once the chance of having missed an all-inlier sample is below `1 − confidence`.
    pub confidence: f64,
    pub max_iterations: usize,
    /// Fewer inliers than this is a failure.
    pub min_inliers: usize,
    pub seed: u64,
    /// Levenberg-Marquardt iterations of the final refinement.
    pub refine_iterations: usize,
    /// How many distinct hypotheses to return (the best one included).
    pub num_hypotheses: usize,
    /// Two hypotheses are the same when both their rotations differ by less
    /// than this, degrees, and their translations by less than `distinct_translation_m`.
    pub distinct_rotation_deg: f64,
    pub distinct_translation_m: f64,
}

impl Default for RansacOptions {
    /// The inlier threshold is 8 px: a Pose-Unet crop pixel covers 2–5 frame
    /// pixels on LM-O, and the net's NOCS (L1 ≈ 0.05 on held-out real frames)
    /// scatter by more than one of them; on the held-out LM-O frames 3 px
    /// gives a median rotation error of 13.2°, 5 px 12.6°, 8 px 12.7° with
    /// the most targets under 15° (58 %) and ADD(-S) 26 % (23 % at 5 px).
    fn default() -> Self {
        Self {
            sample_size: 4,
            inlier_threshold_px: 8.0,
            confidence: 0.999,
            max_iterations: 1000,
            min_inliers: 6,
            seed: 0,
            refine_iterations: 15,
            num_hypotheses: 1,
            distinct_rotation_deg: 10.0,
            distinct_translation_m: 0.02,
        }
    }
}

impl RansacOptions {
    fn check(&self) -> Result<()> {
        let bad = |field, reason: &str| Err(CoarseError::InvalidOption { field, reason: reason.into() });
        if self.sample_size < 4 {
            return bad("sample_size", "SQPnP needs at least 4 points");
        }
        if self.inlier_threshold_px.is_nan() || self.inlier_threshold_px <= 0.0 {
            return bad("inlier_threshold_px", "must be positive");
        }
        if !(0.0..1.0).contains(&self.confidence) || self.confidence == 0.0 {
            return bad("confidence", "must be in (0, 1)");
        }
        if self.max_iterations == 0 || self.num_hypotheses == 0 {
            return bad("max_iterations/num_hypotheses", "must be at least 1");
        }
        Ok(())
    }
}

/// One pose and how well it explains the correspondences.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseHypothesis {
    /// `p_cam = R·p_obj + t`, metres.
    pub cam_from_obj: Se3,
    pub inlier_count: usize,
    /// Inliers over all correspondences.
    pub inlier_ratio: f64,
    /// Root mean square reprojection error over the inliers, pixels.
    pub reprojection_rms_px: f64,
}

/// The result of [`solve_pnp_ransac`]: the best hypothesis first.
#[derive(Clone, Debug, PartialEq)]
pub struct RansacResult {
    /// Best first, then distinct runners-up (at most `num_hypotheses` in all).
    pub hypotheses: Vec<PoseHypothesis>,
    pub iterations: usize,
}

/// Pose from 2D-3D correspondences (pixels of a camera with `intrinsics`).
pub fn solve_pnp_ransac(correspondences: &[Correspondence], intrinsics: &Intrinsics, options: &RansacOptions) -> Result<RansacResult> {
    options.check()?;
    let required = options.sample_size.max(options.min_inliers);
    if correspondences.len() < required {
        return Err(CoarseError::TooFewCorrespondences { found: correspondences.len(), required });
    }
    let problem = Problem::new(correspondences, intrinsics);
    let threshold_sq = (options.inlier_threshold_px / problem.focal).powi(2);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut solver = sqpnp::Solver::<sqpnp::DefaultParameters>::new();
    let mut kept: Vec<(Se3, usize)> = Vec::new();
    let mut needed = options.max_iterations;
    let mut iterations = 0;
    while iterations < needed.min(options.max_iterations) {
        iterations += 1;
        let sample = rand::seq::index::sample(&mut rng, correspondences.len(), options.sample_size);
        let Some(pose) = problem.minimal_solve(&mut solver, sample.iter()) else { continue };
        let inliers = problem.count_inliers(&pose, threshold_sq);
        if inliers < options.sample_size {
            continue;
        }
        keep_distinct(&mut kept, pose, inliers, options);
        let best_ratio = kept[0].1 as f64 / correspondences.len() as f64;
        needed = adaptive_iterations(best_ratio, options.sample_size, options.confidence);
    }
    let best = kept.first().map_or(0, |k| k.1);
    if best < options.min_inliers {
        return Err(CoarseError::RansacFailed { best, required: options.min_inliers, iterations });
    }
    let hypotheses = kept.iter().map(|(pose, _)| problem.refine(pose, threshold_sq, options.refine_iterations)).collect::<Vec<_>>();
    let mut hypotheses: Vec<PoseHypothesis> = hypotheses.into_iter().filter(|h| h.inlier_count >= options.min_inliers).collect();
    hypotheses.sort_by(|a, b| b.inlier_count.cmp(&a.inlier_count).then(a.reprojection_rms_px.total_cmp(&b.reprojection_rms_px)));
    if hypotheses.is_empty() {
        return Err(CoarseError::RansacFailed { best, required: options.min_inliers, iterations });
    }
    Ok(RansacResult { hypotheses, iterations })
}

/// Iterations after which an all-inlier sample has been drawn with
/// probability `confidence`, for inlier ratio `w`: log(1−p) / log(1−wˢ).
fn adaptive_iterations(w: f64, sample_size: usize, confidence: f64) -> usize {
    let all_inliers = w.powi(sample_size as i32);
    if all_inliers >= 1.0 {
        return 1;
    }
    if all_inliers <= f64::EPSILON {
        return usize::MAX;
    }
    ((1.0 - confidence).ln() / (1.0 - all_inliers).ln()).ceil() as usize
}

/// Keeps the `num_hypotheses` best mutually distinct poses, best first.
fn keep_distinct(kept: &mut Vec<(Se3, usize)>, pose: Se3, inliers: usize, options: &RansacOptions) {
    let same = |a: &Se3| {
        a.rotation.angle_to(&pose.rotation).to_degrees() < options.distinct_rotation_deg
            && (a.translation - pose.translation).norm() < options.distinct_translation_m
    };
    if let Some(i) = kept.iter().position(|(p, _)| same(p)) {
        if kept[i].1 >= inliers {
            return;
        }
        kept.remove(i);
    }
    let at = kept.partition_point(|(_, n)| *n >= inliers);
    kept.insert(at, (pose, inliers));
    kept.truncate(options.num_hypotheses);
}

/// Correspondences in normalised image coordinates (x = (u − cx)/fx), so that
/// one code path serves SQPnP (which wants them) and the error measure.
struct Problem {
    points_obj: Vec<Vector3<f64>>,
    normalised: Vec<[f64; 2]>,
    /// Focal lengths, to express errors in pixels.
    fx: f64,
    fy: f64,
    /// Geometric mean focal length: converts the pixel threshold.
    focal: f64,
}

impl Problem {
    fn new(correspondences: &[Correspondence], k: &Intrinsics) -> Self {
        Self {
            points_obj: correspondences.iter().map(|c| c.p_obj_m).collect(),
            normalised: correspondences.iter().map(|c| [(c.pixel[0] - k.cx) / k.fx, (c.pixel[1] - k.cy) / k.fy]).collect(),
            fx: k.fx,
            fy: k.fy,
            focal: (k.fx * k.fy).sqrt(),
        }
    }

    /// SQPnP on the sampled correspondences.
    fn minimal_solve(&self, solver: &mut sqpnp::Solver, sample: impl Iterator<Item = usize>) -> Option<Se3> {
        let (points_3d, points_2d): (Vec<glam::Vec3>, Vec<glam::Vec2>) = sample.map(|i| (glam_vec3(&self.points_obj[i]), glam_vec2(self.normalised[i]))).unzip();
        if !solver.solve(&points_3d, &points_2d, None) {
            return None;
        }
        let solution = solver.best_solution()?;
        se3_from_glam(solution.rotation_matrix(), solution.translation())
    }

    /// Squared reprojection error in normalised coordinates; infinite behind the camera.
    fn error_sq(&self, pose: &Se3, i: usize) -> f64 {
        let p = pose.transform(&self.points_obj[i]);
        if p.z <= 0.0 {
            return f64::INFINITY;
        }
        let [x, y] = self.normalised[i];
        // Weight the axes so the error is isotropic in pixels.
        let ex = (p.x / p.z - x) * self.fx / self.focal;
        let ey = (p.y / p.z - y) * self.fy / self.focal;
        ex * ex + ey * ey
    }

    fn count_inliers(&self, pose: &Se3, threshold_sq: f64) -> usize {
        (0..self.points_obj.len()).filter(|&i| self.error_sq(pose, i) < threshold_sq).count()
    }

    /// Levenberg-Marquardt on the left twist over the inliers of `pose`,
    /// re-selecting the inliers once halfway so that points the RANSAC pose
    /// barely missed can join.
    fn refine(&self, pose: &Se3, threshold_sq: f64, iterations: usize) -> PoseHypothesis {
        let inliers_of = |pose: &Se3| (0..self.points_obj.len()).filter(|&i| self.error_sq(pose, i) < threshold_sq).collect::<Vec<_>>();
        let mut pose = *pose;
        let mut inliers = inliers_of(&pose);
        let mut lambda = 1e-3;
        for iteration in 0..iterations {
            if iteration == iterations / 2 {
                let wider = inliers_of(&pose);
                if wider.len() >= inliers.len() {
                    inliers = wider;
                }
            }
            let cost = self.cost(&pose, &inliers);
            let (jtj, jtr) = self.normal_equations(&pose, &inliers);
            let damped = jtj + Matrix6::from_diagonal(&jtj.diagonal()) * lambda;
            let Some(step) = damped.cholesky().map(|c| -c.solve(&jtr)) else { break };
            let candidate = pose.left_perturb(&step);
            if self.cost(&candidate, &inliers) < cost {
                pose = candidate;
                lambda = (lambda * 0.3).max(1e-9);
                if step.norm() < 1e-12 {
                    break;
                }
            } else {
                lambda *= 10.0;
            }
        }
        let final_inliers = inliers_of(&pose);
        let sum_sq: f64 = final_inliers.iter().map(|&i| self.error_sq(&pose, i)).sum();
        PoseHypothesis {
            cam_from_obj: pose,
            inlier_count: final_inliers.len(),
            inlier_ratio: final_inliers.len() as f64 / self.points_obj.len() as f64,
            reprojection_rms_px: if final_inliers.is_empty() { f64::INFINITY } else { (sum_sq / final_inliers.len() as f64).sqrt() * self.focal },
        }
    }

    fn cost(&self, pose: &Se3, inliers: &[usize]) -> f64 {
        inliers.iter().map(|&i| self.error_sq(pose, i)).sum()
    }

    /// JᵀJ and Jᵀr of the pixel-weighted normalised residuals with respect to
    /// a left twist at 0.
    fn normal_equations(&self, pose: &Se3, inliers: &[usize]) -> (Matrix6<f64>, Vector6) {
        let (wx, wy) = (self.fx / self.focal, self.fy / self.focal);
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        for &i in inliers {
            let p = pose.transform(&self.points_obj[i]);
            if p.z <= 0.0 {
                continue;
            }
            let [x, y] = self.normalised[i];
            let r = nalgebra::Vector2::new((p.x / p.z - x) * wx, (p.y / p.z - y) * wy);
            let iz = 1.0 / p.z;
            let d_proj = Matrix2x3::new(wx * iz, 0.0, -wx * p.x * iz * iz, 0.0, wy * iz, -wy * p.y * iz * iz);
            let j = d_proj * lie::point_wrt_left_twist(&p);
            jtj += j.transpose() * j;
            jtr += j.transpose() * r;
        }
        (jtj, jtr)
    }
}

// The one place where glam (sqpnp's types) meets nalgebra (the project's).
fn glam_vec3(p: &Vector3<f64>) -> glam::Vec3 {
    glam::Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

fn glam_vec2(p: [f64; 2]) -> glam::Vec2 {
    glam::Vec2::new(p[0] as f32, p[1] as f32)
}

/// sqpnp's f32 rotation is orthonormal only to f32 precision: accept it with a
/// loose tolerance (the constructor projects it onto SO(3)).
fn se3_from_glam(r: glam::Mat3, t: glam::Vec3) -> Option<Se3> {
    let cols = r.to_cols_array();
    let m = Matrix3::from_column_slice(&cols.map(f64::from));
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let rotation = So3::from_matrix_with_tolerance(&m, 1e-4).ok()?;
    Some(Se3::new(rotation, Vector3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z))))
}
