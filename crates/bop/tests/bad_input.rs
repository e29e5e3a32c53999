//! Broken files give typed errors that name the file (and the field), never a panic.

use std::fs;
use std::path::{Path, PathBuf};

use bop::{BopError, Dataset, Mesh};
use image::{ImageBuffer, Luma, Rgb};
use tempfile::TempDir;

const IDENTITY_GT: &str = r#"{"8": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 20, 1000], "obj_id": 3}]}"#;

/// A dataset with one test scene (id 1) holding one 4×3 frame (id 8);
/// `scene_gt` is the text of its `scene_gt.json`.
fn tiny_dataset(scene_gt: &str) -> (TempDir, PathBuf) {
    let tmp = TempDir::new().unwrap();
    let root = tmp.path();
    fs::create_dir(root.join("models")).unwrap();
    fs::write(
        root.join("camera.json"),
        r#"{"cx": 2, "cy": 1.5, "fx": 10, "fy": 10, "width": 4, "height": 3, "depth_scale": 0.1}"#,
    )
    .unwrap();
    let scene = root.join("test/000001");
    fs::create_dir_all(&scene).unwrap();
    fs::write(
        scene.join("scene_camera.json"),
        r#"{"8": {"cam_K": [10, 0, 2, 0, 10, 1.5, 0, 0, 1], "depth_scale": 0.1}}"#,
    )
    .unwrap();
    fs::write(scene.join("scene_gt.json"), scene_gt).unwrap();
    (tmp, scene)
}

fn load_scene(root: &Path) -> bop::Result<bop::Scene> {
    Dataset::open(root)?.split("test")?.scene(1)
}

fn root_of(scene: &Path) -> &Path {
    scene.parent().unwrap().parent().unwrap()
}

fn write_ply(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    fs::write(&path, text).unwrap();
    path
}

const TRIANGLE_HEADER: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

#[test]
fn a_valid_ascii_triangle_reads() {
    let tmp = TempDir::new().unwrap();
    let path = write_ply(
        tmp.path(),
        "ok.ply",
        &format!("{TRIANGLE_HEADER}0 0 0\n1000 0 0\n0 2000 0\n3 0 1 2\n"),
    );
    let mesh = Mesh::from_ply(&path).unwrap();
    assert_eq!(
        mesh.vertices_m,
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]
    );
    assert_eq!(mesh.triangles, [[0, 1, 2]]);
    assert!(mesh.normals.is_none() && mesh.colors.is_none());
}

#[test]
fn truncated_binary_ply() {
    let tmp = TempDir::new().unwrap();
    // The shipped copy of LM-O's binary eval model, so that this runs
    // without the real data folder.
    let source = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/lmo/models_eval/obj_000001.ply");
    let bytes = fs::read(source).unwrap();
    let path = tmp.path().join("cut.ply");
    // Header (~230 bytes) plus part of the vertex block.
    fs::write(&path, &bytes[..1000]).unwrap();
    match Mesh::from_ply(&path).unwrap_err() {
        BopError::PlyTruncated {
            path: p,
            element,
            expected,
            read,
        } => {
            assert_eq!(p, path);
            assert_eq!(element, "vertex");
            assert_eq!(expected, 2825);
            assert!(read > 0 && read < 100, "{read}");
        }
        e => panic!("wrong error: {e}"),
    }
    // Cut inside the faces.
    fs::write(&path, &bytes[..bytes.len() - 7]).unwrap();
    let err = Mesh::from_ply(&path).unwrap_err();
    assert!(
        matches!(&err, BopError::PlyTruncated { element, .. } if element == "face"),
        "{err}"
    );
    assert!(err.to_string().contains("cut.ply"));
}

#[test]
fn ascii_ply_without_x() {
    let tmp = TempDir::new().unwrap();
    let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\nend_header\n1 2\n";
    let path = write_ply(tmp.path(), "nox.ply", text);
    let err = Mesh::from_ply(&path).unwrap_err();
    assert!(
        matches!(&err, BopError::PlyMissingProperty { property, .. } if property == "x"),
        "{err}"
    );
    assert!(err.to_string().contains("nox.ply"));
}

#[test]
fn header_vertex_count_larger_than_the_data() {
    let tmp = TempDir::new().unwrap();
    let text = TRIANGLE_HEADER.replace("element vertex 3", "element vertex 4")
        + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    let path = write_ply(tmp.path(), "count.ply", &text);
    let err = Mesh::from_ply(&path).unwrap_err();
    assert!(
        matches!(&err, BopError::PlyBadEntry { element, index: 3, .. } if element == "vertex"),
        "{err}"
    );
    assert!(err.to_string().contains("count.ply"));
}

