//! Synthetic BOP datasets: the models of a BOP `models/` folder rendered at
//! random poses among clutter, in front of textured backgrounds, under
//! changing light, with degraded depth and exact ground truth.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bop::{GtInfo, Target};
use image::RgbImage;
use lie::{Camera, Intrinsics, Se3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::bop_files::{
    create_dir, mask_name, write_camera_json, write_depth, write_mask, write_rgb, write_scene_camera, write_scene_gt, write_scene_gt_info,
    write_targets, GtPose,
};
use crate::color::linear_to_srgb;
use crate::degrade::{degrade_depth, DepthNoise};
use crate::error::{Result, SynthError};
use crate::gt::{object_gt, ObjectGt, Visibility};
use crate::layout::{background_plane, place_in_front, place_in_view, random_cuboid, Placed, PoseRanges};
use crate::models::{load_models, model_path, models_info};
use crate::raster::{rasterize, GBuffer, Instance, Model};
use crate::shade::{shade, Light};

/// LM-O's camera (`camera.json`), 640×480.
pub const LMO_INTRINSICS: Intrinsics = Intrinsics { fx: 572.4114, fy: 573.57043, cx: 325.2611, cy: 242.04899 };
const LMO_SIZE: (u32, u32) = (640, 480);

/// LM-O's camera resampled to `width`×`height`: the same field of view,
/// each axis scaled on its own. With pixel centres at integer coordinates
/// a pixel edge at −½ stays at −½, so `c' = s·(c + ½) − ½`.
pub fn lmo_camera(width: u32, height: u32) -> Camera {
    let (sx, sy) = (f64::from(width) / f64::from(LMO_SIZE.0), f64::from(height) / f64::from(LMO_SIZE.1));
    let k = LMO_INTRINSICS;
    let intrinsics = Intrinsics { fx: k.fx * sx, fy: k.fy * sy, cx: sx * (k.cx + 0.5) - 0.5, cy: sy * (k.cy + 0.5) - 0.5 };
    Camera::new(intrinsics, width, height)
}

/// What to generate. [`SynthConfig::new`] gives the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    /// A BOP `models/` folder (`obj_NNNNNN.ply`, `models_info.json`).
    pub models_dir: PathBuf,
    /// The dataset root to write; created if needed.
    pub out_dir: PathBuf,
    /// Annotated objects, one instance each per frame; empty means every
    /// object of `models_info.json`. The other listed models are clutter.
    pub objects: Vec<u32>,
    pub scenes: u32,
    pub frames_per_scene: u32,
    pub camera: Camera,
    /// Same seed, same bytes.
    pub seed: u64,
    /// 0 = the same light in every frame, 1 = the widest changes (see [`Light::random`]).
    pub light_variation: f32,
    pub poses: PoseRanges,
    /// Unannotated objects per frame (other models and boxes), about half
    /// of them in front of an annotated object.
    pub clutter_per_frame: u32,
    pub depth_noise: DepthNoise,
    /// Standard deviation of the colour noise, in sRGB units of [0, 1].
    pub rgb_noise: f32,
    /// Millimetres per unit of the depth PNGs.
    pub depth_scale: f64,
    /// The split folder, e.g. `test` or `train_pbr`.
    pub split: String,
}

