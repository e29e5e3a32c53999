//! One scene folder: `scene_camera.json`, `scene_gt.json`,
//! `scene_gt_info.json`, and per-frame images read on request.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lie::{Camera, Intrinsics, Se3};
use nalgebra::Matrix3;
use serde::Deserialize;

use crate::error::{BopError, Result};
use crate::images::{self, DepthMap, Mask};
use crate::json::{pose_from_bop, read_json};

/// A scene: its frames with their cameras and ground truth.
#[derive(Clone, Debug)]
pub struct Scene {
    pub scene_id: u32,
    dir: PathBuf,
    frames: Vec<Frame>,
    has_gt: bool,
}

/// Names one image of a BOP split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize, serde::Serialize)]
pub struct FrameId {
    pub scene_id: u32,
    pub im_id: u32,
}

/// One image of a scene. The metadata is in memory; the images are read
/// from disk by the methods that return them.
#[derive(Clone, Debug)]
pub struct Frame {
    pub scene_id: u32,
    pub im_id: u32,
    /// `cam_K` of `scene_camera.json`.
    pub intrinsics: Intrinsics,
    /// Depth PNG value · `depth_scale` = millimetres.
    pub depth_scale: f64,
    /// `cam_R_w2c`/`cam_t_w2c` (translation in metres), when given.
    pub cam_from_world: Option<Se3>,
    /// Ground-truth instances in `scene_gt.json` order; their index is the
    /// `gt_index` of the mask files. Empty when the scene has no ground truth.
    pub gt: Vec<GtInstance>,
    scene_dir: PathBuf,
    /// From `camera.json`; every image of the frame must have this size.
    expected_size: Option<(u32, u32)>,
}

/// One annotated object in a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtInstance {
    pub obj_id: u32,
    /// `cam_R_m2c`/`cam_t_m2c`, translation in metres; the rotation is the
    /// nearest proper rotation to the file's matrix.
    pub cam_from_obj: Se3,
    /// `cam_R_m2c` exactly as the file holds it. LM-O's are up to 9.4e-3
    /// from orthonormal; bop_toolkit scores with these matrices, and at a
    /// metric's threshold the projection onto SO(3) can decide a hit.
    pub cam_r_m2c_as_written: Matrix3<f64>,
    /// The matching entry of `scene_gt_info.json`, when the file exists.
    pub info: Option<GtInfo>,
}

/// Visibility statistics BOP computed for a ground-truth instance.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
pub struct GtInfo {
    /// Box of the whole projected object, pixels.
    pub bbox_obj: BBox,
    /// Box of its visible part, pixels.
    pub bbox_visib: BBox,
    pub px_count_all: u64,
    /// Pixels of the object with a valid depth value.
    pub px_count_valid: u64,
    pub px_count_visib: u64,
    /// `px_count_visib / px_count_all`.
    pub visib_fract: f64,
}

/// A pixel box; BOP writes `[-1, -1, -1, -1]` for an empty one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(from = "[i32; 4]")]
pub struct BBox {
    pub x: i32,
    pub y: i32,
    pub width: i32,
    pub height: i32,
}

impl BBox {
    /// bop_toolkit's `calc_2d_bbox` of some pixels: `[x_min, y_min, x_max −
    /// x_min, y_max − y_min]` (so one pixel has width 0), unclipped, as BOP
    /// writes `bbox_obj` and `bbox_visib`; `None` without pixels.
    pub fn of_pixels(pixels: impl IntoIterator<Item = (i64, i64)>) -> Option<Self> {
        let mut bounds: Option<(i64, i64, i64, i64)> = None;
        for (x, y) in pixels {
            bounds = Some(match bounds {
                None => (x, y, x, y),
                Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
            });
        }
        let (x0, y0, x1, y1) = bounds?;
        let int = |v: i64| v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        Some(Self { x: int(x0), y: int(y0), width: int(x1 - x0), height: int(y1 - y0) })
    }
}

impl From<[i32; 4]> for BBox {
    fn from([x, y, width, height]: [i32; 4]) -> Self {
        Self {
            x,
            y,
            width,
            height,
        }
    }
}

