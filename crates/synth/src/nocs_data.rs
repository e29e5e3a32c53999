//! Training crops for Pose-Unet: synthetic frames made as [`generate`](crate::generate)
//! makes them (LM-O-like poses, clutter, occluders, backgrounds, light),
//! cut to the square window the coarse stage's `PoseNet` gives the net,
//! with the object's NOCS image as the target.
//!
//! Written to `out_dir`: `rgb/`, `mask/` and `nocs/` PNGs of `size`² pixels
//! and `samples.csv` (`rgb,mask,nocs,obj_id,visib_fract`, paths relative to
//! `out_dir`), the layout `python/training/gs2pose_training/dataset.py` reads.
//! A NOCS value is the object-frame point normalised into the object's
//! `models_info.json` box, `n = (p − min)/size` (as `coarse::NocsBox::nocs`),
//! stored as `round(255·n)`; pixels off the visible object are 0.

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};

use bop::{BBox, Mask, ModelInfo};
use image::RgbImage;
use lie::{Camera, Se3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::bop_files::{create_dir, write_mask, write_rgb};
use crate::error::{Result, SynthError};
use crate::generate::{compose_frame, Assets, SynthConfig};
use crate::gt::{object_gt, Visibility};
use crate::models::models_info;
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
    /// Objects less visible than this in a frame give no crop there.
    pub min_visib_fract: f64,
}

impl NocsDataConfig {
    /// 1000 crops per object at 64², crop scale 1.2, objects at least 30 % visible.
    pub fn new(models_dir: impl Into<std::path::PathBuf>, out_dir: impl Into<std::path::PathBuf>) -> Self {
        Self { scene: SynthConfig::new(models_dir, out_dir), samples_per_object: 1000, size: 64, crop_scale: 1.2, min_visib_fract: 0.3 }
    }

    fn validate(&self) -> Result<()> {
        let invalid = |field, reason: String| Err(SynthError::InvalidConfig { field, reason });
        self.scene.validate()?;
        if self.samples_per_object == 0 {
            return invalid("samples_per_object", "must be at least 1".into());
        }
        if self.size == 0 {
            return invalid("size", "must be at least 1".into());
        }
        if !(self.crop_scale.is_finite() && self.crop_scale > 0.0) {
            return invalid("crop_scale", format!("must be positive, got {}", self.crop_scale));
        }
        if !(0.0..=1.0).contains(&self.min_visib_fract) {
            return invalid("min_visib_fract", format!("must be in [0, 1], got {}", self.min_visib_fract));
        }
        Ok(())
    }
}

/// What [`generate_nocs_data`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NocsDataSummary {
    /// Frames rendered.
    pub frames: usize,
    /// Crops written per object id.
    pub samples: BTreeMap<u32, usize>,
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
    let root = &config.scene.out_dir;
    for folder in ["rgb", "mask", "nocs"] {
        create_dir(&root.join(folder))?;
    }
    let csv_path = root.join("samples.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&csv_path).map_err(|e| SynthError::io(&csv_path, e))?);
    let write_csv = |csv: &mut std::io::BufWriter<std::fs::File>, line: String| writeln!(csv, "{line}").map_err(|e| SynthError::io(&csv_path, e));
    write_csv(&mut csv, "rgb,mask,nocs,obj_id,visib_fract".into())?;

    let mut summary = NocsDataSummary { frames: 0, samples: assets.target_ids().map(|id| (id, 0)).collect() };
    let budget = FRAMES_PER_SAMPLE * config.samples_per_object;
    let done = AtomicUsize::new(0);
    let mut written = 0usize;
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
            let name = format!("{written:06}.png");
            write_rgb(&root.join("rgb").join(&name), &sample.crop.rgb)?;
            write_mask(&root.join("mask").join(&name), &sample.crop.mask)?;
            write_rgb(&root.join("nocs").join(&name), &sample.crop.nocs_rgb8())?;
            write_csv(&mut csv, format!("rgb/{name},mask/{name},nocs/{name},{},{:.4}", sample.obj_id, sample.visib_fract))?;
            written += 1;
        }
    }
    csv.flush().map_err(|e| SynthError::io(&csv_path, e))?;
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
    let mut samples = Vec::new();
    for object in &composed.annotated {
        let gt = object_gt(camera, object.model, &object.cam_from_obj, Visibility::ZBuffer { frame: &composed.gbuffer, index: object.instance }, None);
        if gt.info.px_count_visib == 0 || gt.info.visib_fract < config.min_visib_fract {
            continue;
        }
        let model_info = info.get(&object.obj_id).ok_or_else(|| SynthError::UnknownObject { obj_id: object.obj_id, models_info: config.scene.models_dir.join("models_info.json") })?;
        let nocs = object_nocs(camera, &composed.gbuffer, object.instance, &object.cam_from_obj, model_info);
        let crop = cut_crop(&composed.rgb, &gt.mask_visib, &nocs, &gt.info.bbox_visib, config.crop_scale, config.size);
        samples.push(Sample { obj_id: object.obj_id, visib_fract: gt.info.visib_fract, crop });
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
    let width = gbuffer.width as usize;
    (0..gbuffer.depth_m.len())
        .map(|i| {
            if gbuffer.instance[i] != Some(instance) {
                return None;
            }
            let p_cam = camera.intrinsics.unproject((i % width) as f64, (i / width) as f64, f64::from(gbuffer.depth_m[i]));
            let n: Vector3<f64> = (obj_from_cam.transform(&p_cam) - model_info.min_m).component_div(&model_info.size_m);
            // Rounding can put a point on the box's faces a hair outside it.
            Some([n.x, n.y, n.z].map(|v| v.clamp(0.0, 1.0) as f32))
        })
        .collect()
}

