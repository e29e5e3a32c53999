//! Pose-Unet inference through ONNX Runtime (loaded at run time from the
//! `onnxruntime` Python wheel, because ort's download build fails here).
//!
//! The model contract, written by `python/training` when it exports:
//! - input `image`: f32 `[1, 4, S, S]`, channels R, G, B normalised as
//!   `(srgb − mean)/std` with sRGB in [0, 1], then the mask (1 inside, 0 out);
//! - input `obj_index`: i64 `[1]`, the object's position in `gs2pose.object_ids`;
//! - output `nocs`: f32 `[1, 3, S, S]`, NOCS values in [0, 1];
//! - output `confidence` (optional): f32 `[1, 1, S, S]`, probabilities;
//! - the metadata keys `META_*` below, values as strings (JSON where noted);
//!   all are required but the provenance keys [`META_TRAINING_DATA`] and
//!   [`META_TRAINING_COMMAND`], which models exported before them lack.
//!
//! Provenance: `gs2pose.training_data` is a JSON object
//! `{"data": [manifest, …], "crops_used": N, "object_ids": […]}`, one
//! manifest per training folder: the `manifest.json` that `gs2pose
//! nocs-data` wrote there (`synth::NocsDataManifest`: `"source": "models"`
//! for crops of the object models, `"dataset"` for crops of real annotated
//! frames, listed in its `frames_used`), or `{"source": "unknown", "path":
//! …}` for a folder without one. A net whose data has a `"dataset"`
//! manifest must not be scored on those frames. `gs2pose.training_command`
//! is the training command line. Either may be `"unknown"` (an export with
//! `--allow-unknown-provenance` of a checkpoint that lacks it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::Vector3;
use ort::environment::Environment;
use ort::session::Session;
use ort::value::Tensor;

use crate::error::{CoarseError, Result};
use crate::nocs::{CropWindow, NocsBox, NocsImage};

/// Always `"pose-unet-nocs/1"`: the contract above.
pub const META_FORMAT: &str = "gs2pose.format";
pub const FORMAT_VERSION: &str = "pose-unet-nocs/1";
/// Side S of the square input, pixels (decimal integer).
pub const META_INPUT_SIZE: &str = "gs2pose.input_size";
/// JSON array of BOP object ids; `obj_index` indexes it.
pub const META_OBJECT_IDS: &str = "gs2pose.object_ids";
/// JSON arrays of 3 floats: per-channel mean and std of the RGB normalisation.
pub const META_RGB_MEAN: &str = "gs2pose.rgb_mean";
pub const META_RGB_STD: &str = "gs2pose.rgb_std";
/// Crop side over the larger side of the object's box (decimal float), as in training.
pub const META_CROP_SCALE: &str = "gs2pose.crop_scale";
/// JSON object `{"<obj_id>": [[min_x, min_y, min_z], [max_x, max_y, max_z]]}`,
/// metres: the box each object's NOCS values are normalised to.
pub const META_NOCS_BOXES: &str = "gs2pose.nocs_boxes_m";

/// JSON object: what the net was trained on (see the module docs). Optional.
pub const META_TRAINING_DATA: &str = "gs2pose.training_data";
/// The command line that trained the net. Optional.
pub const META_TRAINING_COMMAND: &str = "gs2pose.training_command";

const INPUT_IMAGE: &str = "image";
const INPUT_OBJ_INDEX: &str = "obj_index";
const OUTPUT_NOCS: &str = "nocs";
const OUTPUT_CONFIDENCE: &str = "confidence";

/// The net's NOCS image of one crop, and the crop of the mask it was given.
#[derive(Clone, Debug, PartialEq)]
pub struct NocsPrediction {
    /// In crop pixels, with the crop-to-frame mapping.
    pub nocs: NocsImage,
    /// The frame mask resampled onto the crop.
    pub mask: bop::Mask,
}