#[derive(Deserialize)]
struct RawSceneCamera {
    #[serde(rename = "cam_K")]
    cam_k: [f64; 9],
    depth_scale: f64,
    #[serde(rename = "cam_R_w2c")]
    cam_r_w2c: Option<[f64; 9]>,
    cam_t_w2c: Option<[f64; 3]>,
}

#[derive(Deserialize)]
struct RawGt {
    #[serde(rename = "cam_R_m2c")]
    cam_r_m2c: [f64; 9],
    cam_t_m2c: [f64; 3],
    obj_id: u32,
}

impl Scene {
    pub(crate) fn load(
        scene_id: u32,
        dir: PathBuf,
        expected_size: Option<(u32, u32)>,
    ) -> Result<Self> {
        let camera_path = dir.join("scene_camera.json");
        let cameras: BTreeMap<u32, RawSceneCamera> = read_json(&camera_path)?;
        let mut gt = read_gt(&dir.join("scene_gt.json"))?;
        let has_gt = gt.is_some();
        if let Some(gt) = &mut gt {
            attach_gt_info(&dir.join("scene_gt_info.json"), gt)?;
            if let Some(im_id) = gt.keys().find(|id| !cameras.contains_key(id)) {
                return Err(BopError::MissingEntry {
                    path: camera_path,
                    key: format!("image {im_id} of scene_gt.json"),
                });
            }
        }
        let frames = cameras
            .into_iter()
            .map(|(im_id, raw)| {
                let key = |what: &str| format!("image {im_id}, {what}");
                let intrinsics = Intrinsics::from_matrix(&Matrix3::from_row_slice(&raw.cam_k))
                    .map_err(|source| BopError::Geometry {
                        path: camera_path.clone(),
                        key: key("cam_K"),
                        source,
                    })?;
                let cam_from_world = match (raw.cam_r_w2c, raw.cam_t_w2c) {
                    (Some(r), Some(t)) => Some(pose_from_bop(
                        &camera_path,
                        || key("cam_R_w2c/cam_t_w2c"),
                        &r,
                        &t,
                    )?),
                    (None, None) => None,
                    _ => {
                        return Err(BopError::InvalidValue {
                            path: camera_path.clone(),
                            field: key("cam_R_w2c/cam_t_w2c"),
                            reason: "only one of the pair is given".into(),
                        })
                    }
                };
                Ok(Frame {
                    scene_id,
                    im_id,
                    intrinsics,
                    depth_scale: raw.depth_scale,
                    cam_from_world,
                    gt: gt
                        .as_mut()
                        .and_then(|gt| gt.remove(&im_id))
                        .unwrap_or_default(),
                    scene_dir: dir.clone(),
                    expected_size,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            scene_id,
            dir,
            frames,
            has_gt,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether the scene has a `scene_gt.json`.
    pub fn has_gt(&self) -> bool {
        self.has_gt
    }

    /// All frames, by ascending image id.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    pub fn frame(&self, im_id: u32) -> Result<&Frame> {
        self.frames
            .binary_search_by_key(&im_id, |f| f.im_id)
            .map(|i| &self.frames[i])
            .map_err(|_| BopError::MissingEntry {
                path: self.dir.join("scene_camera.json"),
                key: format!("image {im_id}"),
            })
    }
}

/// `None` when the scene has no ground truth file (held-out test sets).
fn read_gt(path: &Path) -> Result<Option<BTreeMap<u32, Vec<GtInstance>>>> {
    if !path.is_file() {
        return Ok(None);
    }
    let raw: BTreeMap<u32, Vec<RawGt>> = read_json(path)?;
    let gt = raw
        .into_iter()
        .map(|(im_id, instances)| {
            let instances = instances
                .iter()
                .enumerate()
                .map(|(i, g)| {
                    let key = || {
                        format!(
                            "image {im_id}, instance {i} (obj_id {}), cam_R_m2c/cam_t_m2c",
                            g.obj_id
                        )
                    };
                    let cam_from_obj = pose_from_bop(path, key, &g.cam_r_m2c, &g.cam_t_m2c)?;
                    Ok(GtInstance {
                        obj_id: g.obj_id,
                        cam_from_obj,
                        cam_r_m2c_as_written: Matrix3::from_row_slice(&g.cam_r_m2c),
                        info: None,
                    })
                })
                .collect::<Result<_>>()?;
            Ok((im_id, instances))
        })
        .collect::<Result<_>>()?;
    Ok(Some(gt))
}

/// Fills `info` from `scene_gt_info.json`, which lists the same instances in
/// the same order; the file is optional.
fn attach_gt_info(path: &Path, gt: &mut BTreeMap<u32, Vec<GtInstance>>) -> Result<()> {
    if !path.is_file() {
        return Ok(());
    }
    let infos: BTreeMap<u32, Vec<GtInfo>> = read_json(path)?;
    for (im_id, instances) in gt.iter_mut() {
        let found = infos.get(im_id).map_or(0, Vec::len);
        if found != instances.len() {
            return Err(BopError::InvalidValue {
                path: path.into(),
                field: format!("image {im_id}"),
                reason: format!("{found} entries, but scene_gt.json has {}", instances.len()),
            });
        }
        for (instance, info) in instances.iter_mut().zip(&infos[im_id]) {
            instance.info = Some(*info);
        }
    }
    Ok(())
}

impl Frame {
    pub fn id(&self) -> FrameId {
        FrameId { scene_id: self.scene_id, im_id: self.im_id }
    }

    /// The camera of this frame: `cam_K` with the image size of
    /// `camera.json`, or, without one, of the colour image.
    pub fn camera(&self) -> Result<Camera> {
        let (width, height) = match self.expected_size {
            Some(size) => size,
            None => {
                let path = self.rgb_path()?;
                image::image_dimensions(&path).map_err(|source| BopError::Image { path, source })?
            }
        };
        Ok(Camera::new(self.intrinsics, width, height))
    }

    /// The colour image file: `rgb/` (PNG or JPEG), else `gray/`.
    pub fn rgb_path(&self) -> Result<PathBuf> {
        let candidates: Vec<PathBuf> = ["rgb", "gray"]
            .iter()
            .flat_map(|folder| {
                ["png", "jpg"].map(|ext| {
                    self.scene_dir
                        .join(folder)
                        .join(format!("{:06}.{ext}", self.im_id))
                })
            })
            .collect();
        candidates
            .iter()
            .find(|p| p.is_file())
            .cloned()
            .ok_or_else(|| BopError::MissingFile {
                path: candidates[0].clone(),
            })
    }

    /// The colour image, 8-bit sRGB; a `gray/` image has its value in all channels.
    pub fn rgb(&self) -> Result<image::RgbImage> {
        let path = self.rgb_path()?;
        let image = images::decode(&path)?.into_rgb8();
        images::check_size(&path, self.expected_size, image.dimensions())?;
        Ok(image)
    }

    /// Where [`Frame::depth_m`] reads: `depth/{im_id:06}.png`.
    pub fn depth_path(&self) -> PathBuf {
        self.scene_dir
            .join("depth")
            .join(format!("{:06}.png", self.im_id))
    }

    /// `depth/{im_id:06}.png` in metres (0 = no measurement).
    pub fn depth_m(&self) -> Result<DepthMap> {
        let path = self.depth_path();
        let depth = images::read_depth_m(&path, self.depth_scale)?;
        images::check_size(&path, self.expected_size, (depth.width, depth.height))?;
        Ok(depth)
    }

    /// The silhouette of ground-truth instance `gt_index`, occlusion ignored (`mask/`).
    pub fn mask(&self, gt_index: usize) -> Result<Mask> {
        self.read_mask("mask", gt_index)
    }

    /// The visible part of ground-truth instance `gt_index` (`mask_visib/`).
    pub fn mask_visib(&self, gt_index: usize) -> Result<Mask> {
        self.read_mask("mask_visib", gt_index)
    }

    fn read_mask(&self, folder: &str, gt_index: usize) -> Result<Mask> {
        let path = self
            .scene_dir
            .join(folder)
            .join(format!("{:06}_{gt_index:06}.png", self.im_id));
        let mask = images::read_mask(&path)?;
        images::check_size(&path, self.expected_size, (mask.width, mask.height))?;
        Ok(mask)
    }
}
