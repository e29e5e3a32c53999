//! Loading the BOP models a job needs, with errors that say which object
//! and which file is wrong.

use std::collections::BTreeMap;
use std::path::Path;

use bop::ModelInfo;

use crate::error::{Result, SynthError};
use crate::raster::Model;

/// The path of object `obj_id` in a BOP `models/` folder.
pub fn model_path(models_dir: &Path, obj_id: u32) -> std::path::PathBuf {
    models_dir.join(format!("obj_{obj_id:06}.ply"))
}

/// `models_dir/models_info.json`, keyed by object id.
pub fn models_info(models_dir: &Path) -> Result<BTreeMap<u32, ModelInfo>> {
    Ok(bop::read_models_info(&models_dir.join("models_info.json"))?)
}

/// Copies the meshes of `obj_ids` and their `models_info.json` entries (as
/// they are, symmetries included) from the models folder `from` into `to`:
/// a small dataset's models taken from a full one.
pub fn copy_models(from: &Path, obj_ids: &[u32], to: &Path) -> Result<()> {
    let info_path = from.join("models_info.json");
    let info: serde_json::Map<String, serde_json::Value> = bop::read_json(&info_path)?;
    std::fs::create_dir_all(to).map_err(|e| SynthError::io(to, e))?;
    let mut kept = serde_json::Map::new();
    for &obj_id in obj_ids {
        let entry = info.get(&obj_id.to_string()).ok_or_else(|| SynthError::UnknownObject { obj_id, models_info: info_path.clone() })?;
        kept.insert(obj_id.to_string(), entry.clone());
        let source = model_path(from, obj_id);
        if !source.is_file() {
            return Err(SynthError::MissingModel { obj_id, path: source });
        }
        let target = model_path(to, obj_id);
        std::fs::copy(&source, &target).map_err(|e| SynthError::io(&target, e))?;
    }
    let out = to.join("models_info.json");
    let text = serde_json::to_string_pretty(&kept).map_err(|source| SynthError::Json { path: out.clone(), source })?;
    std::fs::write(&out, text).map_err(|e| SynthError::io(&out, e))
}

/// Loads each of `obj_ids` once; every id must be listed in `info` and
/// have its PLY file.
pub fn load_models(models_dir: &Path, info: &BTreeMap<u32, ModelInfo>, obj_ids: impl IntoIterator<Item = u32>) -> Result<BTreeMap<u32, Model>> {
    let mut models = BTreeMap::new();
    for obj_id in obj_ids {
        if models.contains_key(&obj_id) {
            continue;
        }
        if !info.contains_key(&obj_id) {
            return Err(SynthError::UnknownObject { obj_id, models_info: models_dir.join("models_info.json") });
        }
        let path = model_path(models_dir, obj_id);
        if !path.is_file() {
            return Err(SynthError::MissingModel { obj_id, path });
        }
        models.insert(obj_id, Model::load(&path)?);
    }
    Ok(models)
}
