//! Step 1 of the renderer: each Gaussian to a 2D splat (`docs/renderer.md`,
//! "Projection, per Gaussian i").

use lie::{Camera, Se3};
use nalgebra::{Matrix2x3, Matrix3, Vector3};
use rayon::prelude::*;

use super::{effective_sh_degree, nocs_box, validate, RenderError, TILE_SIZE};
use crate::model::GaussianModel;
use crate::render_settings::{low_pass, LowPass, RenderSettings};
use crate::sh;

/// The Jacobian's clamp lets a Gaussian's centre go this far (as a fraction
/// of the half field of view) outside the image before J stops following it.
const CLAMP_MARGIN: f64 = 0.3;

/// Why a Gaussian draws nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CullReason {
    /// Camera-frame z ≤ `near`.
    BehindNear,
    /// The dilated 2D covariance has det ≤ 0.
    SingularCovariance,
    /// Its tile rectangle is empty (entirely outside the image).
    OffScreen,
    /// Opacity ≤ 1/255: its alpha never reaches the rasterizer's threshold.
    Transparent,
}

/// Tiles `[x_min, x_max) × [y_min, y_max)` a splat touches, in tile units.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileRect {
    pub x_min: u32,
    pub x_max: u32,
    pub y_min: u32,
    pub y_max: u32,
}

impl TileRect {
    pub fn contains(&self, tile_x: u32, tile_y: u32) -> bool {
        (self.x_min..self.x_max).contains(&tile_x) && (self.y_min..self.y_max).contains(&tile_y)
    }

    fn is_empty(&self) -> bool {
        self.x_min >= self.x_max || self.y_min >= self.y_max
    }
}

/// One visible Gaussian after projection, with every intermediate the
/// backward pass needs.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectedGaussian {
    /// Unit quaternion (w, x, y, z) and its rotation `Rg`.
    pub unit_quaternion: [f64; 4],
    pub rotation_obj: Matrix3<f64>,
    /// Standard deviations `s = exp(log_scales)` (model units).
    pub scales: Vector3<f64>,
    /// `Σ = Rg·diag(s²)·Rgᵀ`, object frame.
    pub cov_obj: Matrix3<f64>,
    /// Mean in the camera frame `p = R·μ + t`.
    pub p_cam: Vector3<f64>,
    /// `Σc = R·Σ·Rᵀ`, camera frame.
    pub cov_cam: Matrix3<f64>,
    /// The (clamped) projection Jacobian `J`, pixels per model unit.
    pub jacobian: Matrix2x3<f64>,
    /// Whether the x / y clamp of `J` was active (then `J` ignores p.x / p.y).
    pub jacobian_clamped: [bool; 2],
    /// Dilated 2D covariance `(a, b, c)` = (Σ2₀₀ + total₀, Σ2₀₁, Σ2₁₁ +
    /// total₁), pixels² ([`LowPass::total`]; 0.3 at native resolution).
    pub cov2d: [f64; 3],
    /// Inverse of the dilated covariance, `(c, −b, a)/det`.
    pub conic: [f64; 3],
    /// `ceil(max(extent))`, pixels (≥ 1; 0 marks a culled Gaussian on the GPU).
    pub radius: u32,
    /// Half-widths in x and y of the box around `mean2d` outside which the
    /// splat's alpha is below 1/255 (pixels).
    pub extent: [f64; 2],
    /// Pixel position of the centre (pixel centres are integers).
    pub mean2d: [f64; 2],
    pub tile_rect: TileRect,
    /// Unit direction from the camera centre to the mean, object frame.
    pub view_dir: Vector3<f64>,
    /// `|μ − c_obj|` before normalisation (model units).
    pub view_distance: f64,
    /// SH colour + 0.5, each channel clamped to ≥ 0.
    pub rgb: [f64; 3],
    /// Channels the clamp changed (their colour gradient is zero).
    pub rgb_clamped: [bool; 3],
    /// `sigmoid(logit)·opacity_scale`: what the rasterizer composites.
    pub opacity: f64,
    /// [`low_pass`]'s `sqrt(det(Σ2 + native)/det(Σ2 + total))`; exactly 1
    /// without a box filter.
    pub opacity_scale: f64,
    /// Camera-frame z (model units).
    pub depth: f64,
    pub nocs: [f64; 3],
}