impl SynthConfig {
    /// Every object of `models_dir`, one scene of 10 frames with LM-O's
    /// camera, seed 0, moderate light changes, three clutter objects, a
    /// Kinect-like depth sensor, depth in 0.1 mm units, split `test`.
    pub fn new(models_dir: impl Into<PathBuf>, out_dir: impl Into<PathBuf>) -> Self {
        Self {
            models_dir: models_dir.into(),
            out_dir: out_dir.into(),
            objects: Vec::new(),
            scenes: 1,
            frames_per_scene: 10,
            camera: lmo_camera(LMO_SIZE.0, LMO_SIZE.1),
            seed: 0,
            light_variation: 0.5,
            poses: PoseRanges::default(),
            clutter_per_frame: 3,
            depth_noise: DepthNoise::default(),
            rgb_noise: 0.01,
            depth_scale: 0.1,
            split: "test".into(),
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let invalid = |field, reason: String| Err(SynthError::InvalidConfig { field, reason });
        let range_ok = |[lo, hi]: [f64; 2]| lo.is_finite() && hi.is_finite() && lo <= hi;
        if self.scenes == 0 || self.frames_per_scene == 0 {
            return invalid("scenes/frames_per_scene", format!("need at least one of each, got {} and {}", self.scenes, self.frames_per_scene));
        }
        if self.camera.width == 0 || self.camera.height == 0 {
            return invalid("camera", format!("the image must not be empty, got {}x{}", self.camera.width, self.camera.height));
        }
        if !(0.0..=1.0).contains(&self.light_variation) {
            return invalid("light_variation", format!("must be in [0, 1], got {}", self.light_variation));
        }
        if !(self.depth_scale.is_finite() && self.depth_scale > 0.0) {
            return invalid("depth_scale", format!("must be positive, got {}", self.depth_scale));
        }
        if !(self.rgb_noise.is_finite() && self.rgb_noise >= 0.0) {
            return invalid("rgb_noise", format!("must be ≥ 0, got {}", self.rgb_noise));
        }
        let p = &self.poses;
        if !(range_ok(p.distance_m) && p.distance_m[0] > 0.0) {
            return invalid("poses.distance_m", format!("need 0 < min ≤ max, got {:?}", p.distance_m));
        }
        for (field, range) in [("poses.azimuth_deg", p.azimuth_deg), ("poses.elevation_deg", p.elevation_deg), ("poses.inplane_deg", p.inplane_deg)] {
            if !range_ok(range) {
                return invalid(field, format!("need finite min ≤ max, got {range:?}"));
            }
        }
        if p.elevation_deg[0] < -90.0 || p.elevation_deg[1] > 90.0 {
            return invalid("poses.elevation_deg", format!("must lie in [-90, 90], got {:?}", p.elevation_deg));
        }
        Ok(())
    }
}

/// What [`generate`] wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SynthSummary {
    pub frames: usize,
    /// Annotated instances over all frames (objects that found no free
    /// place in a frame are left out of it).
    pub instances: usize,
}

/// The models a run draws.
pub(crate) struct Assets {
    /// The annotated objects, in `objects` order.
    targets: Vec<(u32, Model)>,
    /// Other models of the folder, used as clutter.
    clutter: Vec<Model>,
}

impl Assets {
    /// The annotated objects of `config` (all of `info` when it lists none)
    /// and, as clutter, every other model of the folder.
    pub(crate) fn load(config: &SynthConfig, info: &BTreeMap<u32, bop::ModelInfo>) -> Result<Self> {
        let objects: Vec<u32> = if config.objects.is_empty() { info.keys().copied().collect() } else { config.objects.clone() };
        let mut targets_models = load_models(&config.models_dir, info, objects.iter().copied())?;
        let clutter_ids: Vec<u32> = info.keys().copied().filter(|id| !objects.contains(id)).collect();
        let clutter = load_models(&config.models_dir, info, clutter_ids)?.into_values().collect();
        let targets = objects.iter().filter_map(|id| targets_models.remove(id).map(|m| (*id, m))).collect();
        Ok(Self { targets, clutter })
    }

    /// The annotated objects' ids, in `objects` order.
    pub(crate) fn target_ids(&self) -> impl Iterator<Item = u32> + '_ {
        self.targets.iter().map(|(id, _)| *id)
    }
}

/// An annotated object as drawn in a [`ComposedFrame`].
pub(crate) struct Annotated<'a> {
    pub obj_id: u32,
    pub model: &'a Model,
    pub cam_from_obj: Se3,
    /// Its index in the frame's [`GBuffer::instance`].
    pub instance: u32,
}

/// A frame's colour image and what it shows, before depth is measured.
pub(crate) struct ComposedFrame<'a> {
    pub rgb: RgbImage,
    pub gbuffer: GBuffer,
    pub annotated: Vec<Annotated<'a>>,
    /// The background plane's index in [`GBuffer::instance`].
    pub background: u32,
}

