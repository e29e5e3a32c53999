//! `PoseNet` on a tiny ONNX model with Pose-Unet's signature (made by
//! `make_tiny_posenet.py`), whose NOCS output is its RGB input: a frame
//! whose red and green encode the pixel's column and row shows where each
//! crop pixel was sampled.

use std::path::{Path, PathBuf};
use std::process::Command;

use coarse::{CoarseError, CropWindow, PoseNet, TrainingSource};

const SIZE: u32 = 32;

fn tiny_model(dir: &Path) -> PathBuf {
    tiny_model_with(dir, &[])
}

/// `provenance`: none, or the training data and command metadata values.
fn tiny_model_with(dir: &Path, provenance: &[&str]) -> PathBuf {
    let path = dir.join("tiny_posenet.onnx");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/make_tiny_posenet.py");
    let status = Command::new("python3").arg(&script).arg(&path).arg(SIZE.to_string()).args(provenance).status().expect("python3 runs");
    assert!(status.success(), "{} failed; it needs `pip install onnx`", script.display());
    path
}

/// 200×150 frame: R = column, G = row, B = 128; mask = the rectangle
/// x in [60, 90), y in [40, 60).
fn ramp_frame() -> (image::RgbImage, bop::Mask, bop::BBox) {
    let rgb = image::RgbImage::from_fn(200, 150, |x, y| image::Rgb([x as u8, y as u8, 128]));
    let inside = (0..150u32).flat_map(|y| (0..200u32).map(move |x| (60..90).contains(&x) && (40..60).contains(&y))).collect();
    (rgb, bop::Mask { width: 200, height: 150, inside }, bop::BBox::from([60, 40, 30, 20]))
}

#[test]
fn predict_maps_crop_pixels_back_to_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut net = PoseNet::load(&tiny_model(dir.path())).expect("load");
    assert_eq!(net.input_size(), SIZE);
    assert_eq!(net.object_ids(), &[1, 5]);
    let model_box = net.nocs_box(1).expect("box of object 1");
    assert_eq!(model_box.max_m.x, 0.04);
    assert!(net.nocs_box(5).is_none());

    let (rgb, mask, bbox) = ramp_frame();
    let prediction = net.predict(&rgb, &mask, &bbox, 5).expect("predict");
    let nocs = &prediction.nocs;
    assert_eq!((nocs.width, nocs.height, nocs.nocs.len()), (SIZE, SIZE, (SIZE * SIZE) as usize));
    // crop_scale 1.5 of the larger side 30 → a 45-pixel square centred on (75, 50).
    assert_eq!(nocs.window, CropWindow::square(52.5, 27.5, 45.0, SIZE));
    let confidence = nocs.confidence.as_ref().expect("the tiny model has a confidence output");
    for j in 0..SIZE {
        for i in 0..SIZE {
            let k = (j * SIZE + i) as usize;
            let [u, v] = nocs.window.frame_from_crop(f64::from(i), f64::from(j));
            // The ramp is linear, so bilinear sampling returns the coordinates.
            assert!((f64::from(nocs.nocs[k][0]) * 255.0 - u).abs() < 1e-3, "crop ({i},{j}) → frame u {u}, red {}", nocs.nocs[k][0] * 255.0);
            assert!((f64::from(nocs.nocs[k][1]) * 255.0 - v).abs() < 1e-3, "crop ({i},{j}) → frame v {v}");
            let inside = (60.0..89.5).contains(&u.round()) && (40.0..59.5).contains(&v.round());
            assert_eq!(prediction.mask.inside[k], inside, "mask at crop ({i},{j}) = frame ({u},{v})");
            assert_eq!(confidence[k], if inside { 1.0 } else { 0.0 });
        }
    }
    // Crop pixel centres are evenly spread over the window's 45 pixels.
    let [first_u, _] = nocs.window.frame_from_crop(0.0, 0.0);
    let [last_u, _] = nocs.window.frame_from_crop(f64::from(SIZE - 1), 0.0);
    assert!((first_u - (52.5 - 0.5 + 45.0 / 64.0)).abs() < 1e-12 && (last_u - (52.5 + 45.0 - 0.5 - 45.0 / 64.0)).abs() < 1e-12);
}

#[test]
fn an_unknown_object_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut net = PoseNet::load(&tiny_model(dir.path())).expect("load");
    let (rgb, mask, bbox) = ramp_frame();
    let err = net.predict(&rgb, &mask, &bbox, 9).unwrap_err();
    assert!(matches!(err, CoarseError::UnknownObject { obj_id: 9, .. }), "{err}");
}

#[test]
fn a_mask_of_another_size_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut net = PoseNet::load(&tiny_model(dir.path())).expect("load");
    let (rgb, _, bbox) = ramp_frame();
    let mask = bop::Mask { width: 10, height: 10, inside: vec![true; 100] };
    assert!(matches!(net.predict(&rgb, &mask, &bbox, 1).unwrap_err(), CoarseError::ShapeMismatch { what: "mask", .. }));
}

#[test]
fn a_missing_model_is_an_error() {
    let err = PoseNet::load(Path::new("/nonexistent/pose_unet.onnx")).unwrap_err();
    assert!(matches!(err, CoarseError::ModelMissing { .. }), "{err}");
}

#[test]
fn a_corrupt_model_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.onnx");
    std::fs::write(&path, b"this is not a protobuf").unwrap();
    let err = PoseNet::load(&path).unwrap_err();
    assert!(matches!(err, CoarseError::ModelCorrupt { .. }), "{err}");
}

#[test]
fn a_model_with_the_provenance_keys_exposes_them_as_stored() {
    let dir = tempfile::tempdir().unwrap();
    let data = r#"{"data": [{"source": "models", "models_dir": "/m", "total_samples": 6}], "crops_used": 6, "object_ids": [1, 5]}"#;
    let command = "python -m gs2pose_training.train --data '/crops a' --objects 1,5";
    let net = PoseNet::load(&tiny_model_with(dir.path(), &[data, command])).expect("load");
    assert_eq!((net.training_data(), net.training_command()), (Some(data), Some(command)));
    assert_eq!(net.training_source(), TrainingSource::ModelsOnly);
}

#[test]
fn a_model_without_the_provenance_keys_still_loads() {
    let dir = tempfile::tempdir().unwrap();
    let net = PoseNet::load(&tiny_model(dir.path())).expect("a model exported before the provenance keys loads");
    assert_eq!((net.training_data(), net.training_command()), (None, None));
    assert_eq!(net.training_source(), TrainingSource::Unknown);
}