/// Slack of [`ProjectedGaussian::reaches_rect`] in d², relative to `1 + τ`
/// (`REACH_SLACK` of `shaders/render_common.wgsl`): above the f32 rounding of
/// the GPU's copy of the test, so that both keep a tile the rasterizer could
/// draw in.
const REACH_SLACK: f64 = 1e-3;

impl ProjectedGaussian {
    /// Whether the splat's alpha can reach the rasterizer's 1/255 somewhere in
    /// the rectangle `[lo, hi]` of pixel positions: whether the ellipse
    /// `d² ≤ τ = 2·ln(255·opacity)` (`d² = Δᵀ·conic·Δ`) meets it, up to
    /// [`REACH_SLACK`]. The form is convex: off the mean, its least value on
    /// the rectangle lies on an edge, at the edge's clamped 1D minimiser. Tile
    /// lists hold only the tiles a splat reaches (the GPU's `reaches_rect`).
    pub fn reaches_rect(&self, lo: [f64; 2], hi: [f64; 2]) -> bool {
        self.reach_margin(lo, hi) >= 0.0
    }

    /// How far (in d²) the rectangle `[lo, hi]` lies inside the reach of
    /// [`Self::reaches_rect`]: `τ + slack − min d²`, ≥ 0 where it reaches. Near
    /// 0, f32 arithmetic may decide the other way.
    pub fn reach_margin(&self, lo: [f64; 2], hi: [f64; 2]) -> f64 {
        let [cx, cy, cz] = self.conic;
        let a = [lo[0] - self.mean2d[0], lo[1] - self.mean2d[1]];
        let b = [hi[0] - self.mean2d[0], hi[1] - self.mean2d[1]];
        let form = |x: f64, y: f64| cx * x * x + 2.0 * cy * x * y + cz * y * y;
        let inside = a[0] <= 0.0 && a[1] <= 0.0 && b[0] >= 0.0 && b[1] >= 0.0;
        let d2 = if inside {
            0.0
        } else {
            let on_x = [a[0], b[0]].map(|x| form(x, (-cy * x / cz).clamp(a[1], b[1])));
            let on_y = [a[1], b[1]].map(|y| form((-cy * y / cx).clamp(a[0], b[0]), y));
            on_x.into_iter().chain(on_y).fold(f64::INFINITY, f64::min)
        };
        let tau = 2.0 * (255.0 * self.opacity).ln();
        tau + REACH_SLACK * (1.0 + tau) - d2
    }

    /// Whether the splat reaches tile `(tx, ty)` of `tile_size` pixels (its
    /// pixel centres `tile_size·t ..= tile_size·t + tile_size − 1` on each axis).
    pub fn reaches_tile(&self, tx: u32, ty: u32, tile_size: u32) -> bool {
        self.tile_reach_margin(tx, ty, tile_size) >= 0.0
    }

    /// [`Self::reach_margin`] of tile `(tx, ty)`.
    pub fn tile_reach_margin(&self, tx: u32, ty: u32, tile_size: u32) -> f64 {
        let lo = [f64::from(tx * tile_size), f64::from(ty * tile_size)];
        let last = f64::from(tile_size - 1);
        self.reach_margin(lo, [lo[0] + last, lo[1] + last])
    }
}

/// What projection made of one Gaussian.
#[derive(Clone, Debug, PartialEq)]
pub enum Projection {
    Visible(Box<ProjectedGaussian>),
    Culled(CullReason),
}

impl Projection {
    pub fn visible(&self) -> Option<&ProjectedGaussian> {
        match self {
            Projection::Visible(g) => Some(g),
            Projection::Culled(_) => None,
        }
    }
}