/// One rendered frame.
struct RenderedFrame {
    rgb: RgbImage,
    depth_m: Vec<f32>,
    objects: Vec<(GtPose, ObjectGt)>,
}

/// Writes a BOP dataset as `config` says: `camera.json`, a copy of the
/// models, `test_targets_bop19.json`, and per scene `rgb/`, `depth/`,
/// `mask/`, `mask_visib/`, `scene_camera.json`, `scene_gt.json` and
/// `scene_gt_info.json`. `on_frame(done, total)` is called after each frame.
pub fn generate(config: &SynthConfig, mut on_frame: impl FnMut(usize, usize)) -> Result<SynthSummary> {
    config.validate()?;
    let info = models_info(&config.models_dir)?;
    let assets = Assets::load(config, &info)?;

    let root = &config.out_dir;
    copy_models(&config.models_dir, &root.join("models"), info.keys().copied())?;
    // BOP evaluates on `models_eval/`; the full models serve as well (the
    // metrics only need points spread over the surface).
    copy_models(&config.models_dir, &root.join("models_eval"), info.keys().copied())?;
    write_camera_json(&root.join("camera.json"), &config.camera, config.depth_scale)?;

    let total = (config.scenes * config.frames_per_scene) as usize;
    let mut summary = SynthSummary::default();
    let mut targets = Vec::new();
    for scene_id in 0..config.scenes {
        let dir = root.join(&config.split).join(format!("{scene_id:06}"));
        for folder in ["rgb", "depth", "mask", "mask_visib"] {
            create_dir(&dir.join(folder))?;
        }
        let (mut cameras, mut gt, mut gt_info) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::<u32, Vec<GtInfo>>::new());
        for im_id in 0..config.frames_per_scene {
            // One stream per frame: a frame's content does not depend on
            // how many random numbers the frames before it used.
            let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
            rng.set_stream(u64::from(scene_id) * u64::from(config.frames_per_scene) + u64::from(im_id));
            let frame = render_frame(config, &assets, &mut rng);

            let name = format!("{im_id:06}.png");
            write_rgb(&dir.join("rgb").join(&name), &frame.rgb)?;
            write_depth(&dir.join("depth").join(&name), config.camera.width, config.camera.height, &frame.depth_m, config.depth_scale)?;
            for (gt_index, (_, object)) in frame.objects.iter().enumerate() {
                write_mask(&dir.join("mask").join(mask_name(im_id, gt_index)), &object.mask)?;
                write_mask(&dir.join("mask_visib").join(mask_name(im_id, gt_index)), &object.mask_visib)?;
            }
            targets.extend(frame.objects.iter().map(|(pose, _)| Target { scene_id, im_id, obj_id: pose.obj_id, inst_count: 1 }));
            cameras.insert(im_id, (config.camera.intrinsics, config.depth_scale));
            summary.instances += frame.objects.len();
            gt_info.insert(im_id, frame.objects.iter().map(|(_, o)| o.info).collect());
            gt.insert(im_id, frame.objects.into_iter().map(|(pose, _)| pose).collect::<Vec<_>>());
            summary.frames += 1;
            on_frame(summary.frames, total);
        }
        write_scene_camera(&dir.join("scene_camera.json"), &cameras)?;
        write_scene_gt(&dir.join("scene_gt.json"), &gt)?;
        write_scene_gt_info(&dir.join("scene_gt_info.json"), &gt_info)?;
    }
    targets.sort_by_key(|t| (t.scene_id, t.im_id, t.obj_id));
    write_targets(&root.join("test_targets_bop19.json"), &targets)?;
    Ok(summary)
}

/// Copies `models_info.json` and the PLY files of `obj_ids`.
fn copy_models(from: &Path, to: &Path, obj_ids: impl Iterator<Item = u32>) -> Result<()> {
    create_dir(to)?;
    let files = obj_ids.map(|id| model_path(from, id)).chain([from.join("models_info.json")]);
    for source in files {
        let target = to.join(source.file_name().unwrap_or_default());
        std::fs::copy(&source, &target).map_err(|e| SynthError::io(&source, e))?;
    }
    Ok(())
}

