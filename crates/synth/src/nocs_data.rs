//! Training crops for Pose-Unet, cut to the square window the coarse
//! stage's `PoseNet` gives the net, with the object's NOCS image as the
//! target: from synthetic frames made as [`generate`](crate::generate) makes
//! them (LM-O-like poses, clutter, occluders, backgrounds, light;
//! [`generate_nocs_data`]), or from real posed BOP frames
//! ([`generate_real_nocs_data`]).
//!
//! Written to `out_dir`: `rgb/`, `mask/` and `nocs/` PNGs of `size`² pixels
//! and `samples.csv` (`rgb,mask,nocs,obj_id,visib_fract`, paths relative to
//! `out_dir`; real crops add `scene_id,im_id`), the layout
//! `python/training/gs2pose_training/dataset.py` reads. `gs2pose nocs-data`
//! adds `manifest.json` ([`NocsDataManifest`](crate::NocsDataManifest)):
//! what the crops were made from.
//! A NOCS value is the object-frame point normalised into the object's
//! `models_info.json` box, `n = (p − min)/size` (`coarse::NocsBox::nocs`),
//! stored as `round(255·n)`; pixels off the visible object are 0.
//!
//! Synthetic crops are randomised as [`NocsDataConfig::randomise`] says
//! ([`crate::randomise`]): box jitter, procedural backgrounds or a blank
//! one, occluders, colour, blur, noise and JPEG, and a noisy input mask.
//! `mask/` is then the mask the net is given (noisy), while the NOCS
//! target's support stays the exact visible mask (occluders removed), and
//! `visib_fract` counts the occluders drawn on the crop.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use bop::{BBox, Dataset, FrameId, Mask, ModelInfo};
use coarse::{CropWindow, NocsBox};
use image::RgbImage;
use lie::{Camera, Se3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::bop_files::{create_dir, write_mask, write_rgb};
use crate::error::{Result, SynthError};
use crate::generate::{compose_frame, Assets, SynthConfig};
use crate::gt::{object_gt, Visibility};
use crate::models::{load_models, models_info};
use crate::randomise::{jitter_box, randomise_crop, CropRandomisation};
use crate::raster::{rasterize, Instance};
use crate::raster::GBuffer;

/// What [`generate_nocs_data`] makes. [`NocsDataConfig::new`] gives the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct NocsDataConfig {
    /// The scenes the crops are cut from: models, annotated objects, camera,
    /// seed, poses, clutter, light and colour noise as for [`generate`](crate::generate);
    /// `out_dir` is where the crops go. Its depth and split settings are unused.
    pub scene: SynthConfig,
    /// Crops per annotated object (fewer when the frame budget runs out).
    pub samples_per_object: usize,
    /// Side S of the square crops, pixels: the net's input size.
    pub size: u32,
    /// Crop side over the larger side of the visible box (`gs2pose.crop_scale`).
    pub crop_scale: f64,
    /// Objects less visible than this in a frame give no crop there
    /// (before any occluder is drawn on the crop).
    pub min_visib_fract: f64,
    /// What changes each crop, so that crops of the models transfer to
    /// real frames.
    pub randomise: CropRandomisation,
}

impl NocsDataConfig {
    /// 1000 crops per object at 64², crop scale 1.2, objects at least 30 %
    /// visible, every randomisation on.
    pub fn new(models_dir: impl Into<std::path::PathBuf>, out_dir: impl Into<std::path::PathBuf>) -> Self {
        Self {
            scene: SynthConfig::new(models_dir, out_dir),
            samples_per_object: 1000,
            size: 64,
            crop_scale: 1.2,
            min_visib_fract: 0.3,
            randomise: CropRandomisation::default(),
        }
    }

