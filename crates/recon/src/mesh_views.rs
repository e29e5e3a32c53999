//! Training views of a BOP mesh drawn by the synth rasterizer, and the
//! initial model from its surface.

use std::path::Path;

use lie::{Camera, Intrinsics, Matrix3, Se3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use splat::{GaussianModel, InitOptions};

use crate::error::{ReconError, Result};
use crate::view::View;

/// How the views of a mesh are taken.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshViewOptions {
    /// Viewpoints on a Fibonacci sphere around the object's centre.
    pub views: usize,
    /// Camera distance from the centre, metres (LM-O objects sit at ~0.6–1.2 m).
    pub distance_m: f64,
    pub sampling: ViewSampling,
    /// The object's bounding sphere spans this fraction of the crop width.
    pub fill: f64,
    /// `synth::Light::random` variation per view (0: the default light).
    pub light_variation: f32,
    /// Include the exact rendered depth.
    pub with_depth: bool,
    pub seed: u64,
}

impl Default for MeshViewOptions {
    fn default() -> Self {
        Self {
            views: 100,
            distance_m: 0.9,
            sampling: ViewSampling::Crop(128),
            fill: 0.9,
            light_variation: 0.3,
            with_depth: true,
            seed: 0,
        }
    }
}

/// How finely the views sample the object. It matters beyond detail: the
/// renderer's 0.3 px² low-pass is fixed in pixels, so a model's edges are
/// tuned to the pixel it was trained at. Rendered on finer pixels its
/// silhouette shrinks, on coarser ones it grows: the LM-O models trained at
/// 96 px crops covered 3.6 % less than the mesh for the driller (trained at
/// 0.30 px/mm, seen at 0.59 px/mm in the frames) and 1.4 % more for the ape
/// (0.72 → 0.64 px/mm), in the order of that ratio for all eight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ViewSampling {
    /// Square crops of this many pixels, whatever the object's size.
    Crop(u32),
    /// The sampling of a camera with this focal length over distance
    /// (pixels per metre at the object, as [`crate::frame_sampling`]
    /// measures in real frames); the crop is as large as `fill` needs.
    PixelsPerMetre(f64),
}

impl ViewSampling {
    /// The crop size and focal length (pixels) for a bounding sphere of
    /// `radius_m` seen from `options.distance_m`.
    fn camera(&self, radius_m: f64, options: &MeshViewOptions) -> Result<(u32, f64)> {
        let diameter = 2.0 * radius_m.max(1e-6);
        match *self {
            Self::Crop(crop) => Ok((crop, options.fill * f64::from(crop) * options.distance_m / diameter)),
            Self::PixelsPerMetre(s) if s.is_finite() && s > 0.0 => {
                let crop = (s * diameter / options.fill).ceil().max(8.0);
                if crop > 4096.0 {
                    return Err(bad_sampling(format!("{s} px/m gives a {crop} px crop (at most 4096)")));
                }
                Ok((crop as u32, s * options.distance_m))
            }
            Self::PixelsPerMetre(s) => Err(bad_sampling(format!("must be finite and > 0, got {s} px/m"))),
        }
    }
}

fn bad_sampling(problem: String) -> ReconError {
    ReconError::InvalidOption { field: "sampling", problem }
}

