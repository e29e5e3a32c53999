//! Depth and mask loading on small PNGs written here (the LM-O copy has neither).

use std::fs;

use approx::assert_relative_eq;
use bop::Dataset;
use image::{ImageBuffer, Luma, Rgb};
use tempfile::TempDir;

/// A one-frame dataset (scene 1, image 8, 3×2 pixels) with depth_scale 0.1,
/// depth, masks, and a gray image instead of rgb; no camera.json.
fn dataset_with_images() -> (TempDir, Dataset) {
    let tmp = TempDir::new().unwrap();
    let root = tmp.path();
    fs::create_dir(root.join("models")).unwrap();
    let scene = root.join("train/000001");
    for folder in ["depth", "mask", "mask_visib", "gray"] {
        fs::create_dir_all(scene.join(folder)).unwrap();
    }
    fs::write(
        scene.join("scene_camera.json"),
        r#"{"8": {"cam_K": [500, 0, 1, 0, 510, 0.5, 0, 0, 1], "depth_scale": 0.1,
                  "cam_R_w2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_w2c": [0, 0, 250]}}"#,
    )
    .unwrap();
    fs::write(
        scene.join("scene_gt.json"),
        r#"{"8": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500], "obj_id": 1},
                  {"cam_R_m2c": [0, -1, 0, 1, 0, 0, 0, 0, 1], "cam_t_m2c": [5, 0, 700], "obj_id": 2}]}"#,
    )
    .unwrap();
    let depth =
        ImageBuffer::<Luma<u16>, _>::from_raw(3, 2, vec![0u16, 1, 12345, 65535, 10000, 7]).unwrap();
    depth.save(scene.join("depth/000008.png")).unwrap();
    let mask = ImageBuffer::<Luma<u8>, _>::from_raw(3, 2, vec![0u8, 255, 255, 0, 0, 255]).unwrap();
    mask.save(scene.join("mask/000008_000001.png")).unwrap();
    let visib = ImageBuffer::<Luma<u8>, _>::from_raw(3, 2, vec![0u8, 255, 0, 0, 0, 0]).unwrap();
    visib
        .save(scene.join("mask_visib/000008_000001.png"))
        .unwrap();
    let gray = ImageBuffer::<Luma<u8>, _>::from_raw(3, 2, vec![10u8, 20, 30, 40, 50, 60]).unwrap();
    gray.save(scene.join("gray/000008.png")).unwrap();
    let dataset = Dataset::open(root).unwrap();
    (tmp, dataset)
}

#[test]
fn depth_png_is_scaled_to_metres() {
    let (_tmp, dataset) = dataset_with_images();
    let scene = dataset.split("train").unwrap().scene(1).unwrap();
    let depth = scene.frame(8).unwrap().depth_m().unwrap();
    assert_eq!((depth.width, depth.height), (3, 2));
    // value · 0.1 = mm; / 1000 = m.
    let expected = [0.0, 0.0001, 1.2345, 6.5535, 1.0, 0.0007];
    for (found, expected) in depth.depth_m.iter().zip(expected) {
        assert_relative_eq!(*found, expected, max_relative = 1e-6);
    }
    assert_eq!(depth.get(0, 0), 0.0);
    assert_relative_eq!(depth.get(2, 0), 1.2345, max_relative = 1e-6);
    assert_relative_eq!(depth.get(1, 1), 1.0, max_relative = 1e-6);
}

#[test]
fn masks_by_ground_truth_index() {
    let (_tmp, dataset) = dataset_with_images();
    let scene = dataset.split("train").unwrap().scene(1).unwrap();
    let frame = scene.frame(8).unwrap();
    let mask = frame.mask(1).unwrap();
    assert_eq!(mask.inside, [false, true, true, false, false, true]);
    assert_eq!(mask.count(), 3);
    assert!(mask.get(2, 1) && !mask.get(0, 1));
    let visib = frame.mask_visib(1).unwrap();
    assert_eq!(visib.count(), 1);
    assert!(visib.get(1, 0));
    let err = frame.mask(0).unwrap_err();
    assert!(
        matches!(&err, bop::BopError::MissingFile { path } if path.ends_with("mask/000008_000000.png")),
        "{err}"
    );
}

#[test]
fn gray_images_and_camera_without_camera_json() {
    let (_tmp, dataset) = dataset_with_images();
    assert!(dataset.camera().is_none());
    assert_eq!(dataset.split_names(), ["train"]);
    let scene = dataset.split("train").unwrap().scene(1).unwrap();
    let frame = scene.frame(8).unwrap();
    let rgb = frame.rgb().unwrap();
    assert_eq!(rgb.dimensions(), (3, 2));
    assert_eq!(*rgb.get_pixel(1, 1), Rgb([50, 50, 50]));
    // The size comes from the image when there is no camera.json.
    let camera = frame.camera().unwrap();
    assert_eq!((camera.width, camera.height), (3, 2));
    assert_eq!(
        (
            camera.intrinsics.fx,
            camera.intrinsics.fy,
            camera.intrinsics.cx,
            camera.intrinsics.cy
        ),
        (500.0, 510.0, 1.0, 0.5)
    );
    assert_relative_eq!(
        frame.cam_from_world.unwrap().translation.z,
        0.25,
        epsilon = 1e-12
    );
    assert_eq!(frame.gt.len(), 2);
    // The second pose is a quarter turn about z: x_obj maps to y_cam.
    let p = frame.gt[1]
        .cam_from_obj
        .transform(&nalgebra::Vector3::new(0.1, 0.0, 0.0));
    assert_relative_eq!(p, nalgebra::Vector3::new(0.005, 0.1, 0.7), epsilon = 1e-12);
}

#[test]
fn a_mask_box_is_bop_toolkits_calc_2d_bbox() {
    let mut mask = bop::Mask { width: 6, height: 5, inside: vec![false; 30] };
    assert!(mask.bbox().is_none());
    mask.inside[6 + 2] = true;
    // One pixel: width and height 0, as bop_toolkit writes it.
    assert_eq!(mask.bbox(), Some(bop::BBox { x: 2, y: 1, width: 0, height: 0 }));
    mask.inside[3 * 6 + 4] = true;
    assert_eq!(mask.bbox(), Some(bop::BBox { x: 2, y: 1, width: 2, height: 2 }));
}