/// Projects every Gaussian of `model` (one entry per Gaussian, in model order),
/// with [`TILE_SIZE`] tiles. Checks the input first (see [`RenderError`]).
pub fn project(
    model: &GaussianModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<Vec<Projection>, RenderError> {
    project_tiled(model, cam_from_obj, camera, settings, TILE_SIZE)
}

/// [`project`] with tiles of `tile_size` pixels (the GPU renderer's choice).
pub fn project_tiled(
    model: &GaussianModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
    tile_size: u32,
) -> Result<Vec<Projection>, RenderError> {
    validate(model, cam_from_obj, camera, settings)?;
    if tile_size == 0 {
        return Err(RenderError::InvalidSettings("the tile size must be at least 1 pixel".into()));
    }
    let ctx = Context {
        tile_size,
        model,
        cam_from_obj,
        camera,
        low_pass: low_pass(settings.pixel_scale).map_err(RenderError::InvalidSettings)?,
        near: settings.near,
        sh_degree: effective_sh_degree(model, settings),
        nocs_box: nocs_box(model, settings)?,
        cam_centre_obj: cam_from_obj.inverse().translation,
    };
    (0..model.len())
        .into_par_iter()
        .map(|i| ctx.project_one(i))
        .collect()
}

struct Context<'a> {
    tile_size: u32,
    model: &'a GaussianModel,
    cam_from_obj: &'a Se3,
    camera: &'a Camera,
    low_pass: LowPass,
    near: f64,
    sh_degree: u32,
    nocs_box: ([f64; 3], [f64; 3]),
    /// `c_obj = −Rᵀ·t`.
    cam_centre_obj: Vector3<f64>,
}

impl Context<'_> {
    fn project_one(&self, i: usize) -> Result<Projection, RenderError> {
        let model = self.model;
        let k = self.camera.intrinsics;
        let r = self.cam_from_obj.rotation.matrix();
        let mean = Vector3::from(model.means[i].map(f64::from));

        let p = self.cam_from_obj.transform(&mean);
        if p.z <= self.near {
            return Ok(Projection::Culled(CullReason::BehindNear));
        }

        let unit_quaternion = normalized_quaternion(model.rotations[i]);
        let rotation_obj = quaternion_matrix(unit_quaternion);
        let scales = Vector3::from(model.log_scales[i].map(|v| f64::from(v).exp()));
        let cov_obj = rotation_obj
            * Matrix3::from_diagonal(&scales.component_mul(&scales))
            * rotation_obj.transpose();
        let cov_cam = r * cov_obj * r.transpose();

        let (jacobian, jacobian_clamped) = projection_jacobian(self.camera, &p);
        let cov2 = jacobian * cov_cam * jacobian.transpose();
        let filter = self.low_pass.total;
        let (a, b, c) = (
            cov2[(0, 0)] + filter[0],
            cov2[(0, 1)],
            cov2[(1, 1)] + filter[1],
        );
        let det = a * c - b * b;
        if !det.is_finite() {
            return Err(RenderError::ProjectionOverflow {
                index: i,
                what: "2D covariance",
            });
        }
        if det <= 0.0 {
            return Ok(Projection::Culled(CullReason::SingularCovariance));
        }
        let conic = [c / det, -b / det, a / det];
        let opacity_scale = if self.low_pass.filters() {
            let native = self.low_pass.native;
            let det_native =
                (cov2[(0, 0)] + native[0]) * (cov2[(1, 1)] + native[1]) - cov2[(0, 1)].powi(2);
            (det_native / det).sqrt()
        } else {
            1.0
        };
        let opacity = sigmoid(f64::from(model.opacity_logits[i])) * opacity_scale;
        // alpha = opacity·exp(−d²/2) ≥ 1/255 exactly where d² ≤ τ (d the
        // Mahalanobis distance under the dilated covariance); that ellipse's
        // bounding box has half-widths sqrt(τ·a) and sqrt(τ·c).
        let tau = 2.0 * (255.0 * opacity).ln();
        if !(tau > 0.0) {
            return Ok(Projection::Culled(CullReason::Transparent));
        }
        let extent = [(tau * a).sqrt(), (tau * c).sqrt()];
        let mean2d = [k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy];
        if !(extent.iter().chain(&mean2d).all(|v| v.is_finite())) {
            return Err(RenderError::ProjectionOverflow {
                index: i,
                what: "2D mean or extent",
            });
        }
        let tile_rect = tile_rect(self.camera, self.tile_size, mean2d, extent);
        if tile_rect.is_empty() {
            return Ok(Projection::Culled(CullReason::OffScreen));
        }

        let view = mean - self.cam_centre_obj;
        let view_distance = view.norm();
        let view_dir = view / view_distance;
        let k_sh = model.sh_coeffs_per_gaussian();
        let sh_rgb = sh::eval(
            self.sh_degree,
            &model.sh[i * k_sh..(i + 1) * k_sh],
            view_dir.into(),
        );
        let rgb_raw = sh_rgb.map(|v| v + 0.5);
        let rgb_clamped = rgb_raw.map(|v| v < 0.0);
        let rgb = rgb_raw.map(|v| v.max(0.0));
        let (lo, hi) = self.nocs_box;
        let nocs = std::array::from_fn(|a| normalise_into(mean[a], lo[a], hi[a]));

        Ok(Projection::Visible(Box::new(ProjectedGaussian {
            unit_quaternion,
            rotation_obj,
            scales,
            cov_obj,
            p_cam: p,
            cov_cam,
            jacobian,
            jacobian_clamped,
            cov2d: [a, b, c],
            conic,
            // Saturates for absurd sizes, which then cover every tile anyway.
            radius: extent[0].max(extent[1]).ceil() as u32,
            extent,
            mean2d,
            tile_rect,
            view_dir,
            view_distance,
            rgb,
            rgb_clamped,
            opacity,
            opacity_scale,
            depth: p.z,
            nocs,
        })))
    }
}