/// Places the annotated objects, clutter and a background, and shades the
/// colour image, drawing from `rng` in a fixed order.
pub(crate) fn compose_frame<'a>(config: &SynthConfig, assets: &'a Assets, rng: &mut ChaCha8Rng) -> ComposedFrame<'a> {
    let camera = &config.camera;
    let ranges = &config.poses;
    let distance = rng.random_range(ranges.distance_m[0]..=ranges.distance_m[1]);

    let mut placed: Vec<Placed> = Vec::new();
    let mut poses: Vec<Se3> = Vec::new();
    let mut annotated: Vec<(u32, &'a Model, usize)> = Vec::new();
    let mut drawn: Vec<&Model> = Vec::new();
    for (obj_id, model) in &assets.targets {
        if let Some((pose, sphere)) = place_in_view(rng, camera, ranges, model, distance, &placed) {
            annotated.push((*obj_id, model, drawn.len()));
            drawn.push(model);
            poses.push(pose);
            placed.push(sphere);
        }
    }
    let cuboids: Vec<Model> = (0..config.clutter_per_frame).map(|_| random_cuboid(rng)).collect();
    let annotated_spheres: Vec<Placed> = placed.clone();
    for cuboid in &cuboids {
        // A model of the folder or a box, with equal odds per choice.
        let pick = rng.random_range(0..=assets.clutter.len());
        let model = assets.clutter.get(pick).unwrap_or(cuboid);
        let in_front = !annotated_spheres.is_empty() && rng.random_bool(0.5);
        let spot = if in_front {
            let target = annotated_spheres[rng.random_range(0..annotated_spheres.len())];
            place_in_front(rng, camera, ranges, model, &target, &placed)
        } else {
            place_in_view(rng, camera, ranges, model, distance, &placed)
        };
        if let Some((pose, sphere)) = spot {
            drawn.push(model);
            poses.push(pose);
            placed.push(sphere);
        }
    }
    let background = background_plane(rng, camera, &placed);
    let background_index = drawn.len() as u32;
    drawn.push(&background);
    poses.push(Se3::identity());

    let instances: Vec<Instance> = drawn.iter().zip(&poses).map(|(&model, &cam_from_obj)| Instance { model, cam_from_obj }).collect();
    let gbuffer = rasterize(camera, &instances);

    let light = Light::random(rng, config.light_variation);
    let fill: [f32; 3] = [rng.random_range(0.0..0.5), rng.random_range(0.0..0.5), rng.random_range(0.0..0.5)];
    let uncovered: Vec<[f32; 3]> = (0..gbuffer.depth_m.len()).map(|_| fill.map(|c| c * rng.random_range(0.7..1.3))).collect();
    let linear = shade(camera, &gbuffer, &light, &uncovered);
    let rgb = RgbImage::from_fn(camera.width, camera.height, |x, y| {
        let c = linear[(y * camera.width + x) as usize];
        image::Rgb(c.map(|v| ((linear_to_srgb(v) + config.rgb_noise * Distribution::<f32>::sample(&StandardNormal, rng)).clamp(0.0, 1.0) * 255.0).round() as u8))
    });
    let annotated = annotated
        .iter()
        .map(|&(obj_id, model, index)| Annotated { obj_id, model, cam_from_obj: poses[index], instance: index as u32 })
        .collect();
    ComposedFrame { rgb, gbuffer, annotated, background: background_index }
}

fn render_frame(config: &SynthConfig, assets: &Assets, rng: &mut ChaCha8Rng) -> RenderedFrame {
    let camera = &config.camera;
    let ComposedFrame { rgb, gbuffer, annotated, .. } = compose_frame(config, assets, rng);
    let depth_m = degrade_depth(camera, &gbuffer, &config.depth_noise, rng);
    let objects = annotated
        .iter()
        .map(|a| {
            let visibility = Visibility::ZBuffer { frame: &gbuffer, index: a.instance };
            (GtPose { obj_id: a.obj_id, cam_from_obj: a.cam_from_obj }, object_gt(camera, a.model, &a.cam_from_obj, visibility, Some(&depth_m)))
        })
        .collect();
    RenderedFrame { rgb, depth_m, objects }
}
