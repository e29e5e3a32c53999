//! The layout of a BOP dataset folder:
//!
//! ```text
//! ROOT/models/obj_000001.ply, models_info.json
//! ROOT/models_eval/...            (optional)
//! ROOT/camera.json                (optional)
//! ROOT/test_targets_bop19.json    (optional)
//! ROOT/<split>/<scene_id:06>/...  (test, train, train_pbr, val, ...)
//! ```
//!
//! Opening lists folders and reads `camera.json`; everything else is read
//! when asked for.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lie::{Camera, Intrinsics};
use serde::Deserialize;

use crate::error::{BopError, Result};
use crate::json::read_json;
use crate::mesh::Mesh;
use crate::models_info::{read_models_info, ModelInfo};
use crate::scene::Scene;

/// The dataset-wide camera of `camera.json`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DatasetCamera {
    pub camera: Camera,
    /// Depth PNG value · `depth_scale` = millimetres.
    pub depth_scale: f64,
}

/// One line of `test_targets_bop19.json`: the number of instances of an
/// object to be found in an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub struct Target {
    pub scene_id: u32,
    pub im_id: u32,
    pub obj_id: u32,
    pub inst_count: u32,
}

/// A BOP dataset folder.
#[derive(Clone, Debug)]
pub struct Dataset {
    root: PathBuf,
    camera: Option<DatasetCamera>,
    splits: Vec<String>,
}

impl Dataset {
    /// Opens a dataset folder; `models/` must exist.
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let models = root.join("models");
        if !models.is_dir() {
            return Err(BopError::MissingFile { path: models });
        }
        let camera_path = root.join("camera.json");
        let camera = camera_path
            .is_file()
            .then(|| read_dataset_camera(&camera_path))
            .transpose()?;
        let mut splits = Vec::new();
        for entry in list_dir(&root)? {
            let name = entry
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default();
            if entry.is_dir() && !name.starts_with("models") && !scene_ids(&entry)?.is_empty() {
                splits.push(name.to_owned());
            }
        }
        splits.sort();
        Ok(Self {
            root,
            camera,
            splits,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The camera of `camera.json`, if the dataset has one.
    pub fn camera(&self) -> Option<&DatasetCamera> {
        self.camera.as_ref()
    }

    /// Names of the split folders (those holding numbered scene folders), sorted.
    pub fn split_names(&self) -> &[String] {
        &self.splits
    }

    /// A split by folder name, e.g. `"test"`.
    pub fn split(&self, name: &str) -> Result<Split> {
        let dir = self.root.join(name);
        if !self.splits.iter().any(|s| s == name) {
            return Err(BopError::MissingFile { path: dir });
        }
        let scene_ids = scene_ids(&dir)?;
        Ok(Split {
            name: name.to_owned(),
            dir,
            scene_ids,
            camera: self.camera,
        })
    }

    /// `models/models_info.json`, keyed by object id.
    pub fn models_info(&self) -> Result<BTreeMap<u32, ModelInfo>> {
        read_models_info(&self.root.join("models").join("models_info.json"))
    }

    /// The full model `models/obj_{obj_id:06}.ply` (what rendering uses).
    pub fn model(&self, obj_id: u32) -> Result<Mesh> {
        Mesh::from_ply(&self.model_path("models", obj_id))
    }

    /// The evaluation model `models_eval/obj_{obj_id:06}.ply` (what the
    /// BOP metrics use: vertices spread evenly over the surface).
    pub fn eval_model(&self, obj_id: u32) -> Result<Mesh> {
        Mesh::from_ply(&self.model_path("models_eval", obj_id))
    }

    fn model_path(&self, folder: &str, obj_id: u32) -> PathBuf {
        self.root.join(folder).join(format!("obj_{obj_id:06}.ply"))
    }

    /// The BOP19 test targets, `test_targets_bop19.json`.
    pub fn targets_bop19(&self) -> Result<Vec<Target>> {
        read_targets(&self.root.join("test_targets_bop19.json"))
    }
}

/// A targets file of the `test_targets_bop19.json` shape, at any path.
pub fn read_targets(path: &Path) -> Result<Vec<Target>> {
    read_json(path)
}

/// A split folder such as `test/`: numbered scenes.
#[derive(Clone, Debug)]
pub struct Split {
    name: String,
    dir: PathBuf,
    scene_ids: Vec<u32>,
    camera: Option<DatasetCamera>,
}

impl Split {
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The scene ids, ascending.
    pub fn scene_ids(&self) -> &[u32] {
        &self.scene_ids
    }

    /// Reads a scene's cameras and ground truth (not its images).
    pub fn scene(&self, scene_id: u32) -> Result<Scene> {
        let dir = self.dir.join(format!("{scene_id:06}"));
        if !self.scene_ids.contains(&scene_id) {
            return Err(BopError::MissingFile { path: dir });
        }
        Scene::load(
            scene_id,
            dir,
            self.camera.map(|c| (c.camera.width, c.camera.height)),
        )
    }

    /// All scenes in id order, each read when the iterator reaches it.
    pub fn scenes(&self) -> impl Iterator<Item = Result<Scene>> + '_ {
        self.scene_ids.iter().map(|&id| self.scene(id))
    }
}

#[derive(Deserialize)]
struct RawDatasetCamera {
    cx: f64,
    cy: f64,
    fx: f64,
    fy: f64,
    width: u32,
    height: u32,
    depth_scale: f64,
}

fn read_dataset_camera(path: &Path) -> Result<DatasetCamera> {
    let raw: RawDatasetCamera = read_json(path)?;
    let intrinsics =
        Intrinsics::new(raw.fx, raw.fy, raw.cx, raw.cy).map_err(|source| BopError::Geometry {
            path: path.into(),
            key: "fx, fy, cx, cy".into(),
            source,
        })?;
    Ok(DatasetCamera {
        camera: Camera::new(intrinsics, raw.width, raw.height),
        depth_scale: raw.depth_scale,
    })
}

fn list_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| BopError::io(dir, e))?;
    entries
        .map(|e| e.map(|e| e.path()).map_err(|e| BopError::io(dir, e)))
        .collect()
}

/// Sub-folders named by a number are scenes.
fn scene_ids(dir: &Path) -> Result<Vec<u32>> {
    let mut ids: Vec<u32> = list_dir(dir)?
        .iter()
        .filter(|p| p.is_dir())
        .filter_map(|p| p.file_name()?.to_str()?.parse().ok())
        .collect();
    ids.sort_unstable();
    Ok(ids)
}