/// What a net's [`META_TRAINING_DATA`] says it learned from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainingSource {
    /// Crops of the object models alone: every manifest says `"models"`.
    ModelsOnly,
    /// Some crops came from real annotated frames: a manifest says
    /// `"dataset"`; `frames` counts the `frames_used` of such manifests.
    RealFrames { frames: usize },
    /// The key is missing, `"unknown"` or unreadable, or a training folder
    /// had no manifest.
    Unknown,
}

impl TrainingSource {
    /// The source a [`META_TRAINING_DATA`] value (`None`: absent) tells.
    pub fn of(training_data: Option<&str>) -> Self {
        let Some(value) = training_data.and_then(|text| serde_json::from_str::<serde_json::Value>(text).ok()) else { return Self::Unknown };
        let Some(folders) = value.get("data").and_then(|d| d.as_array()).filter(|d| !d.is_empty()) else { return Self::Unknown };
        fn source(folder: &serde_json::Value) -> Option<&str> {
            folder.get("source")?.as_str()
        }
        let real: Vec<&serde_json::Value> = folders.iter().filter(|f| source(f) == Some("dataset")).collect();
        if !real.is_empty() {
            let frames = real.iter().filter_map(|f| f.get("frames_used")?.as_array().map(Vec::len)).sum();
            Self::RealFrames { frames }
        } else if folders.iter().all(|f| source(f) == Some("models")) {
            Self::ModelsOnly
        } else {
            Self::Unknown
        }
    }
}

/// A loaded Pose-Unet.
pub struct PoseNet {
    path: PathBuf,
    session: Session,
    input_size: u32,
    object_ids: Vec<u32>,
    rgb_mean: [f32; 3],
    rgb_std: [f32; 3],
    crop_scale: f64,
    nocs_boxes: BTreeMap<u32, NocsBox>,
    has_confidence: bool,
    training_data: Option<String>,
    training_command: Option<String>,
}

impl std::fmt::Debug for PoseNet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseNet").field("path", &self.path).field("input_size", &self.input_size).field("object_ids", &self.object_ids).finish_non_exhaustive()
    }
}

impl PoseNet {
    /// Loads the model at `path` and checks its inputs, outputs and metadata.
    pub fn load(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(CoarseError::ModelMissing { path: path.into() });
        }
        let env = environment()?;
        let corrupt = |reason: String| CoarseError::ModelCorrupt { path: path.into(), reason };
        let session = Session::builder(&env)
            .map_err(|e| corrupt(e.to_string()))?
            .commit_from_file(path)
            .map_err(|e| corrupt(e.to_string()))?;
        for name in [INPUT_IMAGE, INPUT_OBJ_INDEX] {
            if !session.inputs().iter().any(|o| o.name() == name) {
                return Err(corrupt(format!("it has no input `{name}`")));
            }
        }
        if !session.outputs().iter().any(|o| o.name() == OUTPUT_NOCS) {
            return Err(corrupt(format!("it has no output `{OUTPUT_NOCS}`")));
        }
        let has_confidence = session.outputs().iter().any(|o| o.name() == OUTPUT_CONFIDENCE);

