//! The pose error functions of bop_toolkit's `pose_error.py`, on estimates
//! `cam_from_obj: Se3` (p_cam = R·p + t), ground truths [`GtPose`] and
//! model points in metres.
//!
//! Every distance here is in metres and every angle in degrees; the
//! normalisation by the diameter or the image width that BOP applies before
//! thresholding is done by the caller ([`crate::evaluate`]).

use bop::GtInstance;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use lie::{Intrinsics, Se3, Vector3};
use nalgebra::Matrix3;

use crate::error::{EvalError, Result};

/// A ground-truth pose as bop_toolkit scores against it: the rotation
/// matrix as the annotation file holds it, not projected onto SO(3)
/// (p_cam = R·p + t, metres). Annotations are up to 9.4e-3 from
/// orthonormal (LM-O), enough to move an MSPD by 0.01 px across a
/// threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtPose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl GtPose {
    pub fn of(instance: &GtInstance) -> Self {
        Self {
            rotation: instance.cam_r_m2c_as_written,
            translation: instance.cam_from_obj.translation,
        }
    }

    pub fn transform(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// `self · sym` (bop_toolkit's `R_gt·R_sym`, `R_gt·t_sym + t_gt`).
    fn then(&self, sym: &Se3) -> Self {
        Self {
            rotation: self.rotation * sym.rotation.matrix(),
            translation: self.rotation * sym.translation + self.translation,
        }
    }
}

impl From<Se3> for GtPose {
    fn from(pose: Se3) -> Self {
        Self {
            rotation: *pose.rotation.matrix(),
            translation: pose.translation,
        }
    }
}

/// The vertices of an evaluation model (`models_eval/`, metres, object
/// frame) with the kd-tree that ADI (ADD-S) searches.
pub struct ModelPoints {
    points_m: Vec<Vector3<f64>>,
    tree: ImmutableKdTree<f64, 3>,
}

impl std::fmt::Debug for ModelPoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelPoints")
            .field("points", &self.points_m.len())
            .finish_non_exhaustive()
    }
}

impl ModelPoints {
    /// `obj_id` names the model in errors; there must be at least one point.
    pub fn new(obj_id: u32, points_m: &[[f32; 3]]) -> Result<Self> {
        if points_m.is_empty() {
            return Err(EvalError::EmptyModel { obj_id });
        }
        let coords: Vec<[f64; 3]> = points_m.iter().map(|p| p.map(f64::from)).collect();
        let tree = ImmutableKdTree::new_from_slice(&coords)
            .map_err(|source| EvalError::NeighbourTree { obj_id, source })?;
        Ok(Self {
            points_m: coords.into_iter().map(Vector3::from).collect(),
            tree,
        })
    }

    pub fn points_m(&self) -> &[Vector3<f64>] {
        &self.points_m
    }

    /// ADD: mean distance between corresponding model points in the two
    /// poses, metres (Hinterstoisser et al., ACCV'12).
    pub fn add(&self, est: &Se3, gt: &GtPose) -> f64 {
        let sum: f64 = self
            .points_m
            .iter()
            .map(|p| (est.transform(p) - gt.transform(p)).norm())
            .sum();
        sum / self.points_m.len() as f64
    }

    /// ADI (ADD-S): mean over the points in the ground-truth pose of the
    /// distance to the nearest point in the estimated pose, metres.
    pub fn adi(&self, est: &Se3, gt: &GtPose) -> f64 {
        // Distances are invariant under the estimate's rigid motion:
        // measuring in the estimate's object frame lets one tree of the
        // model serve every estimate.
        let est_inverse = est.inverse();
        let queries: Vec<[f64; 3]> = self
            .points_m
            .iter()
            .map(|p| est_inverse.transform(&gt.transform(p)).into())
            .collect();
        let nearest = self
            .tree
            .query_batch(&queries)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let sum: f64 = nearest.iter().map(|n| n.distance.sqrt()).sum();
        sum / self.points_m.len() as f64
    }

    /// MSSD: the smallest, over the symmetries `S` (which must include the
    /// identity), of the largest distance between a point in the estimated
    /// pose and the same point in the ground-truth pose `gt·S`, metres.
    pub fn mssd(&self, est: &Se3, gt: &GtPose, symmetries: &[Se3]) -> f64 {
        let est_points: Vec<Vector3<f64>> =
            self.points_m.iter().map(|p| est.transform(p)).collect();
        symmetries
            .iter()
            .map(|sym| {
                let gt_sym = gt.then(sym);
                self.points_m
                    .iter()
                    .zip(&est_points)
                    .map(|(p, e)| (e - gt_sym.transform(p)).norm())
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// MSPD: as [`ModelPoints::mssd`] with the distance between the points'
    /// projections, pixels (not yet scaled by 640 / image width).
    pub fn mspd(&self, est: &Se3, gt: &GtPose, intrinsics: &Intrinsics, symmetries: &[Se3]) -> f64 {
        let est_px: Vec<[f64; 2]> = self.points_m.iter().map(|p| intrinsics.project(&est.transform(p))).collect();
        symmetries
            .iter()
            .map(|sym| {
                let gt_sym = gt.then(sym);
                self.points_m
                    .iter()
                    .zip(&est_px)
                    .map(|(p, e)| {
                        let g = intrinsics.project(&gt_sym.transform(p));
                        (e[0] - g[0]).hypot(e[1] - g[1])
                    })
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Rotation error, degrees in [0, 180]: bop_toolkit's
/// `acos((tr(R_est·R_gt⁻¹) − 1)/2)` of the matrices as given (a ground
/// truth's is not orthonormal, so its inverse is not its transpose).
pub fn rotation_error_deg(est: &Matrix3<f64>, gt: &Matrix3<f64>) -> f64 {
    let gt_inverse = gt.try_inverse().unwrap_or_else(|| gt.transpose());
    let cos = (0.5 * ((est * gt_inverse).trace() - 1.0)).clamp(-1.0, 1.0);
    cos.acos().to_degrees()
}

/// Translation error: `|t_est − t_gt|`, in the translations' unit (metres).
pub fn translation_error_m(est: &Vector3<f64>, gt: &Vector3<f64>) -> f64 {
    (est - gt).norm()
}

/// bop_toolkit's `overlapping_sphere_projections`: whether the images of
/// two spheres of `radius` centred at `centre_a` and `centre_b` (camera
/// frame) overlap, approximately. VSD is 1 (all wrong) where they do not.
pub fn sphere_projections_overlap(
    radius: f64,
    centre_a: &Vector3<f64>,
    centre_b: &Vector3<f64>,
) -> bool {
    if centre_a.z == 0.0 || centre_b.z == 0.0 {
        return false;
    }
    let proj_a = centre_a.xy() / centre_a.z;
    let proj_b = centre_b.xy() / centre_b.z;
    (proj_a - proj_b).norm() < radius * (1.0 / centre_a.z + 1.0 / centre_b.z)
}
