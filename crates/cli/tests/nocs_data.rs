//! `gs2pose nocs-data` on two LM-O objects: the CSV lists readable crops of
//! the asked size, and NOCS values sit exactly on the mask, inside [0, 1]
//! (with `--no-randomise`; randomised crops get a noisy input mask), and
//! `manifest.json` says what the crops were made from.

use std::path::Path;

mod common;

use common::{fresh_dir, gs2pose, lmo_models, path_arg};

fn manifest(dir: &Path) -> serde_json::Value {
    let path = dir.join("manifest.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

fn run(models: &Path, out: &Path, seed: u64, extra: &[&str]) {
    let seed = seed.to_string();
    let mut args = vec![
        "nocs-data", "--models", path_arg(models), "--out", path_arg(out), "--objects", "1,5", "--samples", "3", "--size", "32",
        "--crop-scale", "1.3", "--seed", seed.as_str(),
    ];
    args.extend_from_slice(extra);
    gs2pose(args);
}

#[test]
fn nocs_data_writes_masked_nocs_crops_listed_in_the_csv() {
    let Some(models) = lmo_models() else { return };
    let dir = fresh_dir("nocs_data_crops");
    run(&models, &dir, 7, &["--no-randomise"]);
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("rgb,mask,nocs,obj_id,visib_fract"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for obj_id in ["1", "5"] {
        assert_eq!(rows.iter().filter(|r| r[3] == obj_id).count(), 3, "object {obj_id} in\n{csv}");
    }
    for row in &rows {
        let visib: f64 = row[4].parse().unwrap();
        assert!((0.3..=1.0).contains(&visib), "visib_fract {visib} below the default 0.3");
        let rgb = image::open(dir.join(row[0])).unwrap().to_rgb8();
        let mask = image::open(dir.join(row[1])).unwrap().to_luma8();
        let nocs = image::open(dir.join(row[2])).unwrap().to_rgb8();
        assert_eq!((rgb.dimensions(), mask.dimensions(), nocs.dimensions()), ((32, 32), (32, 32), (32, 32)));
        let inside = mask.pixels().filter(|p| p.0[0] > 0).count();
        assert!(inside > 32, "{}: the visible object covers only {inside} pixels", row[1]);
        let mut spread = [(u8::MAX, u8::MIN); 3];
        for (m, n) in mask.pixels().zip(nocs.pixels()) {
            if m.0[0] == 0 {
                assert_eq!(n.0, [0, 0, 0], "{}: NOCS off the mask", row[2]);
            } else {
                for ((lo, hi), value) in spread.iter_mut().zip(n.0) {
                    (*lo, *hi) = ((*lo).min(value), (*hi).max(value));
                }
            }
        }
        // A 3D surface seen over dozens of pixels spans a range of each
        // normalised coordinate (8-bit PNGs hold [0, 1] by construction).
        assert!(spread.iter().all(|(lo, hi)| hi - lo > 10), "{}: NOCS barely varies: {spread:?}", row[2]);
    }
    let randomisation = &manifest(&dir)["randomisation"];
    assert_eq!((&randomisation["enabled"], &randomisation["strength"]), (&false.into(), &0.0.into()), "{randomisation}");
    assert_eq!(randomisation["settings"]["occluder_p"], 0.0, "{randomisation}");
}

/// What a net trained on the crops will carry as `gs2pose.training_data`.
#[test]
fn nocs_data_from_models_writes_a_manifest_of_its_objects_counts_seed_randomisation_and_command() {
    let Some(models) = lmo_models() else { return };
    let dir = fresh_dir("nocs_data_manifest");
    run(&models, &dir, 5, &["--randomise-strength", "0.5", "--background", "blank"]);
    let manifest = manifest(&dir);
    let rows = std::fs::read_to_string(dir.join("samples.csv")).unwrap().lines().count() - 1;
    assert_eq!(manifest["source"], "models", "{manifest:#}");
    assert_eq!(manifest["models_dir"], path_arg(&models));
    assert_eq!(manifest["object_ids"], serde_json::json!([1, 5]));
    assert_eq!(manifest["samples"], serde_json::json!({"1": 3, "5": 3}));
    assert_eq!((manifest["samples_per_object"].as_u64(), manifest["total_samples"].as_u64()), (Some(3), Some(rows as u64)));
    assert_eq!(rows, 6);
    assert_eq!((&manifest["seed"], &manifest["size"], &manifest["crop_scale"]), (&5.into(), &32.into(), &1.3.into()));
    let randomisation = &manifest["randomisation"];
    assert_eq!((&randomisation["enabled"], &randomisation["strength"], &randomisation["background"]), (&true.into(), &0.5.into(), &"blank".into()));
    // The defaults' 0.5 occluder probability, halved.
    assert_eq!((&randomisation["settings"]["occluder_p"], &randomisation["settings"]["background"]), (&0.25.into(), &"blank".into()));
    assert_eq!(manifest["gs2pose_version"], env!("CARGO_PKG_VERSION"));
    let command = manifest["command"].as_str().unwrap();
    let asked = format!("nocs-data --models {} --out {} --objects 1,5 --samples 3 --size 32 --crop-scale 1.3 --seed 5 --randomise-strength 0.5 --background blank", path_arg(&models), path_arg(&dir));
    assert!(command.ends_with(&asked) && command.contains("gs2pose"), "{command}");
}

#[test]
fn the_same_seed_gives_the_same_crops() {
    let Some(models) = lmo_models() else { return };
    let (a, b) = (fresh_dir("nocs_data_seed_a"), fresh_dir("nocs_data_seed_b"));
    run(&models, &a, 3, &[]);
    run(&models, &b, 3, &[]);
    let csv = std::fs::read_to_string(a.join("samples.csv")).unwrap();
    assert_eq!(csv, std::fs::read_to_string(b.join("samples.csv")).unwrap());
    for line in csv.lines().skip(1) {
        for file in line.split(',').take(3) {
            assert_eq!(std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap(), "{file} differs");
        }
    }
}

/// `--background blank`: the RGB is black wherever the input mask is not.
#[test]
fn a_blank_background_leaves_only_the_input_mask_visible() {
    let Some(models) = lmo_models() else { return };
    let dir = fresh_dir("nocs_data_blank");
    run(&models, &dir, 4, &["--background", "blank"]);
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    for row in csv.lines().skip(1).map(|l| l.split(',').collect::<Vec<_>>()) {
        let rgb = image::open(dir.join(row[0])).unwrap().to_rgb8();
        let mask = image::open(dir.join(row[1])).unwrap().to_luma8();
        assert!(mask.pixels().zip(rgb.pixels()).all(|(m, c)| m.0[0] > 0 || c.0 == [0, 0, 0]), "{}: colour off the mask", row[0]);
        assert!(rgb.pixels().any(|c| c.0 != [0, 0, 0]), "{}: all black", row[0]);
    }
}

fn shipped_lmo() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/lmo")
}

/// Real frames: only the frames not excluded, `--copies` crops per instance
/// visible enough, and NOCS targets that put every masked pixel's surface
/// point back where the ground-truth pose projects it.
#[test]
fn nocs_data_from_real_frames_cuts_gt_consistent_crops_of_the_frames_kept() {
    let dir = fresh_dir("nocs_data_real");
    let out = dir.join("crops");
    std::fs::create_dir_all(&dir).unwrap();
    let exclude = dir.join("held_out.json");
    std::fs::write(&exclude, r#"[{"scene_id": 2, "im_id": 402}]"#).unwrap();
    let (size, crop_scale, min_visib) = (48u32, 1.2, 0.9);
    gs2pose([
        "nocs-data", "--dataset", path_arg(&shipped_lmo()), "--models", path_arg(&shipped_lmo().join("models_eval")), "--exclude-frames",
        path_arg(&exclude), "--out", path_arg(&out), "--size", "48",
        "--copies", "2", "--min-visib-fract", "0.9",
    ]);

    let dataset = bop::Dataset::open(shipped_lmo()).unwrap();
    let info = bop::read_models_info(&shipped_lmo().join("models_eval/models_info.json")).unwrap();
    let frame = dataset.split("test").unwrap().scene(2).unwrap().frame(773).unwrap().clone();
    let kept: Vec<&bop::GtInstance> = frame.gt.iter().filter(|g| g.info.unwrap().visib_fract >= min_visib).collect();
    assert!(kept.len() >= 3 && kept.len() < frame.gt.len(), "the frame should have instances on both sides of the threshold");

    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("rgb,mask,nocs,obj_id,visib_fract,scene_id,im_id"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * kept.len(), "two crops of each instance at least 90 % visible, of frame 773 only:\n{csv}");
    for (pair, gt) in rows.chunks(2).zip(&kept) {
        for row in pair {
            assert_eq!((row[3], row[5], row[6]), (gt.obj_id.to_string().as_str(), "2", "773"), "{row:?}");
        }
        // The first crop is the window PoseNet cuts around the visible box.
        let window = coarse::CropWindow::around_box(&gt.info.unwrap().bbox_visib, crop_scale, size);
        let mask = image::open(out.join(pair[0][1])).unwrap().to_luma8();
        let nocs = image::open(out.join(pair[0][2])).unwrap().to_rgb8();
        let model = &info[&gt.obj_id];
        let (mut checked, mut worst_px) = (0, 0.0f64);
        for (x, y, m) in mask.enumerate_pixels() {
            let n = nocs.get_pixel(x, y).0;
            if m.0[0] == 0 {
                assert_eq!(n, [0, 0, 0], "{}: NOCS off the mask", pair[0][2]);
                continue;
            }
            let p_obj = model.min_m + nalgebra::Vector3::new(n[0], n[1], n[2]).map(|v| f64::from(v) / 255.0).component_mul(&model.size_m);
            let [u, v] = frame.intrinsics.project(&gt.cam_from_obj.transform(&p_obj));
            let [cu, cv] = window.frame_from_crop(f64::from(x), f64::from(y));
            worst_px = worst_px.max(((u - cu).powi(2) + (v - cv).powi(2)).sqrt() / window.scale);
            checked += 1;
        }
        assert!(checked > 100, "{}: {checked} object pixels", pair[0][1]);
        // Nearest-pixel sampling and 8-bit NOCS: within about a crop pixel (0.7 measured).
        assert!(worst_px < 1.5, "{}: a NOCS value projects {worst_px:.2} crop pixels from its pixel", pair[0][2]);
    }
    // A net trained on these crops must not be scored on this frame.
    let manifest = manifest(&out);
    assert_eq!(manifest["source"], "dataset", "{manifest:#}");
    assert_eq!(manifest["frames_used"], serde_json::json!([{"scene_id": 2, "im_id": 773}]), "{manifest:#}");
    assert_eq!(manifest["total_samples"].as_u64(), Some(rows.len() as u64));
}

#[test]
fn nocs_data_names_a_missing_frame_list_and_refuses_synthetic_options_on_real_frames() {
    let dir = fresh_dir("nocs_data_real_errors");
    let missing = dir.join("no such list.json");
    let output = common::gs2pose_output([
        "nocs-data", "--dataset", path_arg(&shipped_lmo()), "--frames", path_arg(&missing), "--out", path_arg(&dir.join("crops")),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("no such list.json"), "{stderr}");
    let output = common::gs2pose_output(["nocs-data", "--dataset", path_arg(&shipped_lmo()), "--samples", "3", "--out", path_arg(&dir.join("crops"))]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("--samples"), "{stderr}");
}