        let metadata = session.metadata().map_err(|e| corrupt(e.to_string()))?;
        let meta = |key: &'static str| metadata.custom(key).ok_or_else(|| CoarseError::ModelMetadata { path: path.into(), key, reason: "missing".into() });
        let bad = |key: &'static str, reason: String| CoarseError::ModelMetadata { path: path.into(), key, reason };
        let format = meta(META_FORMAT)?;
        if format != FORMAT_VERSION {
            return Err(bad(META_FORMAT, format!("is `{format}`, this code reads `{FORMAT_VERSION}`")));
        }
        let input_size: u32 = parse(&meta(META_INPUT_SIZE)?).map_err(|e| bad(META_INPUT_SIZE, e))?;
        if input_size == 0 {
            return Err(bad(META_INPUT_SIZE, "must be positive".into()));
        }
        let object_ids: Vec<u32> = parse(&meta(META_OBJECT_IDS)?).map_err(|e| bad(META_OBJECT_IDS, e))?;
        let rgb_mean: [f32; 3] = parse(&meta(META_RGB_MEAN)?).map_err(|e| bad(META_RGB_MEAN, e))?;
        let rgb_std: [f32; 3] = parse(&meta(META_RGB_STD)?).map_err(|e| bad(META_RGB_STD, e))?;
        if !rgb_std.iter().all(|&s| s > 0.0) {
            return Err(bad(META_RGB_STD, format!("{rgb_std:?} must be positive")));
        }
        let crop_scale: f64 = parse(&meta(META_CROP_SCALE)?).map_err(|e| bad(META_CROP_SCALE, e))?;
        if !(crop_scale.is_finite() && crop_scale > 0.0) {
            return Err(bad(META_CROP_SCALE, format!("{crop_scale} must be positive")));
        }
        let raw_boxes: BTreeMap<u32, [[f64; 3]; 2]> = parse(&meta(META_NOCS_BOXES)?).map_err(|e| bad(META_NOCS_BOXES, e))?;
        let nocs_boxes = raw_boxes
            .into_iter()
            .map(|(id, [lo, hi])| Ok((id, NocsBox::new(Vector3::from(lo), Vector3::from(hi)).map_err(|e| bad(META_NOCS_BOXES, format!("object {id}: {e}")))?)))
            .collect::<Result<BTreeMap<_, _>>>()?;
        let training_data = metadata.custom(META_TRAINING_DATA);
        let training_command = metadata.custom(META_TRAINING_COMMAND);
        drop(metadata);
        Ok(Self { path: path.into(), session, input_size, object_ids, rgb_mean, rgb_std, crop_scale, nocs_boxes, has_confidence, training_data, training_command })
    }

    /// The ONNX file it was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// [`META_TRAINING_DATA`] as stored (JSON, or `"unknown"`); `None` for
    /// a model exported without it.
    pub fn training_data(&self) -> Option<&str> {
        self.training_data.as_deref()
    }

    /// [`META_TRAINING_COMMAND`] as stored; `None` for a model exported without it.
    pub fn training_command(&self) -> Option<&str> {
        self.training_command.as_deref()
    }

    /// Whether [`Self::training_data`] shows real frames among the training crops.
    pub fn training_source(&self) -> TrainingSource {
        TrainingSource::of(self.training_data())
    }

    /// Side of the square input, pixels.
    pub fn input_size(&self) -> u32 {
        self.input_size
    }

    /// BOP ids of the objects the net knows.
    pub fn object_ids(&self) -> &[u32] {
        &self.object_ids
    }

    /// The box the net's NOCS values of `obj_id` are normalised to, if the
    /// export recorded one.
    pub fn nocs_box(&self, obj_id: u32) -> Option<&NocsBox> {
        self.nocs_boxes.get(&obj_id)
    }

    /// The square window the net sees for an object box ([`CropWindow::around_box`]).
    pub fn crop_window(&self, bbox: &bop::BBox) -> CropWindow {
        CropWindow::around_box(bbox, self.crop_scale, self.input_size)
    }

    /// NOCS image of object `obj_id` in the window of `bbox` (frame pixels)
    /// of the sRGB frame `rgb` with the object mask `mask` (frame-sized).
    pub fn predict(&mut self, rgb: &image::RgbImage, mask: &bop::Mask, bbox: &bop::BBox, obj_id: u32) -> Result<NocsPrediction> {
        if (mask.width, mask.height) != rgb.dimensions() || mask.inside.len() != (mask.width * mask.height) as usize {
            return Err(CoarseError::ShapeMismatch { what: "mask", expected: format!("{}x{} (the frame)", rgb.width(), rgb.height()), got: format!("{}x{} with {} values", mask.width, mask.height, mask.inside.len()) });
        }
        let obj_index = self.object_ids.iter().position(|&id| id == obj_id).ok_or_else(|| CoarseError::UnknownObject { path: self.path.clone(), obj_id, known: self.object_ids.clone() })?;
        let window = self.crop_window(bbox);
        let s = self.input_size as usize;
        let (input, crop_mask) = self.input_tensor(rgb, mask, &window);

        let failed = |e: ort::Error| CoarseError::Inference { path: self.path.clone(), reason: e.to_string() };
        let image = Tensor::from_array(([1usize, 4, s, s], input)).map_err(failed)?;
        let index = Tensor::from_array(([1usize], vec![obj_index as i64])).map_err(failed)?;
        let path = self.path.clone();
        let failed = |reason: String| CoarseError::Inference { path: path.clone(), reason };
        let outputs = self.session.run(ort::inputs![INPUT_IMAGE => image, INPUT_OBJ_INDEX => index]).map_err(|e| failed(e.to_string()))?;
        let planes = |name: &str, channels: usize| -> Result<Vec<f32>> {
            let value = outputs.get(name).ok_or_else(|| failed(format!("no output `{name}`")))?;
            let (shape, data) = value.try_extract_tensor::<f32>().map_err(|e| failed(format!("`{name}`: {e}")))?;
            let expected = [1, channels as i64, s as i64, s as i64];
            if **shape != expected {
                return Err(failed(format!("`{name}` has shape {:?}, expected {expected:?}", &**shape)));
            }
            Ok(data.to_vec())
        };
        let nocs_planes = planes(OUTPUT_NOCS, 3)?;
        let confidence = if self.has_confidence { Some(planes(OUTPUT_CONFIDENCE, 1)?) } else { None };
        let nocs = (0..s * s).map(|i| [nocs_planes[i], nocs_planes[s * s + i], nocs_planes[2 * s * s + i]]).collect();
        let size = self.input_size;
        Ok(NocsPrediction { nocs: NocsImage { width: size, height: size, nocs, confidence, window }, mask: bop::Mask { width: size, height: size, inside: crop_mask } })
    }

    /// The planar `[4, S, S]` input and the crop's mask: RGB sampled
    /// bilinearly (black outside the frame), the mask by nearest pixel.
    fn input_tensor(&self, rgb: &image::RgbImage, mask: &bop::Mask, window: &CropWindow) -> (Vec<f32>, Vec<bool>) {
        let s = self.input_size as usize;
        let mut input = vec![0.0f32; 4 * s * s];
        let mut crop_mask = vec![false; s * s];
        for j in 0..s {
            for i in 0..s {
                let [u, v] = window.frame_from_crop(i as f64, j as f64);
                let colour = bop::sample_rgb_bilinear(rgb, u, v);
                let k = j * s + i;
                for c in 0..3 {
                    input[c * s * s + k] = (colour[c] - self.rgb_mean[c]) / self.rgb_std[c];
                }
                let (x, y) = (u.round(), v.round());
                let inside = x >= 0.0 && y >= 0.0 && x < f64::from(mask.width) && y < f64::from(mask.height) && mask.get(x as u32, y as u32);
                crop_mask[k] = inside;
                input[3 * s * s + k] = if inside { 1.0 } else { 0.0 };
            }
        }
        (input, crop_mask)
    }
}

