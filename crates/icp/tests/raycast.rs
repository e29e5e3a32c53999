//! The ray caster against hand-made Gaussians and against the expected depth
//! of the reference renderer (`depth / alpha`, what the GPU renders too).

mod common;

use common::{lmo_object, median, random_pose};
use icp::{mask_pixels, GaussianRaycaster, HitRule};
use lie::{Camera, Intrinsics, Se3, So3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use splat::reference::render;
use splat::{GaussianModel, RenderSettings};

fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// Gaussians on the optical axis of an identity camera: `(z, sigma, opacity)`.
fn on_axis(gaussians: &[(f32, f32, f32)]) -> GaussianModel {
    let n = gaussians.len();
    GaussianModel::new(
        gaussians.iter().map(|&(z, _, _)| [0.0, 0.0, z]).collect(),
        gaussians.iter().map(|&(_, s, _)| [s.ln(); 3]).collect(),
        vec![[1.0, 0.0, 0.0, 0.0]; n],
        gaussians.iter().map(|&(_, _, o)| logit(o)).collect(),
        0,
        vec![[0.0; 3]; n],
    )
    .unwrap()
}

fn small_camera() -> Camera {
    Camera::new(Intrinsics::new(100.0, 100.0, 10.0, 10.0).unwrap(), 21, 21)
}

fn cast_one(model: &GaussianModel, rule: HitRule, pixel: [u32; 2]) -> Option<Vector3<f64>> {
    let raycaster = GaussianRaycaster::new(model, rule).unwrap();
    let cloud = raycaster.cast(&Se3::identity(), &small_camera().intrinsics, &[pixel]).unwrap();
    cloud.points_obj.first().copied()
}

#[test]
fn the_rules_pick_different_gaussians() {
    // A faint floater, an opaque Gaussian, and one behind the camera.
    let model = on_axis(&[(0.5, 0.01, 0.05), (0.8, 0.01, 0.9), (-0.3, 0.01, 0.9)]);
    let centre = [10, 10];
    let opaque = cast_one(&model, HitRule::default(), centre).unwrap();
    assert!((opaque - Vector3::new(0.0, 0.0, 0.8)).norm() < 1e-6, "{opaque}");
    let nearest = cast_one(&model, HitRule::NearestMean { epsilon_m: 0.002 }, centre).unwrap();
    assert!((nearest - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-6, "{nearest}");
    // Pixel 12 looks 0.02 rad off the axis: 10 mm at 0.5 m, 16 mm at 0.8 m.
    assert_eq!(cast_one(&model, HitRule::NearestMean { epsilon_m: 0.005 }, [12, 10]), None);
    // 16 mm is inside the 2σ = 20 mm ellipsoid of the opaque Gaussian.
    let two_sigma = HitRule::FirstOpaque { k_sigma: 2.0, min_opacity: 0.3 };
    assert_eq!(cast_one(&model, HitRule::default(), [12, 10]), None);
    let off_axis = cast_one(&model, two_sigma, [12, 10]).unwrap();
    // The density peak along the ray is the foot of the perpendicular from the mean.
    let dir = Vector3::new(0.02, 0.0, 1.0).normalize();
    let foot = dir * dir.dot(&Vector3::new(0.0, 0.0, 0.8));
    assert!((off_axis - foot).norm() < 1e-5, "{off_axis} vs {foot}");
    assert_eq!(cast_one(&model, HitRule::default(), [20, 10]), None);
}

#[test]
fn the_first_density_peak_wins() {
    // A big Gaussian whose 1σ shell starts at 0.65 m does not hide a small
    // one at 0.65 m: the small one's density peaks first.
    let model = on_axis(&[(0.7, 0.05, 0.9), (0.66, 0.001, 0.9)]);
    let hit = cast_one(&model, HitRule::default(), [10, 10]).unwrap();
    assert!((hit.z - 0.66).abs() < 1e-6, "{hit}");
    let hidden = on_axis(&[(0.7, 0.05, 0.9), (0.75, 0.001, 0.9)]);
    let hit = cast_one(&hidden, HitRule::default(), [10, 10]).unwrap();
    assert!((hit.z - 0.7).abs() < 1e-6, "{hit}");
    let paper = cast_one(&model, HitRule::NearestMean { epsilon_m: 0.002 }, [10, 10]).unwrap();
    assert!((paper.z - 0.66).abs() < 1e-6, "{paper}");
}

/// The rays are moved into the object frame: a hit found at any pose lies on
/// the pixel's ray when mapped back to the camera.
#[test]
fn hits_lie_on_their_pixel_rays_at_any_pose() {
    let Some(object) = lmo_object(6, 8_000) else { return };
    let camera = synth::lmo_camera(160, 120);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let raycaster = GaussianRaycaster::new(&object.gaussians, HitRule::default()).unwrap();
    let pixels: Vec<[u32; 2]> = (0..120).flat_map(|y| (0..160).map(move |x| [x, y])).collect();
    for _ in 0..3 {
        let pose = random_pose(&mut rng, &camera, [0.4, 0.6], 10.0);
        let cloud = raycaster.cast(&pose, &camera.intrinsics, &pixels).unwrap();
        assert!(cloud.len() > 200, "{} hits", cloud.len());
        for (p, &[x, y]) in cloud.points_obj.iter().zip(&cloud.pixels) {
            let [u, v] = camera.intrinsics.project(&pose.transform(p));
            assert!((u - f64::from(x)).abs() < 1e-3 && (v - f64::from(y)).abs() < 1e-3, "({x}, {y}) -> ({u}, {v})");
        }
    }
}

/// Both rules agree with the renderer's expected depth on the surface, and
/// hit nothing where the renderer draws nothing.
#[test]
fn cast_depth_matches_the_reference_renderer() {
    let Some(object) = lmo_object(6, 12_000) else { return };
    let camera = synth::lmo_camera(200, 150);
    let pose = Se3::new(So3::exp(&Vector3::new(1.9, -0.4, 0.7)), Vector3::new(0.0, 0.01, 0.35));
    let image = render(&object.gaussians, &pose, &camera, &RenderSettings::default()).unwrap();
    let spacing = median(&object.gaussians.log_scales.iter().map(|s| f64::from(s[0].exp())).collect::<Vec<_>>());
    let everywhere = mask_pixels(&vec![true; 200 * 150], 200, 1);

    // (rule, largest fraction of solid pixels missed, median and 90th
    // percentile depth error in metres): the default's small 1σ footprint
    // leaves some holes between the discs.
    for (rule, max_missed, max_median, max_p90) in [
        (HitRule::default(), 0.12, 0.002, 0.006),
        (HitRule::FirstOpaque { k_sigma: 3.0, min_opacity: 0.3 }, 0.025, 0.0015, 0.004),
        (HitRule::NearestMean { epsilon_m: 2.0 * spacing as f32 }, 0.01, 0.0005, 0.0015),
    ] {
        let raycaster = GaussianRaycaster::new(&object.gaussians, rule).unwrap();
        let cloud = raycaster.cast(&pose, &camera.intrinsics, &everywhere).unwrap();
        let mut cast_depth = vec![None; 200 * 150];
        for (p, &[x, y]) in cloud.points_obj.iter().zip(&cloud.pixels) {
            cast_depth[(y * 200 + x) as usize] = Some(pose.transform(p).z);
        }
        let (mut errors, mut solid, mut missed, mut empty, mut stray) = (Vec::new(), 0, 0, 0, 0);
        for (i, &alpha) in image.alpha.iter().enumerate() {
            if alpha > 0.95 {
                solid += 1;
                match cast_depth[i] {
                    Some(z) => errors.push((z - f64::from(image.depth[i] / alpha)).abs()),
                    None => missed += 1,
                }
            } else if alpha < 0.01 {
                empty += 1;
                stray += usize::from(cast_depth[i].is_some());
            }
        }
        errors.sort_by(f64::total_cmp);
        let p90 = errors[errors.len() * 9 / 10];
        println!(
            "{rule:?}: {solid} solid pixels, {missed} missed, median |dz| {:.2} mm, p90 {:.2} mm; {stray} of {empty} empty pixels hit",
            median(&errors) * 1e3,
            p90 * 1e3
        );
        assert!(solid > 1_000, "{solid} solid pixels");
        assert!((missed as f64) < max_missed * solid as f64, "{missed} of {solid} solid pixels missed");
        assert!(median(&errors) < max_median, "median depth error {:.2} mm", median(&errors) * 1e3);
        assert!(p90 < max_p90, "90th percentile depth error {:.2} mm", p90 * 1e3);
        assert!(stray * 50 < empty, "{stray} of {empty} empty pixels hit");
    }
}