    fn validate(&self) -> Result<()> {
        let invalid = |field, reason: String| Err(SynthError::InvalidConfig { field, reason });
        self.scene.validate()?;
        if self.samples_per_object == 0 {
            return invalid("samples_per_object", "must be at least 1".into());
        }
        self.randomise.validate()?;
        validate_crops(self.size, self.crop_scale, self.min_visib_fract)
    }
}

/// What [`generate_nocs_data`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NocsDataSummary {
    /// Frames rendered.
    pub frames: usize,
    /// Crops written per object id.
    pub samples: BTreeMap<u32, usize>,
    /// The real frames that gave at least one crop, in the order read
    /// (none for synthetic crops).
    pub frames_used: Vec<FrameId>,
}

/// Frames rendered per object and crop asked for, at most: frames where an
/// object is too hidden or finds no place give it no crop.
const FRAMES_PER_SAMPLE: usize = 4;

/// Frames rendered in parallel between two checks of what is still missing.
const FRAME_BATCH: usize = 16;

/// Writes the crops `config` asks for. Frame `f` draws from its own random
/// stream, and crops are taken in frame order, so the output depends only on
/// the configuration. `on_frame(done, budget)` is called as frames finish
/// (from several threads), `budget` being the most frames the run may render.
pub fn generate_nocs_data(config: &NocsDataConfig, on_frame: impl Fn(usize, usize) + Sync) -> Result<NocsDataSummary> {
    config.validate()?;
    let info = models_info(&config.scene.models_dir)?;
    let assets = Assets::load(&config.scene, &info)?;
    let mut writer = CropWriter::create(&config.scene.out_dir, "")?;
    let mut summary = NocsDataSummary { frames: 0, samples: assets.target_ids().map(|id| (id, 0)).collect(), frames_used: Vec::new() };
    let budget = FRAMES_PER_SAMPLE * config.samples_per_object;
    let done = AtomicUsize::new(0);
    while summary.frames < budget && summary.samples.values().any(|&n| n < config.samples_per_object) {
        let batch: Vec<usize> = (summary.frames..(summary.frames + FRAME_BATCH).min(budget)).collect();
        let crops: Vec<Vec<Sample>> = batch
            .par_iter()
            .map(|&frame| {
                let crops = frame_crops(config, &assets, &info, frame);
                on_frame(done.fetch_add(1, Ordering::Relaxed) + 1, budget);
                crops
            })
            .collect::<Result<_>>()?;
        summary.frames += batch.len();
        for sample in crops.into_iter().flatten() {
            let count = summary.samples.entry(sample.obj_id).or_default();
            if *count >= config.samples_per_object {
                continue;
            }
            *count += 1;
            writer.write(&sample, "")?;
        }
    }
    writer.finish()?;
    Ok(summary)
}

/// `samples.csv` and the PNGs beside it, numbered in the order written.
struct CropWriter {
    root: PathBuf,
    csv_path: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    written: usize,
}

impl CropWriter {
    /// `extra_columns` (",a,b" or "") follow the columns every reader knows.
    fn create(root: &Path, extra_columns: &str) -> Result<Self> {
        for folder in ["rgb", "mask", "nocs"] {
            create_dir(&root.join(folder))?;
        }
        let csv_path = root.join("samples.csv");
        let csv = std::io::BufWriter::new(std::fs::File::create(&csv_path).map_err(|e| SynthError::io(&csv_path, e))?);
        let mut writer = Self { root: root.to_path_buf(), csv_path, csv, written: 0 };
        writer.line(format!("rgb,mask,nocs,obj_id,visib_fract{extra_columns}"))?;
        Ok(writer)
    }

    fn line(&mut self, line: String) -> Result<()> {
        writeln!(self.csv, "{line}").map_err(|e| SynthError::io(&self.csv_path, e))
    }

