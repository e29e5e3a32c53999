//! Exact NOCS images of LM-O's ape (obj 1) at a known pose, drawn with the
//! synth mesh rasterizer: each pixel's NOCS value is the object point its
//! ray hits, so PnP on clean data must recover the pose exactly.

use coarse::{CropWindow, NocsBox, NocsImage};
use lie::{Intrinsics, Se3, So3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const OBJ_ID: u32 = 1;

pub struct Scene {
    pub intrinsics: Intrinsics,
    pub cam_from_obj: Se3,
    pub model_box: NocsBox,
    pub nocs: NocsImage,
    pub mask: bop::Mask,
}

/// A 160×160 window of the 640×480 LM-O frame around the object at a
/// tilted pose 0.6 m away, with the window's offset in `nocs.window`;
/// `None` (the test skips) where the LM-O data is missing.
#[track_caller]
pub fn ape_scene() -> Option<Scene> {
    let lmo_dir = testdata::require("lmo")?;
    let info = bop::read_models_info(&lmo_dir.join("models/models_info.json")).expect("models_info.json");
    let model_box = NocsBox::from_model_info(&info[&OBJ_ID]).expect("box");
    let model = synth::Model::load(&lmo_dir.join(format!("models/obj_{OBJ_ID:06}.ply"))).expect("mesh");
    let frame = lie::Camera::new(synth::LMO_INTRINSICS, 640, 480);
    let cam_from_obj = Se3::new(So3::exp(&Vector3::new(0.9, -0.6, 0.4)), Vector3::new(0.03, -0.02, 0.6));
    let centre = frame.intrinsics.project(&cam_from_obj.translation);
    let (x0, y0, size) = (centre[0].round() as i64 - 80, centre[1].round() as i64 - 80, 160u32);
    let window = frame.crop(x0, y0, size, size).expect("crop");
    let gbuffer = synth::rasterize(&window, &[synth::Instance { model: &model, cam_from_obj }]);
    let obj_from_cam = cam_from_obj.inverse();
    let n = (size * size) as usize;
    let mut nocs = vec![[0.0f32; 3]; n];
    let mut inside = vec![false; n];
    for idx in 0..n {
        if gbuffer.instance[idx].is_none() {
            continue;
        }
        let (i, j) = ((idx % size as usize) as f64, (idx / size as usize) as f64);
        let p_cam = window.intrinsics.unproject(i, j, f64::from(gbuffer.depth_m[idx]));
        nocs[idx] = model_box.nocs(&obj_from_cam.transform(&p_cam));
        inside[idx] = true;
    }
    Some(Scene {
        intrinsics: frame.intrinsics,
        cam_from_obj,
        model_box,
        nocs: NocsImage { width: size, height: size, nocs, confidence: None, window: CropWindow { x0: x0 as f64, y0: y0 as f64, scale: 1.0 } },
        mask: bop::Mask { width: size, height: size, inside },
    })
}

/// Replaces the NOCS value of `fraction` of the mask's pixels with uniform noise.
pub fn corrupt(scene: &mut Scene, fraction: f64, seed: u64) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut count = 0;
    for (value, &inside) in scene.nocs.nocs.iter_mut().zip(&scene.mask.inside) {
        if inside && rng.random_bool(fraction) {
            *value = [rng.random(), rng.random(), rng.random()];
            count += 1;
        }
    }
    count
}

/// Rotation error in degrees and translation error in metres.
pub fn pose_error(estimate: &Se3, truth: &Se3) -> (f64, f64) {
    (estimate.rotation.angle_to(&truth.rotation).to_degrees(), (estimate.translation - truth.translation).norm())
}
