//! Ground-truth masks and `scene_gt_info.json` statistics of one object in
//! one frame, computed as bop_toolkit's `calc_gt_masks.py` and
//! `calc_gt_info.py` do.

use bop::{BBox, GtInfo, Mask};
use lie::{Camera, Se3};

use crate::raster::{rasterize, GBuffer, Instance, Model};

/// bop_toolkit's visibility tolerance δ for all datasets but ITODD, metres.
pub const BOP_VISIB_DELTA_M: f64 = 0.015;

/// An object's silhouette, its visible part, and their statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectGt {
    /// The whole silhouette inside the image, occlusion ignored (`mask/`).
    pub mask: Mask,
    /// The visible part (`mask_visib/`).
    pub mask_visib: Mask,
    pub info: GtInfo,
}

/// How to tell which pixels of an object's silhouette are visible.
#[derive(Clone, Copy, Debug)]
pub enum Visibility<'a> {
    /// Where instance `index` is the nearest surface of a rendering of the
    /// whole frame: exact for synthetic frames; for real frames without
    /// depth only the rendered objects occlude, so it is an upper bound.
    ZBuffer { frame: &'a GBuffer, index: u32 },
    /// bop_toolkit's `estimate_visib_mask_gt` in mode `bop19`: a pixel is
    /// visible where the rendered surface is at most `delta_m` behind the
    /// measured one, or where the measurement is missing. Compared as
    /// distances from the camera centre, as bop_toolkit does.
    MeasuredDepth { depth_m: &'a [f32], delta_m: f64 },
}

/// Masks and statistics of `model` at `cam_from_obj`. `measured_depth_m`
/// (metres, 0 = missing, row-major like the image) gives
/// `px_count_valid`; without it every silhouette pixel counts as valid.
pub fn object_gt(camera: &Camera, model: &Model, cam_from_obj: &Se3, visibility: Visibility, measured_depth_m: Option<&[f32]>) -> ObjectGt {
    let alone = AloneRender::new(camera, model, cam_from_obj);
    let (w, h) = (camera.width as usize, camera.height as usize);
    let k = camera.intrinsics;
    let mut mask = vec![false; w * h];
    let mut mask_visib = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let Some(z_model) = alone.depth_at(x as i64, y as i64) else { continue };
            mask[i] = true;
            mask_visib[i] = match visibility {
                Visibility::ZBuffer { frame, index } => frame.instance[i] == Some(index),
                Visibility::MeasuredDepth { depth_m, delta_m } => {
                    let z_test = f64::from(depth_m[i]);
                    let dist_per_depth = (((x as f64 - k.cx) / k.fx).powi(2) + ((y as f64 - k.cy) / k.fy).powi(2) + 1.0).sqrt();
                    z_test <= 0.0 || (f64::from(z_model) - z_test) * dist_per_depth <= delta_m
                }
            };
        }
    }
    let px_count_visib = mask_visib.iter().filter(|&&v| v).count() as u64;
    let px_count_valid = match measured_depth_m {
        Some(depth) => mask.iter().zip(depth).filter(|&(&m, &d)| m && d > 0.0).count(),
        None => mask.iter().filter(|&&m| m).count(),
    } as u64;
    let px_count_all = alone.gbuffer.instance.iter().filter(|i| i.is_some()).count() as u64;
    let empty = BBox { x: -1, y: -1, width: -1, height: -1 };
    // bop_toolkit leaves both boxes empty when nothing is visible.
    let (bbox_obj, bbox_visib) = if px_count_visib > 0 {
        let window = alone.gbuffer.instance.iter().enumerate().filter(|(_, i)| i.is_some()).map(|(j, _)| {
            let ww = alone.gbuffer.width as usize;
            (alone.x0 + (j % ww) as i64, alone.y0 + (j / ww) as i64)
        });
        let visible = mask_visib.iter().enumerate().filter(|(_, &v)| v).map(|(i, _)| ((i % w) as i64, (i / w) as i64));
        (BBox::of_pixels(window).unwrap_or(empty), BBox::of_pixels(visible).unwrap_or(empty))
    } else {
        (empty, empty)
    };
    let visib_fract = if px_count_all > 0 { px_count_visib as f64 / px_count_all as f64 } else { 0.0 };
    let to_mask = |inside| Mask { width: camera.width, height: camera.height, inside };
    ObjectGt {
        mask: to_mask(mask),
        mask_visib: to_mask(mask_visib),
        info: GtInfo { bbox_obj, bbox_visib, px_count_all, px_count_valid, px_count_visib, visib_fract },
    }
}


/// One object drawn alone on the part of bop_toolkit's enlarged canvas
/// (the image extended by its own size on every side, so that truncated
/// objects are counted whole) that its projection can reach.
struct AloneRender {
    /// Image coordinates of the window's top-left pixel.
    x0: i64,
    y0: i64,
    gbuffer: GBuffer,
}

impl AloneRender {
    fn new(camera: &Camera, model: &Model, cam_from_obj: &Se3) -> Self {
        let (w, h) = (i64::from(camera.width), i64::from(camera.height));
        let canvas = (-w, -h, 2 * w - 1, 2 * h - 1);
        let k = camera.intrinsics;
        let mut bounds = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        let mut behind = false;
        for v in model.vertices_m() {
            let p = cam_from_obj.transform(&v.cast::<f64>());
            if p.z <= 0.0 {
                behind = true;
                continue;
            }
            let [u, vv] = k.project(&p);
            let (u, vv) = (u.clamp(-1e9, 1e9), vv.clamp(-1e9, 1e9));
            bounds = (bounds.0.min(u.floor() as i64), bounds.1.min(vv.floor() as i64), bounds.2.max(u.ceil() as i64), bounds.3.max(vv.ceil() as i64));
        }
        // Triangles crossing the camera plane project without bound.
        if behind {
            bounds = canvas;
        }
        let (x0, y0) = (bounds.0.max(canvas.0), bounds.1.max(canvas.1));
        let (x1, y1) = (bounds.2.min(canvas.2), bounds.3.min(canvas.3));
        if x0 > x1 || y0 > y1 {
            let gbuffer = GBuffer { width: 0, height: 0, depth_m: vec![], instance: vec![], albedo: vec![], normal_cam: vec![] };
            return Self { x0: 0, y0: 0, gbuffer };
        }
        let (ww, wh) = ((x1 - x0 + 1) as u32, (y1 - y0 + 1) as u32);
        let window = lie::Camera::new(lie::Intrinsics { cx: k.cx - x0 as f64, cy: k.cy - y0 as f64, ..k }, ww, wh);
        let gbuffer = rasterize(&window, &[Instance { model, cam_from_obj: *cam_from_obj }]);
        Self { x0, y0, gbuffer }
    }

    /// Rendered depth at image pixel (x, y), if the object covers it.
    fn depth_at(&self, x: i64, y: i64) -> Option<f32> {
        let (wx, wy) = (x - self.x0, y - self.y0);
        if wx < 0 || wy < 0 || wx >= i64::from(self.gbuffer.width) || wy >= i64::from(self.gbuffer.height) {
            return None;
        }
        let j = wy as usize * self.gbuffer.width as usize + wx as usize;
        self.gbuffer.instance[j].map(|_| self.gbuffer.depth_m[j])
    }
}
