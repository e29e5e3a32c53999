//! Steps 2 and 3 of the renderer: per-tile lists in depth order, then
//! front-to-back alpha blending per pixel (`docs/renderer.md`, "Order" and
//! "Rasterization").

use lie::Camera;
use rayon::prelude::*;

use super::Projection;
use crate::render_output::RenderOutput;
use crate::render_settings::RenderSettings;

/// Tiles are `TILE_SIZE × TILE_SIZE` pixels unless a caller says otherwise
/// ([`super::project_tiled`], [`super::render_frame_tiled`]: the GPU
/// renderer's `render::TileSize`, 8 on CPU adapters).
pub const TILE_SIZE: u32 = 16;
/// Contributions below this alpha are skipped.
pub(crate) const MIN_ALPHA: f64 = 1.0 / 255.0;
/// Alpha of a single splat is capped here so that T never reaches 0.
pub(crate) const MAX_ALPHA: f64 = 0.99;
/// A pixel stops once T would fall below this.
pub(crate) const MIN_TRANSMITTANCE: f64 = 1e-4;

/// The visible Gaussians reaching each tile ([`super::ProjectedGaussian::reaches_tile`]), front to back.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TileLists {
    /// Pixels per tile side.
    pub tile_size: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
    /// `lists[ty * tiles_x + tx]`: Gaussian indices in `(depth, index)` order.
    pub lists: Vec<Vec<u32>>,
}

/// Builds the per-tile lists: visible Gaussians ordered by `(depth, index)`;
/// `tile_size` must be the one `projections` were made with.
pub fn tile_lists(projections: &[Projection], camera: &Camera, tile_size: u32) -> TileLists {
    let tiles_x = camera.width.div_ceil(tile_size);
    let tiles_y = camera.height.div_ceil(tile_size);
    let mut order: Vec<(f64, u32)> = projections
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.visible().map(|g| (g.depth, i as u32)))
        .collect();
    // Depths are finite (the projection checked), so total_cmp is the numeric order.
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut lists = vec![Vec::new(); (tiles_x * tiles_y) as usize];
    for &(_, i) in &order {
        let Some(g) = projections[i as usize].visible() else {
            continue;
        };
        let r = g.tile_rect;
        for ty in r.y_min..r.y_max {
            for tx in (r.x_min..r.x_max).filter(|&tx| g.reaches_tile(tx, ty, tile_size)) {
                lists[(ty * tiles_x + tx) as usize].push(i);
            }
        }
    }
    TileLists {
        tile_size,
        tiles_x,
        tiles_y,
        lists,
    }
}

/// The rendered images in f64 (what [`RenderOutput`] holds in f32), row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RasterImages {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f64; 3]>,
    pub depth: Vec<f64>,
    pub alpha: Vec<f64>,
    pub nocs: Vec<[f64; 3]>,
    pub final_transmittance: Vec<f64>,
    pub last_contributor: Vec<u32>,
}

impl RasterImages {
    pub fn to_render_output(&self) -> RenderOutput {
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect();
        let rgbs = |v: &[[f64; 3]]| v.iter().map(|c| c.map(|x| x as f32)).collect();
        RenderOutput {
            width: self.width,
            height: self.height,
            rgb: rgbs(&self.rgb),
            depth: f32s(&self.depth),
            alpha: f32s(&self.alpha),
            nocs: rgbs(&self.nocs),
            final_transmittance: f32s(&self.final_transmittance),
            last_contributor: self.last_contributor.clone(),
        }
    }
}

/// One pixel's blend result.
#[derive(Clone, Copy, Debug, Default)]
struct Pixel {
    rgb: [f64; 3],
    depth: f64,
    nocs: [f64; 3],
    transmittance: f64,
    last_contributor: u32,
}

/// The splat of `g` at pixel `(x, y)`, before the 0.99 cap: `None` where the
/// rasterizer skips it (power > 0 or alpha < 1/255). Shared with the
/// backward pass so that both skip exactly the same entries.
pub(crate) struct Splat {
    /// `mean2d − pixel`.
    pub d: [f64; 2],
    /// `exp(power)`.
    pub gauss: f64,
    /// `opacity·gauss`, uncapped.
    pub raw_alpha: f64,
    pub alpha: f64,
}

