//! The 3DGS models of a dataset's objects: `obj_XXXXXX.ply` files (INRIA
//! layout) in one directory, loaded on first use, converted to metres, put
//! on the GPU and indexed for GS-ICP's ray casting, once per run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use icp::{GaussianRaycaster, HitRule};
use render::{GpuContext, GpuModel};
use splat::GaussianModel;

use crate::error::{PipelineError, Result};

/// GS-ICP's hit rule for reconstructed models. Reconstructions are made of
/// many faint, overlapping Gaussians (the shipped LM-O ape: median opacity
/// 0.07, 2.5 % above 0.3), so `icp`'s default threshold of 0.3 leaves a
/// sparse, blob-like source cloud and ICP slid into wrong rotations (17°,
/// 31°, 116° from 8–10° starts on synthetic RGB-D); at 0.05 it registers
/// them to 0.3–0.7° and ≈2 mm (the kσ front bias).
pub const ICP_HIT_RULE: HitRule = HitRule::FirstOpaque { k_sigma: 1.0, min_opacity: 0.05 };

/// The length unit a model file is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelUnits {
    /// BOP's unit, and what `gs2pose reconstruct` writes.
    Millimetres,
    Metres,
}

impl ModelUnits {
    fn metres_per_unit(self) -> f32 {
        match self {
            Self::Millimetres => 1e-3,
            Self::Metres => 1.0,
        }
    }
}

impl std::str::FromStr for ModelUnits {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mm" => Ok(Self::Millimetres),
            "m" => Ok(Self::Metres),
            other => Err(format!("model units must be `mm` or `m`, got `{other}`")),
        }
    }
}

/// One object's model, ready for every stage.
pub struct ObjectModel {
    pub obj_id: u32,
    pub path: PathBuf,
    /// In metres.
    pub host: GaussianModel,
    pub gpu: GpuModel,
    pub raycaster: GaussianRaycaster,
}

impl ObjectModel {
    /// Loads `path` (in `units`) as the model of `obj_id`.
    pub fn load(ctx: &GpuContext, obj_id: u32, path: &Path, units: ModelUnits) -> Result<Self> {
        if !path.is_file() {
            return Err(PipelineError::MissingModel { obj_id, path: path.into() });
        }
        let model_error = |source| PipelineError::Model { obj_id, path: path.into(), source };
        let host = GaussianModel::load_ply(path).map_err(model_error)?.rescaled(units.metres_per_unit());
        host.validate().map_err(model_error)?;
        Self::from_host(ctx, obj_id, path.into(), host)
    }

    /// A model already in memory (metres); `path` only names it in errors.
    pub fn from_host(ctx: &GpuContext, obj_id: u32, path: PathBuf, host: GaussianModel) -> Result<Self> {
        let unusable = |reason: String| PipelineError::UnusableModel { obj_id, path: path.clone(), reason };
        if host.is_empty() {
            return Err(unusable("it holds no Gaussian".into()));
        }
        let raycaster = GaussianRaycaster::new(&host, ICP_HIT_RULE).map_err(|e| unusable(e.to_string()))?;
        let gpu = GpuModel::upload(ctx, &host)?;
        Ok(Self { obj_id, path, host, gpu, raycaster })
    }
}

/// The models of a directory, loaded on demand and kept.
pub struct ModelLibrary {
    dir: PathBuf,
    units: ModelUnits,
    loaded: BTreeMap<u32, ObjectModel>,
}

impl ModelLibrary {
    pub fn new(dir: impl Into<PathBuf>, units: ModelUnits) -> Self {
        Self { dir: dir.into(), units, loaded: BTreeMap::new() }
    }

    /// Where the model of `obj_id` is looked for.
    pub fn path(&self, obj_id: u32) -> PathBuf {
        self.dir.join(format!("obj_{obj_id:06}.ply"))
    }

    /// The model of `obj_id`, loaded at the first call.
    pub fn get(&mut self, ctx: &GpuContext, obj_id: u32) -> Result<&ObjectModel> {
        if !self.loaded.contains_key(&obj_id) {
            let model = ObjectModel::load(ctx, obj_id, &self.path(obj_id), self.units)?;
            self.loaded.insert(obj_id, model);
        }
        Ok(&self.loaded[&obj_id])
    }
}
