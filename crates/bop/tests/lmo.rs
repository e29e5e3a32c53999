//! Reads the whole LM-O copy (`lmo/` of the test data folder) and checks it
//! against facts that do not come from this crate (PLY headers, image sizes,
//! the BOP-computed bounding boxes).

use approx::assert_relative_eq;
use bop::Dataset;
use nalgebra::Vector3;

const LMO_OBJECTS: [u32; 8] = [1, 5, 6, 8, 9, 10, 11, 12];

/// The LM-O copy, or `None` (the test skips) where the data is missing.
#[track_caller]
fn open() -> Option<Dataset> {
    let root = testdata::require("lmo")?;
    Some(Dataset::open(root).expect("LM-O opens"))
}

/// The vertex count written in a PLY header, read as plain text.
fn header_vertex_count(path: &std::path::Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes.windows(10).position(|w| w == b"end_header").unwrap();
    let header = String::from_utf8_lossy(&bytes[..end]);
    let line = header
        .lines()
        .find(|l| l.starts_with("element vertex "))
        .unwrap();
    line["element vertex ".len()..].trim().parse().unwrap()
}

fn vertex_diameter(vertices: &[[f32; 3]]) -> f32 {
    let mut max_sq = 0.0f32;
    for (i, a) in vertices.iter().enumerate() {
        for b in &vertices[i + 1..] {
            let d = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
            max_sq = max_sq.max(d);
        }
    }
    max_sq.sqrt()
}

#[test]
fn layout_and_camera() {
    let Some(dataset) = open() else { return };
    assert_eq!(dataset.split_names(), ["test"]);
    let camera = dataset.camera().expect("camera.json").camera;
    assert_eq!((camera.width, camera.height), (640, 480));
    assert_relative_eq!(camera.intrinsics.fx, 572.4114);
    assert_relative_eq!(camera.intrinsics.cy, 242.04899);
    assert_eq!(dataset.split("test").unwrap().scene_ids(), [2]);
    assert!(dataset.split("train").is_err());
}

#[test]
fn all_models_load_in_metres_with_diameters_matching_models_info() {
    let Some(dataset) = open() else { return };
    let info = dataset.models_info().unwrap();
    assert_eq!(info.keys().copied().collect::<Vec<_>>(), LMO_OBJECTS);
    for obj_id in LMO_OBJECTS {
        let path = dataset.root().join(format!("models/obj_{obj_id:06}.ply"));
        let mesh = dataset.model(obj_id).unwrap();
        assert_eq!(
            mesh.vertices_m.len(),
            header_vertex_count(&path),
            "object {obj_id}"
        );
        assert!(!mesh.triangles.is_empty());
        assert_eq!(
            mesh.normals.as_ref().map(Vec::len),
            Some(mesh.vertices_m.len())
        );
        assert_eq!(
            mesh.colors.as_ref().map(Vec::len),
            Some(mesh.vertices_m.len())
        );

        let diameter_m = f64::from(vertex_diameter(&mesh.vertices_m));
        let listed = info[&obj_id].diameter_m;
        assert!(
            (diameter_m - listed).abs() < 0.01 * listed,
            "object {obj_id}: mesh {diameter_m} m, models_info {listed} m"
        );
        // LM-O objects are a few centimetres to a few decimetres across.
        assert!((0.05..0.5).contains(&listed), "object {obj_id}: {listed} m");

        let min = mesh.vertices_m.iter().fold([f32::MAX; 3], |m, v| {
            [m[0].min(v[0]), m[1].min(v[1]), m[2].min(v[2])]
        });
        for (axis, &found) in min.iter().enumerate() {
            assert!(
                (f64::from(found) - info[&obj_id].min_m[axis]).abs() < 1e-3,
                "object {obj_id} axis {axis}"
            );
        }
    }
    // The first vertex of obj_000001.ply, in metres, and its colour.
    let ape = dataset.model(1).unwrap();
    assert_relative_eq!(ape.vertices_m[0][0], -0.0230565, max_relative = 1e-6);
    assert_eq!(ape.colors.as_ref().unwrap()[0], [148, 57, 57]);
    assert_eq!(
        ape.color_f32(0),
        Some([148.0 / 255.0, 57.0 / 255.0, 57.0 / 255.0])
    );
    assert_relative_eq!(ape.normals.as_ref().unwrap()[0][1], 0.77406);
}

#[test]
fn binary_eval_models_load() {
    let Some(dataset) = open() else { return };
    for obj_id in LMO_OBJECTS {
        let path = dataset.root().join(format!("models_eval/obj_{obj_id:06}.ply"));
        let mesh = dataset.eval_model(obj_id).unwrap();
        assert_eq!(mesh.vertices_m.len(), header_vertex_count(&path));
        assert!(mesh.normals.is_none() && mesh.colors.is_none());
        let max_abs = mesh
            .vertices_m
            .iter()
            .flatten()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(
            max_abs > 0.01 && max_abs < 0.3,
            "object {obj_id}: {max_abs} m"
        );
    }
}

