//! GS-ICP on the real YCB-Video frame `ycbv_real/data/000001` of the test data folder:
//! real Kinect depth, the label image as masks, the `points.xyz` models as
//! small isotropic Gaussians, from GT perturbed as in the synthetic test.
//!
//! `meta.mat` (MATLAB v5) was converted once into
//! `tests/fixtures/ycbv_000001_meta.json` with scipy 1.x (`pip install scipy`):
//!
//! ```text
//! python3 -c "import json, os, scipy.io as s; m = s.loadmat(os.environ['GS2POSE_DATA'] + '/ycbv_real/data/000001-meta.mat'); json.dump({'cls_indexes': m['cls_indexes'].ravel().tolist(), 'factor_depth': float(m['factor_depth'][0, 0]), 'intrinsic_matrix': m['intrinsic_matrix'].tolist(), 'poses': [m['poses'][:, :, i].tolist() for i in range(m['poses'].shape[2])]}, open('ycbv_000001_meta.json', 'w'), indent=1)"
//! ```

mod common;

use std::path::Path;

use common::{median, opaque_init, perturb, pose_errors};
use icp::{register, GaussianRaycaster, HitRule, IcpOptions, Observation};
use lie::{Camera, Intrinsics, Matrix3, Se3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use splat::GaussianModel;

/// YCB-Video's class list: label value `i` is `CLASSES[i - 1]`.
const CLASSES: [&str; 21] = [
    "002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can", "006_mustard_bottle",
    "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box", "010_potted_meat_can", "011_banana",
    "019_pitcher_base", "021_bleach_cleanser", "024_bowl", "025_mug", "035_power_drill", "036_wood_block",
    "037_scissors", "040_large_marker", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick",
];

/// Objects with at least this many mask pixels with depth count as "well
/// visible" and must register within 1 cm.
const WELL_VISIBLE_PX: usize = 3_000;

struct Meta {
    classes: Vec<u8>,
    factor_depth: f64,
    k: Matrix3<f64>,
    poses: Vec<Se3>,
}

fn meta() -> Meta {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/ycbv_000001_meta.json");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array().unwrap().iter().flat_map(|row| row.as_array().unwrap().iter().map(|x| x.as_f64().unwrap())).collect()
    };
    let k = Matrix3::from_row_slice(&numbers(&json["intrinsic_matrix"]));
    let poses = json["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let m = numbers(p); // 3x4 row-major
            let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
            Se3::from_rt(&r, &Vector3::new(m[3], m[7], m[11])).unwrap()
        })
        .collect();
    Meta {
        classes: json["cls_indexes"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap() as u8).collect(),
        factor_depth: json["factor_depth"].as_f64().unwrap(),
        k,
        poses,
    }
}

fn point_model(root: &Path, class: &str) -> GaussianModel {
    let text = std::fs::read_to_string(root.join("models").join(class).join("points.xyz")).unwrap();
    let points: Vec<[f32; 3]> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    GaussianModel::from_points(&points, None, None, &opaque_init()).unwrap()
}

#[test]
fn real_frame_registers_the_well_visible_objects() {
    let Some(root) = testdata::require("ycbv_real") else { return };
    let meta = meta();
    let depth_png = image::open(root.join("data/000001-depth.png")).unwrap().into_luma16();
    let labels = image::open(root.join("data/000001-label.png")).unwrap().into_luma8();
    let (width, height) = depth_png.dimensions();
    let camera = Camera::new(Intrinsics::from_matrix(&meta.k).unwrap(), width, height);
    let depth_m: Vec<f32> = depth_png.pixels().map(|p| (f64::from(p.0[0]) / meta.factor_depth) as f32).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(11);

    let mut well_visible_errors = Vec::new();
    for (&class, gt) in meta.classes.iter().zip(&meta.poses) {
        let name = CLASSES[usize::from(class) - 1];
        let mask: Vec<bool> = labels.pixels().map(|p| p.0[0] == class).collect();
        let with_depth = mask.iter().zip(&depth_m).filter(|&(&m, &z)| m && z > 0.0).count();
        let raycaster = GaussianRaycaster::new(&point_model(&root, name), HitRule::default()).unwrap();
        let observation = Observation::new(camera, &depth_m, &mask).unwrap();
        let mut errors = Vec::new();
        for trial in 0..5 {
            let start = perturb(&mut rng, gt, 0.030, 0.010, 10f64.to_radians());
            match register(&raycaster, &observation, &start, &IcpOptions::default()) {
                Ok(result) => {
                    let (dt, dr) = pose_errors(&result.cam_from_obj, gt);
                    println!(
                        "{name} ({with_depth} px with depth) trial {trial}: t {:.1} -> {:.1} mm, R 10.0 -> {dr:.2} deg, inliers {:.2}, rmse {:.2} mm",
                        pose_errors(&start, gt).0 * 1e3,
                        dt * 1e3,
                        result.inlier_fraction,
                        result.rmse_m * 1e3
                    );
                    errors.push(dt);
                }
                Err(e) => {
                    println!("{name} ({with_depth} px with depth) trial {trial}: not registrable: {e}");
                    errors.push(f64::INFINITY);
                }
            }
        }
        println!("{name}: median translation error {:.1} mm", median(&errors) * 1e3);
        if with_depth >= WELL_VISIBLE_PX {
            well_visible_errors.push((name, errors));
        }
    }
    assert!(!well_visible_errors.is_empty());
    for (name, errors) in well_visible_errors {
        assert!(errors.iter().all(|&e| e < 0.01), "{name}: errors {errors:?} m");
    }
}