pub(crate) fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `(v − lo)/(hi − lo)`; an axis of zero extent (a flat or one-Gaussian
/// model) maps to its middle, 0.5, instead of 0/0.
pub(crate) fn normalise_into(v: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        (v - lo) / (hi - lo)
    } else {
        0.5
    }
}

/// The quaternion (w, x, y, z) divided by its norm (nonzero: checked by `validate`).
pub(crate) fn normalized_quaternion(q: [f32; 4]) -> [f64; 4] {
    let q = q.map(f64::from);
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

/// Rotation matrix of a unit quaternion (w, x, y, z).
pub(crate) fn quaternion_matrix([w, x, y, z]: [f64; 4]) -> Matrix3<f64> {
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// `J` of the pinhole projection at `p`, with gsplat's clamp of the
/// direction to a little beyond the image, which keeps J bounded for
/// Gaussians far outside the view. Also returns whether each clamp was active.
fn projection_jacobian(camera: &Camera, p: &Vector3<f64>) -> (Matrix2x3<f64>, [bool; 2]) {
    let k = camera.intrinsics;
    let clamp_axis = |coord: f64, size: u32, f: f64, c: f64| {
        let size = f64::from(size);
        let margin = CLAMP_MARGIN * 0.5 * size / f;
        let (lim_neg, lim_pos) = (c / f + margin, (size - c) / f + margin);
        let ratio = coord / p.z;
        let clamped = ratio < -lim_neg || ratio > lim_pos;
        (p.z * ratio.clamp(-lim_neg, lim_pos), clamped)
    };
    let (tx, clamped_x) = clamp_axis(p.x, camera.width, k.fx, k.cx);
    let (ty, clamped_y) = clamp_axis(p.y, camera.height, k.fy, k.cy);
    let z2 = p.z * p.z;
    let j = Matrix2x3::new(
        k.fx / p.z,
        0.0,
        -k.fx * tx / z2,
        0.0,
        k.fy / p.z,
        -k.fy * ty / z2,
    );
    (j, [clamped_x, clamped_y])
}

/// The tiles holding a pixel centre within `extent` of `(u, v)`.
fn tile_rect(camera: &Camera, tile_size: u32, [u, v]: [f64; 2], [ex, ey]: [f64; 2]) -> TileRect {
    let tile = f64::from(tile_size);
    let tiles_x = camera.width.div_ceil(tile_size);
    let tiles_y = camera.height.div_ceil(tile_size);
    // f64 → u32 casts saturate, and the clamp to [0, tiles] is what the spec asks.
    let to_tile =
        |coord: f64, tiles: u32| (coord / tile).floor().clamp(0.0, f64::from(tiles)) as u32;
    TileRect {
        x_min: to_tile(u - ex, tiles_x),
        x_max: to_tile(u + ex + tile, tiles_x),
        y_min: to_tile(v - ey, tiles_y),
        y_max: to_tile(v + ey + tile, tiles_y),
    }
}
