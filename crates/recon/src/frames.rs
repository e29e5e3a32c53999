//! Training views from real posed BOP frames: object-centred crops of the
//! frames where the object is visible enough, with `mask_visib` masks
//! (computed with synth from the GT poses where the dataset has none),
//! optionally from an explicit list of frames.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use bop::{Dataset, Frame, FrameId};

use crate::error::{ReconError, Result};
use crate::view::View;

/// Which frames become views, and how they are cropped.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameViewOptions {
    pub split: String,
    /// Skip instances whose BOP `visib_fract` is below this: occluders
    /// without ground truth (e.g. LM-O's benchvise) would otherwise be
    /// learned as part of the object.
    pub visib_min: f64,
    /// Use every k-th qualifying frame (k ≥ 1).
    pub every: usize,
    /// The square crop is this many times the object's projected bounding-sphere diameter.
    pub crop_scale: f64,
    /// Use the measured depth when the frame has one.
    pub with_depth: bool,
    /// Only these frames of the split (`None`: all). `visib_min` and
    /// `every` still apply to them; every listed frame must exist and
    /// show the object.
    pub frames: Option<Vec<FrameId>>,
}

impl Default for FrameViewOptions {
    fn default() -> Self {
        Self { split: "test".into(), visib_min: 0.9, every: 1, crop_scale: 1.2, with_depth: true, frames: None }
    }
}

/// An entry of a frame list file: a [`FrameId`], or a line of a BOP targets
/// file (`test_targets_bop19.json`), whose other fields say which object.
#[derive(serde::Deserialize)]
struct ListedFrame {
    scene_id: u32,
    im_id: u32,
    obj_id: Option<u32>,
}

/// Reads a JSON list of frames, `[{"scene_id": 2, "im_id": 3}, ...]`, or a
/// BOP targets file, of which only the entries of `obj_id` count. Repeats
/// are dropped; the result is in scene and image order.
pub fn read_frame_list(path: &Path, obj_id: u32) -> Result<Vec<FrameId>> {
    read_listed_frames(path, Some(obj_id))
}

/// [`read_frame_list`] for every object: all the frames a list or targets file names.
pub fn read_frame_list_all(path: &Path) -> Result<Vec<FrameId>> {
    read_listed_frames(path, None)
}

fn read_listed_frames(path: &Path, obj_id: Option<u32>) -> Result<Vec<FrameId>> {
    let text = std::fs::read_to_string(path).map_err(|source| ReconError::FrameListRead { path: path.to_path_buf(), source })?;
    let entries: Vec<ListedFrame> =
        serde_json::from_str(&text).map_err(|source| ReconError::FrameListJson { path: path.to_path_buf(), source })?;
    let frames: BTreeSet<FrameId> = entries
        .iter()
        .filter(|e| obj_id.is_none() || e.obj_id.is_none_or(|id| Some(id) == obj_id))
        .map(|e| FrameId { scene_id: e.scene_id, im_id: e.im_id })
        .collect();
    if frames.is_empty() {
        return Err(ReconError::FrameListEmpty { path: path.to_path_buf(), obj_id });
    }
    Ok(frames.into_iter().collect())
}

/// The views of object `obj_id` in `dataset`, in scene and image order.
pub fn frame_views(dataset: &Dataset, obj_id: u32, options: &FrameViewOptions) -> Result<Vec<View>> {
    if options.every == 0 {
        return Err(ReconError::InvalidOption { field: "every", problem: "must be at least 1".into() });
    }
    let models_dir = dataset.root().join("models");
    let info = synth::models_info(&models_dir)?;
    let target = synth::Model::load(&synth::model_path(&models_dir, obj_id))?;
    let (centre, radius) = target.bounding_sphere();
    // Loaded on the first frame without mask files (all objects of the dataset occlude).
    let mut all_models: Option<BTreeMap<u32, synth::Model>> = None;
    let split = dataset.split(&options.split)?;
    let listed: Option<BTreeSet<FrameId>> = options.frames.as_ref().map(|frames| frames.iter().copied().collect());
    if let Some(listed) = &listed {
        check_listed(&split, obj_id, listed)?;
    }
    let mut views = Vec::new();
    let mut qualifying = 0usize;
    let scene_ids: BTreeSet<u32> = match &listed {
        Some(listed) => listed.iter().map(|id| id.scene_id).collect(),
        None => split.scene_ids().iter().copied().collect(),
    };
    for scene_id in scene_ids {
        let scene = split.scene(scene_id)?;
        for frame in scene.frames() {
            let id = frame.id();
            if listed.as_ref().is_some_and(|listed| !listed.contains(&id)) {
                continue;
            }
            let Some((gt_index, gt)) = frame.gt.iter().enumerate().find(|(_, g)| g.obj_id == obj_id) else { continue };
            let visib = gt.info.map(|i| i.visib_fract);
            if visib.is_some_and(|v| v < options.visib_min) {
                continue;
            }
            let mask = match frame.mask_visib(gt_index) {
                Ok(mask) => mask,
                Err(_) => {
                    let models = match &mut all_models {
                        Some(models) => models,
                        None => all_models.insert(synth::load_models(&models_dir, &info, info.keys().copied())?),
                    };
                    let camera = frame.camera()?;
                    let gts = synth::frame_gt(&camera, models, frame, None)?;
                    let object = gts.into_iter().nth(gt_index).ok_or(ReconError::NoViews)?;
                    if visib.is_none() && object.info.visib_fract < options.visib_min {
                        continue;
                    }
                    object.mask_visib
                }
            };
            qualifying += 1;
            if !(qualifying - 1).is_multiple_of(options.every) {
                continue;
            }
            if let Some(view) = crop_view(frame, id, &gt.cam_from_obj, &mask, &centre, radius, options)? {
                views.push(view);
            }
        }
    }
    Ok(views)
}