    fn write(&mut self, sample: &Sample, extra_values: &str) -> Result<()> {
        let name = format!("{:06}.png", self.written);
        write_rgb(&self.root.join("rgb").join(&name), &sample.crop.rgb)?;
        write_mask(&self.root.join("mask").join(&name), &sample.crop.input_mask)?;
        write_rgb(&self.root.join("nocs").join(&name), &sample.crop.nocs_rgb8())?;
        self.line(format!("rgb/{name},mask/{name},nocs/{name},{},{:.4}{extra_values}", sample.obj_id, sample.visib_fract))?;
        self.written += 1;
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        self.csv.flush().map_err(|e| SynthError::io(&self.csv_path, e))
    }
}

/// What [`generate_real_nocs_data`] cuts from a BOP split: the crops the
/// net will meet at test time (real camera, light, background and clutter),
/// each with the NOCS the dataset's mesh gives at the ground-truth pose.
#[derive(Clone, Debug, PartialEq)]
pub struct RealNocsConfig {
    pub split: String,
    /// The meshes (and `models_info.json`) that give the masks and NOCS
    /// targets; `None`: the dataset's `models/`.
    pub models_dir: Option<PathBuf>,
    /// Objects to cut crops of; empty: every annotated object.
    pub objects: Vec<u32>,
    /// Only these frames (`None`: every frame of the split).
    pub frames: Option<BTreeSet<FrameId>>,
    /// Never these frames, whatever `frames` says: the held-out ones.
    pub exclude: BTreeSet<FrameId>,
    /// Side S of the square crops, pixels: the net's input size.
    pub size: u32,
    /// Crop side over the larger side of the visible box (`gs2pose.crop_scale`).
    pub crop_scale: f64,
    /// Instances less visible than this give no crop. BOP's `visib_fract`
    /// is used where the dataset has one: it was measured against the real
    /// depth, so it sees occluders that carry no ground truth (LM-O's
    /// benchvise, a toy car), which a mask rendered from the annotated
    /// models alone counts as object.
    pub min_visib_fract: f64,
    /// Crops per instance: the first exactly where `PoseNet` looks for the
    /// visible box, the others with that box shifted by up to ±10 % and
    /// scaled by 0.85–1.15 of its side ([`jitter_box`]).
    pub copies: usize,
    /// Seed of the jitter.
    pub seed: u64,
    pub out_dir: PathBuf,
}

impl RealNocsConfig {
    /// Every frame and object of the test split, the dataset's models, one crop each at 64², crop
    /// scale 1.2, instances at least 30 % visible.
    pub fn new(out_dir: impl Into<PathBuf>) -> Self {
        Self {
            split: "test".into(),
            models_dir: None,
            objects: Vec::new(),
            frames: None,
            exclude: BTreeSet::new(),
            size: 64,
            crop_scale: 1.2,
            min_visib_fract: 0.3,
            copies: 1,
            seed: 0,
            out_dir: out_dir.into(),
        }
    }

    fn validate(&self) -> Result<()> {
        if self.copies == 0 {
            return Err(SynthError::InvalidConfig { field: "copies", reason: "must be at least 1".into() });
        }
        validate_crops(self.size, self.crop_scale, self.min_visib_fract)
    }
}

/// The crop settings both kinds of NOCS data share.
fn validate_crops(size: u32, crop_scale: f64, min_visib_fract: f64) -> Result<()> {
    let invalid = |field, reason: String| Err(SynthError::InvalidConfig { field, reason });
    if size == 0 {
        return invalid("size", "must be at least 1".into());
    }
    if !(crop_scale.is_finite() && crop_scale > 0.0) {
        return invalid("crop_scale", format!("must be positive, got {crop_scale}"));
    }
    if !(0.0..=1.0).contains(&min_visib_fract) {
        return invalid("min_visib_fract", format!("must be in [0, 1], got {min_visib_fract}"));
    }
    Ok(())
}

