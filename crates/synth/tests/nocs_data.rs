//! NOCS targets and crops of `synth::nocs_data`: the NOCS value of a pixel
//! is the surface point it shows, and a crop samples the frame where its
//! window says.

mod common;

use bop::{BBox, Mask, ModelInfo};
use image::RgbImage;
use lie::{Se3, So3, Vector3};
use coarse::CropWindow;
use synth::{cut_crop, object_nocs, rasterize, Instance};

/// A cube of side 0.1 m whose models_info box is exactly its own.
fn cube_info() -> ModelInfo {
    ModelInfo {
        diameter_m: 0.1 * 3f64.sqrt(),
        min_m: Vector3::repeat(-0.05),
        size_m: Vector3::repeat(0.1),
        symmetries_discrete: vec![],
        symmetries_continuous: vec![],
    }
}

#[test]
fn each_nocs_value_is_the_surface_point_its_pixel_shows() {
    let camera = common::camera(64, 48);
    let cube = common::cube(0.1);
    let cam_from_obj = Se3::new(So3::exp(&Vector3::new(0.4, -0.7, 0.2)), Vector3::new(0.01, 0.0, 0.6));
    let gbuffer = rasterize(&camera, &[Instance { model: &cube, cam_from_obj }]);
    let nocs = object_nocs(&camera, &gbuffer, 0, &cam_from_obj, &cube_info());
    let info = cube_info();
    let mut covered = 0;
    for (i, value) in nocs.iter().enumerate() {
        assert_eq!(value.is_some(), gbuffer.instance[i] == Some(0), "pixel {i}: NOCS exactly where the cube is seen");
        let Some(n) = value else { continue };
        covered += 1;
        assert!(n.iter().all(|v| (0.0..=1.0).contains(v)), "{n:?}");
        let p_obj = info.min_m + Vector3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2])).component_mul(&info.size_m);
        // On the cube's surface: one coordinate at ±5 cm.
        assert!((p_obj.abs().max() - 0.05).abs() < 1e-5, "{p_obj:?} is not on the cube");
        let [u, v] = camera.intrinsics.project(&cam_from_obj.transform(&p_obj));
        let (x, y) = ((i % 64) as f64, (i / 64) as f64);
        assert!((u - x).abs() < 1e-3 && (v - y).abs() < 1e-3, "pixel ({x},{y}) shows a point projecting to ({u},{v})");
    }
    assert!(covered > 100, "the cube covers {covered} pixels");
}

#[test]
fn a_crop_samples_the_frame_at_its_window() {
    // R encodes the column, G the row, so a bilinear sample returns the
    // (integer-rounded) frame point of each crop pixel.
    let rgb = RgbImage::from_fn(120, 90, |x, y| image::Rgb([x as u8, y as u8, 7]));
    let inside = (0..90u32).flat_map(|y| (0..120u32).map(move |x| (40..70).contains(&x) && (30..50).contains(&y))).collect();
    let mask = Mask { width: 120, height: 90, inside };
    let nocs: Vec<Option<[f32; 3]>> = (0..120 * 90).map(|i| mask.inside[i].then_some([(i % 120) as f32 / 255.0, 0.5, 0.25])).collect();
    let bbox = BBox::from([40, 30, 29, 19]);
    let crop = cut_crop(&rgb, &mask, &nocs, &bbox, 1.5, 16);
    assert_eq!(crop.window, CropWindow::around_box(&bbox, 1.5, 16));
    // A 43.5-pixel square around the box centre (54.5, 39.5): its left and
    // top edges at 32.75 and 17.75, crop pixel 0's centre half a crop pixel in.
    let w = crop.window;
    assert!((w.scale * 16.0 - 43.5).abs() < 1e-12, "{w:?}");
    assert!((w.x0 - (32.75 - 0.5 + 0.5 * w.scale)).abs() < 1e-12 && (w.y0 - (17.75 - 0.5 + 0.5 * w.scale)).abs() < 1e-12, "{w:?}");
    for j in 0..16 {
        for i in 0..16 {
            let [u, v] = crop.window.frame_from_crop(f64::from(i), f64::from(j));
            let k = (j * 16 + i) as usize;
            let pixel = crop.rgb.get_pixel(i, j).0;
            assert!((f64::from(pixel[0]) - u).abs() <= 0.5 && (f64::from(pixel[1]) - v).abs() <= 0.5, "crop ({i},{j}) → ({u},{v}) got {pixel:?}");
            let on_object = (40.0..70.0).contains(&u.round()) && (30.0..50.0).contains(&v.round());
            assert_eq!(crop.mask.inside[k], on_object, "mask at crop ({i},{j}) = frame ({u},{v})");
            assert_eq!(crop.nocs[k].is_some(), on_object);
            if let Some(n) = crop.nocs[k] {
                assert_eq!(n[0], u.round() as f32 / 255.0, "NOCS from the nearest frame pixel");
            }
        }
    }
    let target = crop.nocs_rgb8();
    assert_eq!(target.get_pixel(0, 0).0, [0, 0, 0], "black off the object");
}