#[test]
fn symmetries_of_eggbox_and_glue() {
    let Some(dataset) = open() else { return };
    let info = dataset.models_info().unwrap();
    for obj_id in [1, 5, 6, 8, 9, 12] {
        assert!(!info[&obj_id].is_symmetric(), "object {obj_id}");
    }
    let eggbox = &info[&10];
    assert_eq!(eggbox.symmetries_discrete.len(), 1);
    assert!(eggbox.symmetries_continuous.is_empty());
    let s = eggbox.symmetries_discrete[0];
    assert_relative_eq!(
        s.translation,
        Vector3::new(0.232611e-3, 0.694388e-3, -0.0792063e-3),
        epsilon = 1e-9
    );
    // A half turn about z: the diagonal is about (-1, -1, 1).
    let r = s.rotation.matrix();
    assert_relative_eq!(
        Vector3::new(r[(0, 0)], r[(1, 1)], r[(2, 2)]),
        Vector3::new(-1.0, -1.0, 1.0),
        epsilon = 1e-3
    );
    assert_relative_eq!(r[(0, 1)], -0.00333777, epsilon = 1e-4);

    let glue = &info[&11];
    assert_eq!(glue.symmetries_discrete.len(), 1);
    assert_relative_eq!(
        glue.symmetries_discrete[0].translation,
        Vector3::new(-0.262139e-3, -0.197966e-3, 0.0321652e-3),
        epsilon = 1e-9
    );
}

#[test]
fn all_frames_have_cameras_and_ground_truth() {
    let Some(dataset) = open() else { return };
    let scene = dataset.split("test").unwrap().scene(2).unwrap();
    assert!(scene.has_gt());
    assert_eq!(scene.frames().len(), 100);
    let instances: usize = scene.frames().iter().map(|f| f.gt.len()).sum();
    assert_eq!(instances, 761);
    for frame in scene.frames() {
        assert_eq!(frame.scene_id, 2);
        assert_relative_eq!(frame.intrinsics.fy, 573.57043);
        assert_eq!(frame.depth_scale, 1.0);
        assert!(frame.cam_from_world.is_none());
        for gt in &frame.gt {
            assert!(LMO_OBJECTS.contains(&gt.obj_id));
            assert!(gt.info.is_some());
            // The objects stand 0.3 to 1.5 m in front of the camera (in millimetres this fails).
            let z = gt.cam_from_obj.translation.z;
            assert!(
                (0.2..2.0).contains(&z),
                "image {} object {}: z = {z} m",
                frame.im_id,
                gt.obj_id
            );
        }
    }
    let first = scene.frame(8).unwrap();
    let ape = first.gt[0];
    assert_eq!(ape.obj_id, 1);
    assert_relative_eq!(
        ape.cam_from_obj.translation,
        Vector3::new(-0.02487779034, -0.01564017889, 1.09718626032),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        ape.cam_from_obj.rotation.matrix()[(0, 1)],
        0.43540977,
        epsilon = 1e-3
    );
    let info = ape.info.unwrap();
    assert_eq!(
        (
            info.bbox_obj.x,
            info.bbox_obj.y,
            info.bbox_obj.width,
            info.bbox_obj.height
        ),
        (292, 218, 33, 39)
    );
    assert_eq!(info.px_count_visib, 718);
    assert_relative_eq!(info.visib_fract, 0.6825095057034221);
    assert!(scene.frame(9).is_err());
}

/// Projecting each model with its ground-truth pose lands on BOP's own
/// `bbox_obj`: checks the pose convention, the units and the intrinsics together.
#[test]
fn ground_truth_projects_onto_bop_bounding_boxes() {
    let Some(dataset) = open() else { return };
    let frame = dataset
        .split("test")
        .unwrap()
        .scene(2)
        .unwrap()
        .frame(8)
        .unwrap()
        .clone();
    let camera = frame.camera().unwrap();
    for gt in &frame.gt {
        let mesh = dataset.eval_model(gt.obj_id).unwrap();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for v in &mesh.vertices_m {
            let p_obj = Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
            let [u, w] = camera
                .intrinsics
                .project(&gt.cam_from_obj.transform(&p_obj));
            lo = [lo[0].min(u), lo[1].min(w)];
            hi = [hi[0].max(u), hi[1].max(w)];
        }
        let b = gt.info.unwrap().bbox_obj;
        let expected = [b.x, b.y, b.x + b.width, b.y + b.height].map(f64::from);
        let found = [lo[0], lo[1], hi[0], hi[1]];
        for (e, f) in expected.iter().zip(found) {
            assert!(
                (e - f).abs() < 3.0,
                "object {}: bbox {expected:?}, projected {found:?}",
                gt.obj_id
            );
        }
    }
}

#[test]
fn rgb_images_load_with_the_camera_size() {
    let Some(dataset) = open() else { return };
    let scene = dataset.split("test").unwrap().scene(2).unwrap();
    for frame in scene.frames() {
        let rgb = frame.rgb().unwrap();
        assert_eq!(rgb.dimensions(), (640, 480), "image {}", frame.im_id);
    }
    // Real photographs: not a constant image.
    let rgb = scene.frame(8).unwrap().rgb().unwrap();
    let first = rgb.get_pixel(0, 0);
    assert!(rgb.pixels().any(|p| p != first));
    // No depth in this copy: a clear missing-file error, not a panic.
    let err = scene.frame(8).unwrap().depth_m().unwrap_err();
    assert!(
        matches!(err, bop::BopError::MissingFile { ref path } if path.ends_with("depth/000008.png")),
        "{err}"
    );
}

#[test]
fn targets() {
    let Some(dataset) = open() else { return };
    let targets = dataset.targets_bop19().unwrap();
    assert_eq!(targets.len(), 728);
    assert_eq!(
        targets[0],
        bop::Target {
            scene_id: 2,
            im_id: 8,
            obj_id: 1,
            inst_count: 1
        }
    );
    assert!(targets
        .iter()
        .all(|t| t.scene_id == 2 && LMO_OBJECTS.contains(&t.obj_id)));
}