/// Writes the crops `config` asks for from the frames of `dataset`, frame by frame in scene and image order.
/// The mask is BOP's `mask_visib` where the dataset has the file (cut to the
/// pixels where the mesh is the nearest annotated surface, so that every
/// mask pixel has a NOCS value), else the one rendered from the annotated
/// models; a mask file that exists but cannot be read is an error.
/// `on_frame(done, total)` is called after each frame.
/// `NocsDataSummary::frames` counts the frames read.
pub fn generate_real_nocs_data(dataset: &Dataset, config: &RealNocsConfig, mut on_frame: impl FnMut(usize, usize)) -> Result<NocsDataSummary> {
    config.validate()?;
    let models_dir = config.models_dir.clone().unwrap_or_else(|| dataset.root().join("models"));
    let info = models_info(&models_dir)?;
    for &obj_id in &config.objects {
        if !info.contains_key(&obj_id) {
            return Err(SynthError::UnknownObject { obj_id, models_info: models_dir.join("models_info.json") });
        }
    }
    let models = load_models(&models_dir, &info, info.keys().copied())?;
    let split = dataset.split(&config.split)?;
    let mut frames = Vec::new();
    for &scene_id in split.scene_ids() {
        let scene = split.scene(scene_id)?;
        frames.extend(scene.frames().iter().filter(|f| config.frames.as_ref().is_none_or(|listed| listed.contains(&f.id())) && !config.exclude.contains(&f.id())).cloned());
    }
    let wanted = |obj_id: u32| config.objects.is_empty() || config.objects.contains(&obj_id);
    let mut writer = CropWriter::create(&config.out_dir, ",scene_id,im_id")?;
    let mut summary = NocsDataSummary::default();
    for (done, frame) in frames.iter().enumerate() {
        let camera = frame.camera()?;
        let rgb = frame.rgb()?;
        let instances = frame
            .gt
            .iter()
            .map(|g| {
                let model = models.get(&g.obj_id).ok_or_else(|| SynthError::UnknownObject { obj_id: g.obj_id, models_info: models_dir.join("models_info.json") })?;
                Ok(Instance { model, cam_from_obj: g.cam_from_obj })
            })
            .collect::<Result<Vec<_>>>()?;
        let gbuffer = rasterize(&camera, &instances);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream((u64::from(frame.scene_id) << 32) | u64::from(frame.im_id));
        for (index, (gt, instance)) in frame.gt.iter().zip(&instances).enumerate() {
            if !wanted(gt.obj_id) {
                continue;
            }
            let visibility = Visibility::ZBuffer { frame: &gbuffer, index: index as u32 };
            let object = object_gt(&camera, instance.model, &instance.cam_from_obj, visibility, None);
            let (visib_fract, bbox) = gt.info.map_or((object.info.visib_fract, object.info.bbox_visib), |i| (i.visib_fract, i.bbox_visib));
            if visib_fract < config.min_visib_fract || object.info.px_count_visib == 0 {
                continue;
            }
            let mask = match frame.mask_visib(index) {
                Ok(measured) => Mask {
                    width: measured.width,
                    height: measured.height,
                    inside: measured.inside.iter().zip(&gbuffer.instance).map(|(&m, &i)| m && i == Some(index as u32)).collect(),
                },
                Err(bop::BopError::MissingFile { .. }) => object.mask_visib,
                Err(error) => return Err(error.into()),
            };
            let nocs = object_nocs(&camera, &gbuffer, index as u32, &gt.cam_from_obj, &info[&gt.obj_id]);
            for copy in 0..config.copies {
                // A detector's box is never exact, and a few real frames are few crops.
                let window = if copy == 0 { bbox } else { jitter_box(&bbox, 0.1, [0.85, 1.15], camera.width, camera.height, &mut rng) };
                let crop = cut_crop(&rgb, &mask, &nocs, &window, config.crop_scale, config.size);
                *summary.samples.entry(gt.obj_id).or_default() += 1;
                if summary.frames_used.last() != Some(&frame.id()) {
                    summary.frames_used.push(frame.id());
                }
                writer.write(&Sample { obj_id: gt.obj_id, visib_fract, crop }, &format!(",{},{}", frame.scene_id, frame.im_id))?;
            }
        }
        summary.frames += 1;
        on_frame(done + 1, frames.len());
    }
    writer.finish()?;
    Ok(summary)
}