pub(crate) fn splat_at(g: &super::ProjectedGaussian, x: u32, y: u32) -> Option<Splat> {
    let d = [g.mean2d[0] - f64::from(x), g.mean2d[1] - f64::from(y)];
    let [cx, cy, cz] = g.conic;
    let power = -0.5 * (cx * d[0] * d[0] + cz * d[1] * d[1]) - cy * d[0] * d[1];
    if power > 0.0 {
        return None;
    }
    let gauss = power.exp();
    let raw_alpha = g.opacity * gauss;
    let alpha = raw_alpha.min(MAX_ALPHA);
    (alpha >= MIN_ALPHA).then_some(Splat {
        d,
        gauss,
        raw_alpha,
        alpha,
    })
}

/// Pixels `(x, y)` of tile `tile` that lie inside the image, row by row.
pub(crate) fn tile_pixels(
    tiles: &TileLists,
    tile: usize,
    camera: &Camera,
) -> impl Iterator<Item = (u32, u32)> {
    let (tx, ty) = (tile as u32 % tiles.tiles_x, tile as u32 / tiles.tiles_x);
    let size = tiles.tile_size;
    let xs = tx * size..((tx + 1) * size).min(camera.width);
    let ys = ty * size..((ty + 1) * size).min(camera.height);
    ys.flat_map(move |y| xs.clone().map(move |x| (x, y)))
}

fn blend_pixel(projections: &[Projection], list: &[u32], x: u32, y: u32) -> Pixel {
    let mut px = Pixel {
        transmittance: 1.0,
        ..Pixel::default()
    };
    for (j, &gi) in list.iter().enumerate() {
        let Some(g) = projections[gi as usize].visible() else {
            continue;
        };
        let Some(s) = splat_at(g, x, y) else { continue };
        let test_t = px.transmittance * (1.0 - s.alpha);
        if test_t < MIN_TRANSMITTANCE {
            break;
        }
        let w = s.alpha * px.transmittance;
        for ch in 0..3 {
            px.rgb[ch] += w * g.rgb[ch];
            px.nocs[ch] += w * g.nocs[ch];
        }
        px.depth += w * g.depth;
        px.transmittance = test_t;
        px.last_contributor = j as u32 + 1;
    }
    px
}

/// Blends every pixel of the image (parallel over tiles).
pub fn rasterize(
    projections: &[Projection],
    tiles: &TileLists,
    camera: &Camera,
    settings: &RenderSettings,
) -> RasterImages {
    let per_tile: Vec<Vec<((u32, u32), Pixel)>> = (0..tiles.lists.len())
        .into_par_iter()
        .map(|t| {
            let list = &tiles.lists[t];
            tile_pixels(tiles, t, camera)
                .map(|(x, y)| ((x, y), blend_pixel(projections, list, x, y)))
                .collect()
        })
        .collect();

    let n = (camera.width as usize) * (camera.height as usize);
    let mut out = RasterImages {
        width: camera.width,
        height: camera.height,
        rgb: vec![[0.0; 3]; n],
        depth: vec![0.0; n],
        alpha: vec![0.0; n],
        nocs: vec![[0.0; 3]; n],
        final_transmittance: vec![0.0; n],
        last_contributor: vec![0; n],
    };
    let background = settings.background.map(f64::from);
    for ((x, y), px) in per_tile.into_iter().flatten() {
        let idx = y as usize * camera.width as usize + x as usize;
        out.rgb[idx] = std::array::from_fn(|ch| px.rgb[ch] + px.transmittance * background[ch]);
        out.depth[idx] = px.depth;
        out.alpha[idx] = 1.0 - px.transmittance;
        out.nocs[idx] = px.nocs;
        out.final_transmittance[idx] = px.transmittance;
        out.last_contributor[idx] = px.last_contributor;
    }
    out
}