/// The square window `coarse::PoseNet::crop_window` gives the net for an
/// object box, in frame pixels: centred on the box, `crop_scale` times its
/// larger side (at least 1 pixel). Kept equal to it by a test in `crates/coarse`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropSquare {
    /// Frame coordinates of the window's left and top edges.
    pub left: f64,
    pub top: f64,
    /// Frame pixels on a side.
    pub side_px: f64,
    /// Crop pixels on a side.
    pub size: u32,
}

impl CropSquare {
    pub fn around(bbox: &BBox, crop_scale: f64, size: u32) -> Self {
        let side_px = crop_scale * f64::from(bbox.width.max(bbox.height).max(1));
        let centre_x = f64::from(bbox.x) + 0.5 * f64::from(bbox.width);
        let centre_y = f64::from(bbox.y) + 0.5 * f64::from(bbox.height);
        Self { left: centre_x - 0.5 * side_px, top: centre_y - 0.5 * side_px, side_px, size }
    }

    /// Frame point of the centre of crop pixel `(i, j)`: crop pixel `i`
    /// covers frame `[left − ½ + i·s, left − ½ + (i+1)·s]`, `s = side/size`
    /// (pixel centres at integer coordinates), as `coarse::CropWindow::square`.
    pub fn frame_from_crop(&self, i: u32, j: u32) -> [f64; 2] {
        let scale = self.side_px / f64::from(self.size);
        let origin = |edge: f64| edge - 0.5 + 0.5 * scale;
        [origin(self.left) + scale * f64::from(i), origin(self.top) + scale * f64::from(j)]
    }
}

/// One object's crop: what the net sees and what it should answer.
#[derive(Clone, Debug, PartialEq)]
pub struct NocsCrop {
    /// sRGB, sampled bilinearly from the frame (black outside it).
    pub rgb: RgbImage,
    /// The visible mask, sampled at the nearest frame pixel.
    pub mask: Mask,
    /// NOCS target at the same nearest pixel, `None` off the mask.
    pub nocs: Vec<Option<[f32; 3]>>,
    pub window: CropSquare,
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
    let window = CropSquare::around(bbox, crop_scale, size);
    let (width, height) = rgb.dimensions();
    let mut inside = Vec::with_capacity((size * size) as usize);
    let mut crop_nocs = Vec::with_capacity((size * size) as usize);
    let crop_rgb = RgbImage::from_fn(size, size, |i, j| {
        let [u, v] = window.frame_from_crop(i, j);
        let (x, y) = (u.round(), v.round());
        let pixel = (x >= 0.0 && y >= 0.0 && x < f64::from(width) && y < f64::from(height)).then(|| (y as u32 * width + x as u32) as usize);
        let on_object = pixel.filter(|&p| mask_visib.inside.get(p).copied().unwrap_or(false));
        inside.push(on_object.is_some());
        crop_nocs.push(on_object.and_then(|p| nocs.get(p).copied().flatten()));
        image::Rgb(bop::sample_rgb_bilinear(rgb, u, v).map(|c| (c * 255.0).round() as u8))
    });
    // `from_fn` visits pixels row by row, the order of the other vectors.
    NocsCrop { rgb: crop_rgb, mask: Mask { width: size, height: size, inside }, nocs: crop_nocs, window }
}