/// FNV-1a: a digest that stays the same across Rust releases.
fn fnv1a(hash: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(hash, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The digest of `samples.csv` and of the decoded pixels of the files it
/// lists (pixels, not PNG bytes, so that another PNG encoder gives the same).
fn crops_digest(root: &std::path::Path) -> u64 {
    let csv = std::fs::read_to_string(root.join("samples.csv")).unwrap();
    let mut hash = fnv1a(0xcbf2_9ce4_8422_2325, csv.as_bytes());
    for line in csv.lines().skip(1) {
        for file in line.split(',').take(3) {
            hash = fnv1a(hash, image::open(root.join(file)).unwrap().to_rgb8().as_raw());
        }
    }
    hash
}

/// The small LM-O scenes both end-to-end tests cut crops of: the ape
/// annotated, the cat as clutter.
fn small_config(models: &std::path::Path, out: &std::path::Path, randomise: synth::CropRandomisation) -> synth::NocsDataConfig {
    let scene = synth::SynthConfig {
        objects: vec![1],
        camera: synth::lmo_camera(160, 120),
        seed: 5,
        poses: synth::PoseRanges { distance_m: [0.35, 0.6], ..Default::default() },
        ..synth::SynthConfig::new(models, out)
    };
    synth::NocsDataConfig { scene, samples_per_object: 4, size: 24, randomise, ..synth::NocsDataConfig::new(models, out) }
}

#[test]
fn without_randomisation_the_crops_are_those_cut_before_it_existed() {
    let Some(lmo) = common::lmo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let models = tmp.path().join("models");
    synth::copy_models(&lmo.join("models"), &[1, 6], &models).unwrap();
    let out = tmp.path().join("crops");
    synth::generate_nocs_data(&small_config(&models, &out, synth::CropRandomisation::off()), |_, _| {}).unwrap();
    // Recorded with the code of 79ac9aa, before the crops were randomised.
    assert_eq!(crops_digest(&out), 18_053_925_104_439_210_993, "{}", std::fs::read_to_string(out.join("samples.csv")).unwrap());

    // Randomised: the same frames give crops of the same objects (the scene
    // is drawn first), occluders only lower visib_fract, and the NOCS
    // target stays where the object is seen.
    let randomised = tmp.path().join("randomised");
    synth::generate_nocs_data(&small_config(&models, &randomised, synth::CropRandomisation::default()), |_, _| {}).unwrap();
    let rows = |root: &std::path::Path| -> Vec<Vec<String>> {
        std::fs::read_to_string(root.join("samples.csv")).unwrap().lines().map(|l| l.split(',').map(String::from).collect()).collect()
    };
    let (exact, noisy) = (rows(&out), rows(&randomised));
    assert_eq!(exact.len(), noisy.len());
    assert_eq!(exact[0], noisy[0], "the same columns");
    let mut masks_differ = 0;
    for (a, b) in exact.iter().zip(&noisy).skip(1) {
        assert_eq!(a[3], b[3], "the same object");
        let (before, after): (f64, f64) = (a[4].parse().unwrap(), b[4].parse().unwrap());
        assert!(after <= before && after >= 0.3 * before - 1e-4, "visib_fract {before} → {after}");
        let mask = image::open(randomised.join(&b[1])).unwrap().to_luma8();
        let nocs = image::open(randomised.join(&b[2])).unwrap().to_rgb8();
        assert_eq!((mask.dimensions(), nocs.dimensions()), ((24, 24), (24, 24)));
        assert!(nocs.pixels().any(|p| p.0 != [0, 0, 0]), "{}: no NOCS target left", b[2]);
        masks_differ += usize::from(mask.pixels().zip(nocs.pixels()).any(|(m, n)| (m.0[0] > 0) != (n.0 != [0, 0, 0])));
    }
    assert!(masks_differ > 0, "no crop got a noisy input mask");
}