fn parse<T: serde::de::DeserializeOwned>(text: &str) -> std::result::Result<T, String> {
    serde_json::from_str(text).map_err(|e| format!("`{text}` does not parse: {e}"))
}

/// The process's one ONNX Runtime environment (ort allows only one),
/// started on first use from the library [`find_runtime_library`] names.
fn environment() -> Result<Environment> {
    static ENVIRONMENT: OnceLock<Result<Environment>> = OnceLock::new();
    ENVIRONMENT
        .get_or_init(|| {
            let library = find_runtime_library()?;
            let load_failed = |reason: String| CoarseError::RuntimeLoad { path: library.clone(), reason };
            ort::init_from(&library).map_err(|e| load_failed(e.to_string()))?.build().map_err(|e| load_failed(e.to_string()))
        })
        .clone()
}

/// Where a host that embeds Python found the runtime (see
/// [`prefer_runtime_library`]).
static PREFERRED_LIBRARY: OnceLock<PathBuf> = OnceLock::new();

/// Names the ONNX Runtime library to load when `ORT_DYLIB_PATH` is unset, in
/// place of asking `python3`: the Python module passes the `onnxruntime` of
/// the interpreter it runs in, which may not be the `python3` on `PATH`.
/// Has no effect once a net was loaded (the runtime starts once) or when
/// called a second time.
pub fn prefer_runtime_library(path: PathBuf) {
    let _ = PREFERRED_LIBRARY.set(path);
}