/// One training crop before it is written.
struct Sample {
    obj_id: u32,
    visib_fract: f64,
    crop: NocsCrop,
}

/// The crops of every annotated object of frame `frame` that is visible enough.
fn frame_crops(config: &NocsDataConfig, assets: &Assets, info: &BTreeMap<u32, ModelInfo>, frame: usize) -> Result<Vec<Sample>> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.scene.seed);
    rng.set_stream(frame as u64);
    let camera = &config.scene.camera;
    let composed = compose_frame(&config.scene, assets, &mut rng);
    let randomise = &config.randomise;
    let background = Mask {
        width: camera.width,
        height: camera.height,
        inside: composed.gbuffer.instance.iter().map(|i| i.is_none_or(|i| i == composed.background)).collect(),
    };
    let mut samples = Vec::new();
    for object in &composed.annotated {
        let gt = object_gt(camera, object.model, &object.cam_from_obj, Visibility::ZBuffer { frame: &composed.gbuffer, index: object.instance }, None);
        if gt.info.px_count_visib == 0 || gt.info.visib_fract < config.min_visib_fract {
            continue;
        }
        let model_info = info.get(&object.obj_id).ok_or_else(|| SynthError::UnknownObject { obj_id: object.obj_id, models_info: config.scene.models_dir.join("models_info.json") })?;
        let nocs = object_nocs(camera, &composed.gbuffer, object.instance, &object.cam_from_obj, model_info);
        // The crops draw from the frame's stream after the scene did, so
        // that the scene does not depend on the randomisation.
        let bbox = if rng.random_bool(randomise.jitter_p) {
            jitter_box(&gt.info.bbox_visib, randomise.jitter_shift, randomise.jitter_scale, camera.width, camera.height, &mut rng)
        } else {
            gt.info.bbox_visib
        };
        let mut crop = cut_crop(&composed.rgb, &gt.mask_visib, &nocs, &bbox, config.crop_scale, config.size);
        let crop_background = cut_mask(&background, &crop.window, config.size);
        let visib_fract = randomise_crop(&mut crop, &crop_background, gt.info.visib_fract, randomise, &mut rng)?;
        samples.push(Sample { obj_id: object.obj_id, visib_fract, crop });
    }
    Ok(samples)
}

/// NOCS value of every pixel where instance `instance` of `gbuffer` is the
/// nearest surface (`None` elsewhere): the surface point, back in the object
/// frame through `cam_from_obj`, normalised into the box of `model_info`.
/// The rasterizer's depth is exact on planar triangles, so unprojecting it
/// gives the point on the mesh.
pub fn object_nocs(camera: &Camera, gbuffer: &GBuffer, instance: u32, cam_from_obj: &Se3, model_info: &ModelInfo) -> Vec<Option<[f32; 3]>> {
    let obj_from_cam = cam_from_obj.inverse();
    // The net's normalisation; a degenerate box gives non-finite values, as a division by its size would.
    let nocs_box = NocsBox { min_m: model_info.min_m, max_m: model_info.min_m + model_info.size_m };
    let width = gbuffer.width as usize;
    (0..gbuffer.depth_m.len())
        .map(|i| {
            if gbuffer.instance[i] != Some(instance) {
                return None;
            }
            let p_cam = camera.intrinsics.unproject((i % width) as f64, (i / width) as f64, f64::from(gbuffer.depth_m[i]));
            // Rounding can put a point on the box's faces a hair outside it.
            Some(nocs_box.nocs(&obj_from_cam.transform(&p_cam)).map(|v| v.clamp(0.0, 1.0)))
        })
        .collect()
}