/// How finely the frames of `split` sample object `obj_id`, in pixels per
/// metre at the object: the median over its ground-truth instances of
/// `fx / z` of its bounding-sphere centre. Mesh views made at this sampling
/// ([`crate::ViewSampling::PixelsPerMetre`]) train a model for the pixels
/// it will be fitted to.
pub fn frame_sampling(dataset: &Dataset, obj_id: u32, split: &str) -> Result<f64> {
    let models_dir = dataset.root().join("models");
    let (centre, _) = synth::Model::load(&synth::model_path(&models_dir, obj_id))?.bounding_sphere();
    let split_data = dataset.split(split)?;
    let mut samples = Vec::new();
    for scene in split_data.scenes() {
        for frame in scene?.frames() {
            for gt in frame.gt.iter().filter(|g| g.obj_id == obj_id) {
                let z = gt.cam_from_obj.transform(&centre).z;
                if z > 0.0 {
                    samples.push(frame.camera()?.intrinsics.fx / z);
                }
            }
        }
    }
    if samples.is_empty() {
        return Err(ReconError::NoInstances { obj_id, split: split.into() });
    }
    samples.sort_by(f64::total_cmp);
    Ok(samples[samples.len() / 2])
}

/// Training and held-out views when the held-out frames are named: the
/// views of `held_out` (each must exist, show `obj_id` and meet
/// `visib_min`, whatever `every` and `frames` say) and the views of
/// `options` from the other frames.
pub fn frame_views_holding_out(
    dataset: &Dataset,
    obj_id: u32,
    options: &FrameViewOptions,
    held_out: &[FrameId],
) -> Result<(Vec<View>, Vec<View>)> {
    let held_options = FrameViewOptions { every: 1, frames: Some(held_out.to_vec()), ..options.clone() };
    let held = frame_views(dataset, obj_id, &held_options)?;
    let held_ids: BTreeSet<FrameId> = held.iter().filter_map(|v| v.frame).collect();
    if let Some(id) = held_out.iter().find(|id| !held_ids.contains(id)) {
        return Err(ReconError::HeldOutFrameUnusable { scene_id: id.scene_id, im_id: id.im_id, obj_id, visib_min: options.visib_min });
    }
    let mut train = frame_views(dataset, obj_id, options)?;
    train.retain(|v| v.frame.is_none_or(|id| !held_ids.contains(&id)));
    Ok((train, held))
}

/// Refuses a listed frame that the split lacks or that does not show `obj_id`.
fn check_listed(split: &bop::Split, obj_id: u32, listed: &BTreeSet<FrameId>) -> Result<()> {
    let mut current: Option<bop::Scene> = None;
    for &id in listed {
        let missing = |source| ReconError::ListedFrameMissing { scene_id: id.scene_id, im_id: id.im_id, source };
        // The set is in scene order: each scene is read once.
        let scene = match current.take() {
            Some(scene) if scene.scene_id == id.scene_id => scene,
            _ => split.scene(id.scene_id).map_err(missing)?,
        };
        let frame = scene.frame(id.im_id).map_err(missing)?;
        if !frame.gt.iter().any(|g| g.obj_id == obj_id) {
            return Err(ReconError::ListedFrameWithoutObject {
                scene_id: id.scene_id,
                im_id: id.im_id,
                obj_id,
                path: scene.dir().join("scene_gt.json"),
            });
        }
        current = Some(scene);
    }
    Ok(())
}

/// The square crop around the object's projected centre; `None` when the
/// object is behind the camera or the crop holds none of its mask.
fn crop_view(
    frame: &Frame,
    id: FrameId,
    cam_from_obj: &lie::Se3,
    mask: &bop::Mask,
    centre: &lie::Vector3<f64>,
    radius: f64,
    options: &FrameViewOptions,
) -> Result<Option<View>> {
    let camera = frame.camera()?;
    let c = cam_from_obj.transform(centre);
    if c.z <= radius {
        return Ok(None);
    }
    let [u, v] = camera.intrinsics.project(&c);
    let size = (options.crop_scale * 2.0 * radius * camera.intrinsics.fx / c.z).ceil().max(8.0) as u32;
    let (x0, y0) = ((u - 0.5 * f64::from(size)).round() as i64, (v - 0.5 * f64::from(size)).round() as i64);
    let crop = camera.crop(x0, y0, size, size)?;
    let rgb_image = frame.rgb()?;
    let depth = if options.with_depth { frame.depth_m().ok() } else { None };
    let n = (size * size) as usize;
    let (mut rgb, mut inside, mut depth_crop) = (vec![[0.0; 3]; n], vec![false; n], vec![0.0; n]);
    for y in 0..size {
        for x in 0..size {
            let (fx, fy) = (x0 + i64::from(x), y0 + i64::from(y));
            if fx < 0 || fy < 0 || fx >= i64::from(camera.width) || fy >= i64::from(camera.height) {
                continue;
            }
            let (fx, fy) = (fx as u32, fy as u32);
            let p = (y * size + x) as usize;
            rgb[p] = rgb_image.get_pixel(fx, fy).0.map(|c| f32::from(c) / 255.0);
            inside[p] = mask.get(fx, fy);
            if let Some(d) = &depth {
                depth_crop[p] = d.get(fx, fy);
            }
        }
    }
    if !inside.iter().any(|&m| m) {
        return Ok(None);
    }
    Ok(Some(View { camera: crop, cam_from_obj: *cam_from_obj, rgb, mask: inside, depth: depth.map(|_| depth_crop), frame: Some(id) }))
}