/// `ORT_DYLIB_PATH` if set, else the library named by
/// [`prefer_runtime_library`], else the library inside the `onnxruntime`
/// Python package that `python3` imports.
pub fn find_runtime_library() -> Result<PathBuf> {
    if let Some(path) = std::env::var_os("ORT_DYLIB_PATH") {
        let path = PathBuf::from(path);
        return if path.is_file() { Ok(path) } else { Err(CoarseError::RuntimeMissing { searched: format!("ORT_DYLIB_PATH={} is not a file", path.display()) }) };
    }
    if let Some(path) = PREFERRED_LIBRARY.get() {
        return Ok(path.clone());
    }
    let output = std::process::Command::new("python3")
        .args(["-c", "import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))"])
        .output()
        .map_err(|e| CoarseError::RuntimeMissing { searched: format!("ORT_DYLIB_PATH is unset and python3 could not be run: {e}") })?;
    if !output.status.success() {
        return Err(CoarseError::RuntimeMissing { searched: "ORT_DYLIB_PATH is unset and python3 cannot import onnxruntime".into() });
    }
    runtime_library_in(Path::new(String::from_utf8_lossy(&output.stdout).trim()))
}

/// The shared library inside an installed `onnxruntime` package (the folder
/// of its `__init__.py`): `capi/libonnxruntime.so.1.31.1`, else the newest
/// `capi/libonnxruntime.so*`.
pub fn runtime_library_in(package_dir: &Path) -> Result<PathBuf> {
    let capi = package_dir.join("capi");
    let preferred = capi.join("libonnxruntime.so.1.31.1");
    if preferred.is_file() {
        return Ok(preferred);
    }
    let mut candidates: Vec<PathBuf> = std::fs::read_dir(&capi)
        .map(|entries| entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("libonnxruntime.so"))).collect())
        .unwrap_or_default();
    candidates.sort();
    candidates.pop().ok_or_else(|| CoarseError::RuntimeMissing { searched: format!("no libonnxruntime.so* in {}", capi.display()) })
}

#[cfg(test)]
mod tests {
    use super::TrainingSource;

    #[test]
    fn one_dataset_manifest_among_the_folders_means_real_frames() {
        let of = |text: &str| TrainingSource::of(Some(text));
        let real = r#"{"data": [{"source": "models"}, {"source": "dataset", "frames_used": [{"scene_id": 2, "im_id": 3}, {"scene_id": 2, "im_id": 4}]}]}"#;
        assert_eq!(of(real), TrainingSource::RealFrames { frames: 2 });
        assert_eq!(of(r#"{"data": [{"source": "models"}, {"source": "models"}]}"#), TrainingSource::ModelsOnly);
        // A folder without a manifest may have held anything.
        assert_eq!(of(r#"{"data": [{"source": "models"}, {"source": "unknown", "path": "/x"}]}"#), TrainingSource::Unknown);
        assert_eq!(of(r#"{"data": []}"#), TrainingSource::Unknown);
        assert_eq!(of("unknown"), TrainingSource::Unknown);
        assert_eq!(TrainingSource::of(None), TrainingSource::Unknown);
    }
}