/// One object's crop: what the net sees and what it should answer.
#[derive(Clone, Debug, PartialEq)]
pub struct NocsCrop {
    /// sRGB, sampled bilinearly from the frame (black outside it).
    pub rgb: RgbImage,
    /// The visible mask, sampled at the nearest frame pixel: the support
    /// of `nocs`.
    pub mask: Mask,
    /// The mask the net is given with the crop (written to `mask/`): `mask`
    /// itself, or a noisy copy of it ([`crate::randomise::noisy_mask`]).
    pub input_mask: Mask,
    /// NOCS target at the same nearest pixel, `None` off the mask.
    pub nocs: Vec<Option<[f32; 3]>>,
    /// The window the net sees (`coarse::PoseNet::crop_window`).
    pub window: CropWindow,
}

impl NocsCrop {
    /// The NOCS target as an 8-bit image, black off the mask.
    pub fn nocs_rgb8(&self) -> RgbImage {
        RgbImage::from_fn(self.rgb.width(), self.rgb.height(), |x, y| {
            let value = self.nocs[(y * self.rgb.width() + x) as usize].unwrap_or([0.0; 3]);
            image::Rgb(value.map(|v| (v * 255.0).round() as u8))
        })
    }
}

/// Cuts the window of `bbox` out of a frame (`rgb`, the visible mask
/// `mask_visib` and the frame NOCS `nocs` of [`object_nocs`], all frame-sized)
/// and resamples it to `size`², sampling as `coarse::PoseNet::predict` does.
pub fn cut_crop(rgb: &RgbImage, mask_visib: &Mask, nocs: &[Option<[f32; 3]>], bbox: &BBox, crop_scale: f64, size: u32) -> NocsCrop {
    let window = CropWindow::around_box(bbox, crop_scale, size);
    let (width, height) = rgb.dimensions();
    let mut inside = Vec::with_capacity((size * size) as usize);
    let mut crop_nocs = Vec::with_capacity((size * size) as usize);
    let crop_rgb = RgbImage::from_fn(size, size, |i, j| {
        let on_object = nearest_pixel(&window, i, j, width, height).filter(|&p| mask_visib.inside.get(p).copied().unwrap_or(false));
        inside.push(on_object.is_some());
        crop_nocs.push(on_object.and_then(|p| nocs.get(p).copied().flatten()));
        let [u, v] = window.frame_from_crop(f64::from(i), f64::from(j));
        image::Rgb(bop::sample_rgb_bilinear(rgb, u, v).map(|c| (c * 255.0).round() as u8))
    });
    // `from_fn` visits pixels row by row, the order of the other vectors.
    let mask = Mask { width: size, height: size, inside };
    NocsCrop { rgb: crop_rgb, input_mask: mask.clone(), mask, nocs: crop_nocs, window }
}

/// The index of the `width` × `height` frame's pixel nearest to the centre
/// of crop pixel `(i, j)` of `window`; `None` off the frame.
fn nearest_pixel(window: &CropWindow, i: u32, j: u32, width: u32, height: u32) -> Option<usize> {
    let [u, v] = window.frame_from_crop(f64::from(i), f64::from(j));
    let (x, y) = (u.round(), v.round());
    (x >= 0.0 && y >= 0.0 && x < f64::from(width) && y < f64::from(height)).then(|| (y as u32 * width + x as u32) as usize)
}

/// A frame-sized `mask` cut to the `size`² crop of `window` as
/// [`cut_crop`] cuts the visible mask (false off the frame).
fn cut_mask(mask: &Mask, window: &CropWindow, size: u32) -> Mask {
    let inside = (0..size).flat_map(|j| (0..size).map(move |i| (i, j))).map(|(i, j)| nearest_pixel(window, i, j, mask.width, mask.height).is_some_and(|p| mask.inside[p])).collect();
    Mask { width: size, height: size, inside }
}
