//! `manifest.json`, written beside `samples.csv` of a folder of NOCS crops:
//! what the crops were made from. `python/training` copies it into the
//! net it trains (the `gs2pose.training_data` metadata key), so that a
//! shipped net can show it saw the object models only, and a net that saw
//! real annotated frames says which ones: scores on those frames are not
//! valid for it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bop::FrameId;
use serde::Serialize;

use crate::error::{Result, SynthError};
use crate::nocs_data::{NocsDataConfig, NocsDataSummary, RealNocsConfig};
use crate::randomise::{CropBackground, CropRandomisation};

/// The file name, in the crops folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// The contents of `manifest.json`: `source` (`"models"` or `"dataset"`)
/// and its own fields, then the fields both kinds share.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NocsDataManifest {
    #[serde(flatten)]
    pub source: NocsDataSource,
    /// The meshes (and `models_info.json`) that gave the masks and NOCS targets.
    pub models_dir: PathBuf,
    /// The objects crops were asked for.
    pub object_ids: Vec<u32>,
    /// Crops written per object id.
    pub samples: BTreeMap<u32, usize>,
    /// Crops written in all (the rows of `samples.csv`).
    pub total_samples: usize,
    /// Frames rendered (synthetic) or read (real).
    pub frames: usize,
    /// Side of the square crops, pixels.
    pub size: u32,
    pub crop_scale: f64,
    pub min_visib_fract: f64,
    pub seed: u64,
    /// The version of the crates that wrote the crops (one version for the
    /// whole workspace, so also the `gs2pose` binary's).
    pub gs2pose_version: String,
    /// The command line that wrote the folder, shell-quoted.
    pub command: String,
}

/// Where the crops come from.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "source", rename_all = "lowercase")]
pub enum NocsDataSource {
    /// Synthetic frames of the meshes alone.
    Models {
        /// Crops asked for per object (fewer where the frame budget ran out).
        samples_per_object: usize,
        light_variation: f32,
        randomisation: RandomisationSettings,
    },
    /// Real annotated frames of a BOP dataset, at their ground-truth poses.
    Dataset {
        dataset_dir: PathBuf,
        split: String,
        copies: usize,
        /// The frames that gave at least one crop: a net trained on them
        /// must not be scored on them.
        frames_used: Vec<FrameId>,
    },
}

/// How the synthetic crops were randomised: `settings` are exact, and
/// `enabled`, `strength` and `background` say the same briefly.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RandomisationSettings {
    pub enabled: bool,
    /// The factor on the default probabilities (0 when off).
    pub strength: f64,
    pub background: CropBackground,
    pub settings: CropRandomisation,
}

/// The crop settings both kinds of manifest record.
struct Crops {
    size: u32,
    crop_scale: f64,
    min_visib_fract: f64,
    seed: u64,
}

impl NocsDataManifest {
    /// The manifest of [`generate_nocs_data`](crate::generate_nocs_data)'s
    /// `summary` under `config`, whose randomisation is the defaults scaled
    /// by `randomise_strength` (0: off).
    pub fn synthetic(config: &NocsDataConfig, randomise_strength: f64, summary: &NocsDataSummary, command: String) -> Self {
        let randomisation = RandomisationSettings {
            enabled: randomise_strength > 0.0,
            strength: randomise_strength,
            background: config.randomise.background,
            settings: config.randomise.clone(),
        };
        let source = NocsDataSource::Models { samples_per_object: config.samples_per_object, light_variation: config.scene.light_variation, randomisation };
        let crops = Crops { size: config.size, crop_scale: config.crop_scale, min_visib_fract: config.min_visib_fract, seed: config.scene.seed };
        Self::of(source, config.scene.models_dir.clone(), summary.samples.keys().copied().collect(), summary, crops, command)
    }

    /// The manifest of [`generate_real_nocs_data`](crate::generate_real_nocs_data)'s
    /// `summary` on the dataset at `dataset_dir` under `config`.
    pub fn real(dataset_dir: &Path, config: &RealNocsConfig, summary: &NocsDataSummary, command: String) -> Self {
        let source = NocsDataSource::Dataset { dataset_dir: dataset_dir.to_path_buf(), split: config.split.clone(), copies: config.copies, frames_used: summary.frames_used.clone() };
        let models_dir = config.models_dir.clone().unwrap_or_else(|| dataset_dir.join("models"));
        // Every annotated object when none was named: those that gave crops.
        let object_ids = if config.objects.is_empty() { summary.samples.keys().copied().collect() } else { config.objects.clone() };
        let crops = Crops { size: config.size, crop_scale: config.crop_scale, min_visib_fract: config.min_visib_fract, seed: config.seed };
        Self::of(source, models_dir, object_ids, summary, crops, command)
    }

    fn of(source: NocsDataSource, models_dir: PathBuf, object_ids: Vec<u32>, summary: &NocsDataSummary, crops: Crops, command: String) -> Self {
        Self {
            source,
            models_dir,
            object_ids,
            samples: summary.samples.clone(),
            total_samples: summary.samples.values().sum(),
            frames: summary.frames,
            size: crops.size,
            crop_scale: crops.crop_scale,
            min_visib_fract: crops.min_visib_fract,
            seed: crops.seed,
            gs2pose_version: env!("CARGO_PKG_VERSION").into(),
            command,
        }
    }

    /// Writes `out_dir/manifest.json`; returns its path.
    pub fn write(&self, out_dir: &Path) -> Result<PathBuf> {
        let path = out_dir.join(MANIFEST_FILE);
        let text = serde_json::to_string_pretty(self).map_err(|source| SynthError::Json { path: path.clone(), source })?;
        std::fs::write(&path, text + "\n").map_err(|e| SynthError::io(&path, e))?;
        Ok(path)
    }
}