#[test]
fn header_vertex_count_smaller_than_the_data() {
    let tmp = TempDir::new().unwrap();
    let text = TRIANGLE_HEADER.replace("element vertex 3", "element vertex 2")
        + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    let path = write_ply(tmp.path(), "few.ply", &text);
    let err = Mesh::from_ply(&path).unwrap_err();
    assert!(
        matches!(&err, BopError::PlyTrailingData { path: p } if *p == path),
        "{err}"
    );
}

#[test]
fn face_index_out_of_range_and_quads() {
    let tmp = TempDir::new().unwrap();
    let path = write_ply(
        tmp.path(),
        "range.ply",
        &format!("{TRIANGLE_HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
    );
    let err = Mesh::from_ply(&path).unwrap_err();
    assert!(
        matches!(
            err,
            BopError::PlyFaceIndexOutOfRange {
                face: 0,
                index: 3,
                vertex_count: 3,
                ..
            }
        ),
        "{err}"
    );

    let path = write_ply(
        tmp.path(),
        "quad.ply",
        &format!("{TRIANGLE_HEADER}0 0 0\n1 0 0\n0 1 0\n4 0 1 2 0\n"),
    );
    let err = Mesh::from_ply(&path).unwrap_err();
    assert!(
        matches!(
            err,
            BopError::PlyNotTriangle {
                face: 0,
                corners: 4,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn malformed_json() {
    let (_tmp, scene) = tiny_dataset(r#"{"8": [{"cam_R_m2c": [1, 0, 0,"#);
    match load_scene(root_of(&scene)).unwrap_err() {
        BopError::JsonSyntax { path, line, .. } => {
            assert_eq!(path, scene.join("scene_gt.json"));
            assert_eq!(line, 1);
        }
        e => panic!("wrong error: {e}"),
    }
}

#[test]
fn json_missing_field_and_wrong_type_name_the_field() {
    let (_tmp, scene) =
        tiny_dataset(r#"{"8": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "obj_id": 3}]}"#);
    let err = load_scene(root_of(&scene)).unwrap_err();
    match &err {
        BopError::JsonField {
            path,
            field,
            message,
            ..
        } => {
            assert_eq!(path, &scene.join("scene_gt.json"));
            assert_eq!(field, "8[0]");
            assert!(message.contains("missing field `cam_t_m2c`"), "{message}");
        }
        e => panic!("wrong error: {e}"),
    }

    let (_tmp, scene) =
        tiny_dataset(&IDENTITY_GT.replace(r#""obj_id": 3"#, r#""obj_id": "three""#));
    let err = load_scene(root_of(&scene)).unwrap_err();
    assert!(
        matches!(&err, BopError::JsonField { field, .. } if field == "8[0].obj_id"),
        "{err}"
    );
}

#[test]
fn ground_truth_rotation_not_orthonormal() {
    let (_tmp, scene) = tiny_dataset(
        &IDENTITY_GT.replace("[1, 0, 0, 0, 1, 0, 0, 0, 1]", "[1, 0, 0, 0, 2, 0, 0, 0, 1]"),
    );
    match load_scene(root_of(&scene)).unwrap_err() {
        BopError::Geometry { path, key, source } => {
            assert_eq!(path, scene.join("scene_gt.json"));
            assert!(key.contains("image 8, instance 0"), "{key}");
            assert!(matches!(source, lie::LieError::NotOrthonormal { .. }));
        }
        e => panic!("wrong error: {e}"),
    }
}

/// Slightly non-orthonormal rotations, as in real annotations, are accepted
/// and replaced by the nearest rotation.
#[test]
fn ground_truth_rotation_slightly_off_is_made_orthonormal() {
    let (_tmp, scene) = tiny_dataset(&IDENTITY_GT.replace(
        "[1, 0, 0, 0, 1, 0, 0, 0, 1]",
        "[1.004, 0, 0, 0, 0.998, 0.003, 0, -0.003, 1]",
    ));
    let r = *load_scene(root_of(&scene)).unwrap().frame(8).unwrap().gt[0]
        .cam_from_obj
        .rotation
        .matrix();
    approx::assert_relative_eq!(
        r.transpose() * r,
        nalgebra::Matrix3::identity(),
        epsilon = 1e-12
    );
    approx::assert_relative_eq!(r[(1, 2)], 0.003, epsilon = 1e-5);
}

#[test]
fn ground_truth_info_must_match_ground_truth() {
    let (_tmp, scene) = tiny_dataset(IDENTITY_GT);
    fs::write(scene.join("scene_gt_info.json"), r#"{"8": []}"#).unwrap();
    let err = load_scene(root_of(&scene)).unwrap_err();
    assert!(
        matches!(&err, BopError::InvalidValue { path, .. } if path.ends_with("scene_gt_info.json")),
        "{err}"
    );
}

#[test]
fn tiny_dataset_reads_in_metres() {
    let (_tmp, scene) = tiny_dataset(IDENTITY_GT);
    let scene = load_scene(root_of(&scene)).unwrap();
    let gt = scene.frame(8).unwrap().gt[0];
    assert_eq!(gt.obj_id, 3);
    approx::assert_relative_eq!(
        gt.cam_from_obj.translation,
        nalgebra::Vector3::new(0.01, 0.02, 1.0),
        epsilon = 1e-15
    );
    assert!(gt.info.is_none());
}

#[test]
fn missing_rgb_image() {
    let (_tmp, scene) = tiny_dataset(IDENTITY_GT);
    let loaded = load_scene(root_of(&scene)).unwrap();
    let err = loaded.frame(8).unwrap().rgb().unwrap_err();
    assert!(
        matches!(&err, BopError::MissingFile { path } if *path == scene.join("rgb/000008.png")),
        "{err}"
    );
}

#[test]
fn images_of_the_wrong_size() {
    let (_tmp, scene) = tiny_dataset(IDENTITY_GT);
    fs::create_dir(scene.join("depth")).unwrap();
    let depth_path = scene.join("depth/000008.png");
    ImageBuffer::<Luma<u16>, _>::new(5, 3)
        .save(&depth_path)
        .unwrap();
    let loaded = load_scene(root_of(&scene)).unwrap();
    let err = loaded.frame(8).unwrap().depth_m().unwrap_err();
    match &err {
        BopError::ImageSize {
            path,
            width,
            height,
            actual_width,
            actual_height,
        } => {
            assert_eq!(path, &depth_path);
            assert_eq!(
                (*width, *height, *actual_width, *actual_height),
                (4, 3, 5, 3)
            );
        }
        e => panic!("wrong error: {e}"),
    }
    assert!(err.to_string().contains("000008.png"));

    fs::create_dir(scene.join("rgb")).unwrap();
    ImageBuffer::<Rgb<u8>, _>::new(4, 2)
        .save(scene.join("rgb/000008.png"))
        .unwrap();
    let err = loaded.frame(8).unwrap().rgb().unwrap_err();
    assert!(
        matches!(
            err,
            BopError::ImageSize {
                actual_height: 2,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn eight_bit_depth_and_undecodable_images() {
    let (_tmp, scene) = tiny_dataset(IDENTITY_GT);
    fs::create_dir(scene.join("depth")).unwrap();
    ImageBuffer::<Luma<u8>, _>::new(4, 3)
        .save(scene.join("depth/000008.png"))
        .unwrap();
    fs::create_dir(scene.join("rgb")).unwrap();
    fs::write(scene.join("rgb/000008.png"), b"not a png").unwrap();
    let loaded = load_scene(root_of(&scene)).unwrap();
    let frame = loaded.frame(8).unwrap();
    let err = frame.depth_m().unwrap_err();
    assert!(matches!(err, BopError::ImageFormat { .. }), "{err}");
    let err = frame.rgb().unwrap_err();
    assert!(
        matches!(&err, BopError::Image { path, .. } if path.ends_with("rgb/000008.png")),
        "{err}"
    );
}

#[test]
fn missing_models_folder_and_unknown_ids() {
    let tmp = TempDir::new().unwrap();
    let err = Dataset::open(tmp.path()).unwrap_err();
    assert!(
        matches!(&err, BopError::MissingFile { path } if path.ends_with("models")),
        "{err}"
    );

    let (_tmp, scene) = tiny_dataset(IDENTITY_GT);
    let dataset = Dataset::open(root_of(&scene)).unwrap();
    assert!(matches!(
        dataset.split("test").unwrap().scene(7),
        Err(BopError::MissingFile { .. })
    ));
    assert!(matches!(
        dataset.model(3),
        Err(BopError::MissingFile { .. })
    ));
    assert!(matches!(
        dataset.models_info(),
        Err(BopError::MissingFile { .. })
    ));
    let scene = dataset.split("test").unwrap().scene(1).unwrap();
    assert!(matches!(scene.frame(9), Err(BopError::MissingEntry { .. })));
}