/// `n` unit directions spread evenly over the sphere (Fibonacci lattice).
pub fn fibonacci_sphere(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5.0f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// The pose of a camera at `centre + distance·direction` looking at `centre`
/// (OpenCV axes: z forward, y down).
pub fn look_at(centre: &Vector3<f64>, direction: &Vector3<f64>, distance: f64) -> Result<Se3> {
    let forward = -direction.normalize();
    // Any up that is not parallel to the view axis.
    let up = if forward.z.abs() < 0.9 { Vector3::z() } else { Vector3::y() };
    let right = forward.cross(&up).normalize();
    let down = forward.cross(&right);
    let r = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
    let eye = centre + direction.normalize() * distance;
    Ok(Se3::from_rt(&r, &(-(r * eye)))?)
}

/// Views of `mesh` (a BOP model in metres) from a Fibonacci sphere, with
/// exact masks and (optionally) depth; colours are the synth shading in sRGB.
pub fn mesh_views(mesh: &bop::Mesh, source: &Path, options: &MeshViewOptions) -> Result<Vec<View>> {
    let model = synth::Model::from_mesh(mesh, source)?;
    let (centre, radius) = model.bounding_sphere();
    let (crop, focal) = options.sampling.camera(radius, options)?;
    let c = 0.5 * f64::from(crop) - 0.5;
    let camera = Camera::new(Intrinsics::new(focal, focal, c, c)?, crop, crop);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    fibonacci_sphere(options.views)
        .iter()
        .map(|direction| {
            let cam_from_obj = look_at(&centre, direction, options.distance_m)?;
            let gbuffer = synth::rasterize(&camera, &[synth::Instance { model: &model, cam_from_obj }]);
            let light = synth::Light::random(&mut rng, options.light_variation);
            let background = vec![[0.0; 3]; gbuffer.depth_m.len()];
            let linear = synth::shade(&camera, &gbuffer, &light, &background);
            let mask: Vec<bool> = gbuffer.instance.iter().map(|i| i.is_some()).collect();
            let depth = options.with_depth.then(|| gbuffer.depth_m.iter().zip(&mask).map(|(&d, &m)| if m { d } else { 0.0 }).collect());
            Ok(View { camera, cam_from_obj, rgb: linear.iter().map(|c| c.map(synth::color::linear_to_srgb)).collect(), mask, depth, frame: None })
        })
        .collect()
}

/// `n` Gaussians on the mesh surface: discs in the tangent plane, coloured
/// by the vertex colours where the mesh has them, SH up to `sh_degree`.
pub fn init_from_mesh(mesh: &bop::Mesh, n: usize, sh_degree: u32, seed: u64) -> Result<GaussianModel> {
    let colors: Option<Vec<[f32; 3]>> = mesh.colors.as_ref().map(|c| (0..c.len()).filter_map(|i| mesh.color_f32(i)).collect());
    let samples = splat::sample_mesh_surface(&mesh.vertices_m, &mesh.triangles, colors.as_deref(), n, seed)?;
    let options = InitOptions { sh_degree, ..Default::default() };
    Ok(GaussianModel::from_points(&samples.positions, samples.colors.as_deref(), Some(&samples.normals), &options)?)
}

/// `n` grey isotropic Gaussians uniform in the box `[min, max]` (metres).
pub fn init_in_box(min: [f32; 3], max: [f32; 3], n: usize, sh_degree: u32, seed: u64) -> Result<GaussianModel> {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points: Vec<[f32; 3]> =
        (0..n).map(|_| std::array::from_fn(|a| min[a] + (max[a] - min[a]) * rng.random::<f32>())).collect();
    let options = InitOptions { sh_degree, ..Default::default() };
    Ok(GaussianModel::from_points(&points, None, None, &options)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_puts_the_centre_on_the_optical_axis_at_the_distance() {
        let centre = Vector3::new(0.01, -0.02, 0.03);
        for d in fibonacci_sphere(7) {
            let pose = look_at(&centre, &d, 0.9).expect("pose");
            let p = pose.transform(&centre);
            assert!(p.x.abs() < 1e-9 && p.y.abs() < 1e-9 && (p.z - 0.9).abs() < 1e-9, "{p:?}");
        }
    }

    #[test]
    fn a_sampling_in_pixels_per_metre_sizes_the_crop_to_the_object() {
        let options = MeshViewOptions { fill: 0.8, distance_m: 0.5, ..Default::default() };
        // A 0.1 m sphere at 600 px/m spans 60 px: a 75 px crop at fill 0.8.
        let (crop, focal) = ViewSampling::PixelsPerMetre(600.0).camera(0.05, &options).expect("camera");
        assert_eq!((crop, focal), (75, 300.0));
        // The same sphere in a fixed 96 px crop: 0.8 × 96 px across.
        let (crop, focal) = ViewSampling::Crop(96).camera(0.05, &options).expect("camera");
        assert!(crop == 96 && (focal * 0.1 / 0.5 - 0.8 * 96.0).abs() < 1e-9, "{focal}");
        for bad in [0.0, -1.0, f64::NAN, 1e9] {
            assert!(ViewSampling::PixelsPerMetre(bad).camera(0.05, &options).is_err(), "{bad}");
        }
    }

    #[test]
    fn fibonacci_directions_are_unit_and_balanced() {
        let dirs = fibonacci_sphere(200);
        assert!(dirs.iter().all(|d| (d.norm() - 1.0).abs() < 1e-12));
        let mean = dirs.iter().fold(Vector3::zeros(), |a, d| a + d) / 200.0;
        assert!(mean.norm() < 0.02, "{mean:?}");
    }
}
