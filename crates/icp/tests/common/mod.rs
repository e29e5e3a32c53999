//! Shared by the integration tests: LM-O models as meshes (for the synthetic
//! depth) and as Gaussian models (for GS-ICP), poses and their perturbation.

#![allow(dead_code)] // each test binary uses a different part

use std::path::{Path, PathBuf};

use lie::{Camera, Se3, So3, Vector3, Vector6};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use splat::{GaussianModel, InitOptions};

/// The LM-O copy of the test data folder; `None` (the test skips) where it
/// is missing.
#[track_caller]
pub fn lmo_root() -> Option<PathBuf> {
    testdata::require("lmo")
}

/// An opaque Gaussian model of a mesh: `n` surface samples as thin discs in
/// the tangent plane (what 3DGS reconstruction converges to on a surface).
pub fn gaussians_from_mesh(mesh: &bop::Mesh, n: usize, seed: u64) -> GaussianModel {
    let colors: Option<Vec<[f32; 3]>> = mesh.colors.as_ref().map(|_| (0..mesh.vertices_m.len()).map(|i| mesh.color_f32(i).unwrap()).collect());
    let samples = splat::sample_mesh_surface(&mesh.vertices_m, &mesh.triangles, colors.as_deref(), n, seed).unwrap();
    GaussianModel::from_points(&samples.positions, samples.colors.as_deref(), Some(&samples.normals), &opaque_init()).unwrap()
}

/// Init options for opaque Gaussians of SH degree 0.
pub fn opaque_init() -> InitOptions {
    InitOptions { opacity_logit: (0.95f32 / 0.05).ln(), sh_degree: 0, ..InitOptions::default() }
}

/// An LM-O object: its mesh drawn by `synth` and its Gaussian model.
pub struct LmoObject {
    pub obj_id: u32,
    pub mesh: synth::Model,
    pub gaussians: GaussianModel,
}

/// `None` as [`lmo_root`].
#[track_caller]
pub fn lmo_object(obj_id: u32, gaussians: usize) -> Option<LmoObject> {
    let dataset = bop::Dataset::open(lmo_root()?).unwrap();
    let mesh = dataset.model(obj_id).unwrap();
    let drawable = synth::Model::from_mesh(&mesh, Path::new("lmo")).unwrap();
    Some(LmoObject { obj_id, mesh: drawable, gaussians: gaussians_from_mesh(&mesh, gaussians, u64::from(obj_id)) })
}

/// A uniformly random rotation.
pub fn random_rotation(rng: &mut ChaCha8Rng) -> So3 {
    loop {
        let q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let norm2: f64 = q.iter().map(|v| v * v).sum();
        // Inside the unit ball, away from 0: uniform directions in 4D.
        if (0.01..1.0).contains(&norm2) {
            return So3::from_quaternion(q[0], q[1], q[2], q[3]).unwrap();
        }
    }
}

/// A pose that puts the object's origin at `distance_m` along the ray
/// through a random pixel within `spread_px` of the image centre.
pub fn random_pose(rng: &mut ChaCha8Rng, camera: &Camera, distance_m: [f64; 2], spread_px: f64) -> Se3 {
    let (cx, cy) = (f64::from(camera.width) / 2.0, f64::from(camera.height) / 2.0);
    let u = cx + rng.random_range(-spread_px..spread_px);
    let v = cy + rng.random_range(-spread_px..spread_px);
    let ray = camera.intrinsics.unproject(u, v, 1.0).normalize();
    Se3::new(random_rotation(rng), ray * rng.random_range(distance_m[0]..distance_m[1]))
}

/// The initial error: `along_m` along the viewing ray of the object
/// centre (either way), `lateral_m` across it, and `angle_rad` about a random
/// axis through the object's origin.
pub fn perturb(rng: &mut ChaCha8Rng, gt: &Se3, along_m: f64, lateral_m: f64, angle_rad: f64) -> Se3 {
    let ray = gt.translation.normalize();
    let mut random_unit = || loop {
        let v = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if let Some(v) = v.try_normalize(1e-3).filter(|_| v.norm() <= 1.0) {
            break v;
        }
    };
    let axis = random_unit();
    let across = ray.cross(&random_unit()).normalize();
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let shift = ray * (sign * along_m) + across * lateral_m;
    let rotated = gt.right_perturb(&Vector6::new(0.0, 0.0, 0.0, axis.x * angle_rad, axis.y * angle_rad, axis.z * angle_rad));
    Se3::new(rotated.rotation, rotated.translation + shift)
}

/// Translation error (metres) and rotation error (degrees) of `estimate`.
pub fn pose_errors(estimate: &Se3, gt: &Se3) -> (f64, f64) {
    ((estimate.translation - gt.translation).norm(), estimate.rotation.angle_to(&gt.rotation).to_degrees())
}

pub fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}
