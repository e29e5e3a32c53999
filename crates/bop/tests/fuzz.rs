//! Fuzzed readers of BOP files: mutations of the shipped LM-O files (and of
//! small files written here where none ships) must give an error that
//! names the file, never a panic. See `testdata::fuzz` for the mutations,
//! the case count and the longer run.

use std::path::{Path, PathBuf};

use bop::{Dataset, ResultRow};
use lie::{Se3, So3, Vector3};
use proptest::prelude::*;
use testdata::fuzz::{config, edits, mutate};

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/lmo")
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Fails the case unless `outcome` is Ok or an error naming `path`.
fn names_the_file<T, E: std::fmt::Display>(outcome: Result<T, E>, path: &Path) -> Result<(), TestCaseError> {
    if let Err(e) = outcome {
        let message = e.to_string();
        prop_assert!(message.contains(&*path.to_string_lossy()), "the error does not name {}: {message}", path.display());
    }
    Ok(())
}

/// A copy of the shipped LM-O split (metadata, the two frames' images)
/// with `name` (relative to the split root) replaced by `bytes`.
fn split_with(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let root = dir.join("lmo");
    if !root.exists() {
        copy_tree(&assets(), &root, &["models", "models_eval/obj_"]);
        std::fs::create_dir_all(root.join("models")).unwrap();
        std::fs::copy(assets().join("models/models_info.json"), root.join("models/models_info.json")).unwrap();
    }
    let path = root.join(name);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Copies `from` to `to`, leaving out paths that contain any of `skip`.
fn copy_tree(from: &Path, to: &Path, skip: &[&str]) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let rel = entry.path();
        if skip.iter().any(|s| rel.to_string_lossy().contains(&format!("lmo/{s}"))) {
            continue;
        }
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target, skip);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Opens the split and reads everything a run reads of each frame.
fn read_split(root: &Path) -> bop::Result<()> {
    let dataset = Dataset::open(root)?;
    dataset.models_info()?;
    dataset.targets_bop19()?;
    let split = dataset.split("test")?;
    for scene in split.scenes() {
        let scene = scene?;
        for frame in scene.frames() {
            frame.camera()?;
            frame.rgb()?;
            for i in 0..frame.gt.len() {
                frame.mask_visib(i)?;
            }
            match frame.depth_m() {
                Ok(_) | Err(bop::BopError::MissingFile { .. }) => {}
                Err(e) => return Err(e),
            }
        }
    }
    Ok(())
}

/// The scene's metadata files, the dataset's, and a mask and an RGB image.
const SPLIT_FILES: &[&str] = &[
    "test/000002/scene_gt.json",
    "test/000002/scene_camera.json",
    "test/000002/scene_gt_info.json",
    "camera.json",
    "test_targets_bop19.json",
    "models/models_info.json",
    "test/000002/mask_visib/000402_000000.png",
    "test/000002/rgb/000402.png",
];

proptest! {
    #![proptest_config(config())]

    #[test]
    fn split_files(file in 0..SPLIT_FILES.len(), edits in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let name = SPLIT_FILES[file];
        let path = split_with(dir.path(), name, &mutate(&read(&assets().join(name)), &edits));
        names_the_file(read_split(&dir.path().join("lmo")), &path)?;
    }

    #[test]
    fn depth_png(edits in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let depth = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(640, 480, |x, y| image::Luma([((x * 7 + y * 3) % 4000) as u16]));
        let seed_path = dir.path().join("seed.png");
        depth.save(&seed_path).unwrap();
        let path = split_with(dir.path(), "test/000002/depth/000402.png", &mutate(&read(&seed_path), &edits));
        names_the_file(read_split(&dir.path().join("lmo")), &path)?;
    }

    #[test]
    fn mesh_ply(binary in any::<bool>(), edits in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let seed = if binary { read(&assets().join("models_eval/obj_000001.ply")) } else { ASCII_PLY.as_bytes().to_vec() };
        let path = dir.path().join("obj_000001.ply");
        std::fs::write(&path, mutate(&seed, &edits)).unwrap();
        names_the_file(bop::Mesh::from_ply(&path), &path)?;
    }

    #[test]
    fn results_csv(edits in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("method_lmo-test.csv");
        let rows: Vec<ResultRow> = (0..3)
            .map(|i| ResultRow {
                scene_id: 2,
                im_id: 402 + i,
                obj_id: 1 + i,
                score: 0.5,
                cam_from_obj: Se3::new(So3::exp(&Vector3::new(0.1, 0.2, f64::from(i))), Vector3::new(0.01, -0.02, 0.6)),
                time_s: Some(1.5),
            })
            .collect();
        bop::write_results(&path, &rows).unwrap();
        std::fs::write(&path, mutate(&read(&path), &edits)).unwrap();
        names_the_file(bop::read_results(&path), &path)?;
        // The lenient reader fails a file only where `read_results` does, or never.
        match bop::read_results_lenient(&path) {
            Ok((good, bad)) => {
                prop_assert!(bad.iter().all(|b| b.error.to_string().contains(&*path.to_string_lossy())));
                if bad.is_empty() {
                    prop_assert_eq!(good, bop::read_results(&path).unwrap());
                }
            }
            Err(e) => names_the_file::<(), _>(Err(e), &path)?,
        }
    }
}

/// A tetrahedron as BOP's ASCII PLY with normals and colours.
const ASCII_PLY: &str = "ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
property float nx
property float ny
property float nz
property uchar red
property uchar green
property uchar blue
element face 4
property list uchar int vertex_indices
end_header
0 0 0 0 0 -1 255 0 0
50 0 0 1 0 0 0 255 0
0 50 0 0 1 0 0 0 255
0 0 50 0 0 1 255 255 255
3 0 2 1
3 0 1 3
3 0 3 2
3 1 2 3
";
