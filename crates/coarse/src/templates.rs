//! Template hypotheses: the coarse pose from the object model alone.
//!
//! A bank holds, for thousands of rotations of the object (viewpoints on a
//! sphere × in-plane turns), a small descriptor of how the object looks:
//! its silhouette on a 32 × 32 grid and its colours on an 8 × 8 grid,
//! both in the square around the silhouette's box, so that they do not
//! depend on how far the object is. An observed mask crop (and its
//! colours) is described the same way; the best-matching entries become
//! pose hypotheses: the entry's rotation, turned toward the ray the object
//! is seen along, at the depth where the entry's box has the observed
//! box's size.
//!
//! Rendering is not done here (this crate has no GPU): the caller renders
//! each of [`view_rotations`] with [`TemplateGeometry::cam_from_obj`] and
//! [`TemplateGeometry::intrinsics`] and hands the images to
//! [`TemplateBankBuilder::add_view`]. In-plane turns come from turning
//! the rendered image about the principal point (exact for a camera turned
//! about its optical axis), not from rendering again.
//!
//! Units: metres, pixels (pixel centres at integer coordinates).

use std::io::{Read, Write};
use std::path::Path;

use bytemuck::{Pod, Zeroable};
use lie::{Intrinsics, Matrix3, Se3, So3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{CoarseError, Result};

/// Cells per side of the silhouette descriptor (one `u32` of bits per row).
pub const SILHOUETTE_SIDE: usize = 32;
/// Cells per side of the colour descriptor; each covers 4 × 4 silhouette cells.
pub const COLOUR_SIDE: usize = 8;
const COLOUR_CELLS: usize = COLOUR_SIDE * COLOUR_SIDE;
const CELL_GROUP: usize = SILHOUETTE_SIDE / COLOUR_SIDE;
/// Samples per cell side (3 × 3 per cell): a cell is inside when most of them are.
const SAMPLES: usize = 3;
/// Normalised colours are stored as `i8` of this many steps per standard deviation.
const COLOUR_STEPS: f32 = 32.0;
const FILE_MAGIC: &[u8; 8] = b"GS2PTPL1";

/// How a bank is made.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TemplateOptions {
    /// Viewpoints on the sphere (a Fibonacci lattice).
    pub views: usize,
    /// In-plane turns of each viewpoint, evenly spaced over 360°.
    pub in_plane_turns: usize,
    /// Side of each rendered view, pixels.
    pub render_side_px: u32,
}

impl Default for TemplateOptions {
    /// 600 viewpoints (≈ 8° apart) × 36 turns (10°): 21,600 rotations.
    fn default() -> Self {
        Self { views: 600, in_plane_turns: 36, render_side_px: 64 }
    }
}

impl TemplateOptions {
    fn check(&self) -> Result<()> {
        let bad = |field, reason: &str| Err(CoarseError::InvalidOption { field, reason: reason.into() });
        if self.views == 0 {
            return bad("views", "at least one viewpoint is needed");
        }
        if self.in_plane_turns == 0 {
            return bad("in_plane_turns", "at least one in-plane turn is needed");
        }
        if !(16..=1024).contains(&self.render_side_px) {
            return bad("render_side_px", "must be 16 to 1024");
        }
        Ok(())
    }
}

/// The camera every view is rendered with: looking at the centre of the
/// model's box from `distance_m`, with the focal length that makes the
/// box's diagonal 80 % of the image side. The distance is ten radii so
/// that the perspective is as weak as a real frame's (an object of 10 cm
/// seen from 0.5–1.5 m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TemplateGeometry {
    /// Object frame, metres.
    pub centre_m: [f64; 3],
    pub distance_m: f64,
    pub focal_px: f64,
    pub side_px: u32,
}

impl TemplateGeometry {
    /// For a model whose points lie in the object-frame box `min_m..max_m`.
    pub fn for_box(min_m: Vector3<f64>, max_m: Vector3<f64>, side_px: u32) -> Result<Self> {
        let radius = 0.5 * (max_m - min_m).norm();
        if !(radius.is_finite() && radius > 0.0) {
            return Err(CoarseError::InvalidBox(format!("min {min_m:?} max {max_m:?}: the model has no extent")));
        }
        let centre = 0.5 * (min_m + max_m);
        let distance_m = 10.0 * radius;
        let focal_px = 0.8 * f64::from(side_px) * distance_m / (2.0 * radius);
        Ok(Self { centre_m: [centre.x, centre.y, centre.z], distance_m, focal_px, side_px })
    }

    fn centre(&self) -> Vector3<f64> {
        Vector3::from(self.centre_m)
    }

    /// The pinhole camera of the rendered views, principal point in the middle.
    pub fn intrinsics(&self) -> Intrinsics {
        let c = 0.5 * (f64::from(self.side_px) - 1.0);
        Intrinsics { fx: self.focal_px, fy: self.focal_px, cx: c, cy: c }
    }

    /// The pose that shows the model turned by `rotation` with its box
    /// centre on the optical axis at `distance_m`.
    pub fn cam_from_obj(&self, rotation: &So3) -> Se3 {
        Se3::new(*rotation, Vector3::new(0.0, 0.0, self.distance_m) - rotation.transform(&self.centre()))
    }
}

/// Camera rotations (`cam_from_obj`) that look at the object from `n`
/// directions of a Fibonacci lattice, each with an arbitrary fixed roll.
pub fn view_rotations(n: usize) -> Vec<So3> {
    let golden_angle = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden_angle * i as f64;
            // Where the camera sits, seen from the object; it looks back along −position.
            let position = Vector3::new(r * phi.cos(), r * phi.sin(), z);
            rotation_looking_along(&(-position))
        })
        .collect()
}

/// A camera rotation whose optical axis (camera z) is `forward` (object
/// frame, unit): its rows are the camera axes in object coordinates.
fn rotation_looking_along(forward: &Vector3<f64>) -> So3 {
    let helper = if forward.z.abs() < 0.9 { Vector3::z() } else { Vector3::x() };
    let x = (helper - forward * helper.dot(forward)).normalize();
    let y = forward.cross(&x);
    let m = Matrix3::from_rows(&[x.transpose(), y.transpose(), forward.transpose()]);
    So3::from_matrix(&m).expect("orthonormal by construction")
}

/// The rotation that turns the optical axis onto the unit vector `d` by
/// the shortest way: what a camera turned to look along `d` adds.
fn rotation_onto(d: &Vector3<f64>) -> So3 {
    let z = Vector3::z();
    let axis = z.cross(d);
    let s = axis.norm();
    if s < 1e-12 {
        return So3::identity();
    }
    So3::exp(&(axis / s * s.atan2(z.dot(d))))
}

/// One rendered view (`side_px` × `side_px`, row-major): alpha and the
/// colour the object shows where it is seen (not premultiplied).
pub struct RenderedView<'a> {
    pub alpha: &'a [f32],
    pub rgb: &'a [[f32; 3]],
}

/// What a frame shows of the target: its mask, its colours, and pixels
/// where the object may be hidden (other objects' masks); the image's
/// border counts as hidden too.
#[derive(Clone, Copy, Debug)]
pub struct TemplateObservation<'a> {
    pub width: u32,
    pub height: u32,
    pub mask: &'a [bool],
    pub rgb: &'a [[f32; 3]],
    pub hidden: Option<&'a [bool]>,
}

/// One entry of the bank, as stored in the file.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Entry {
    /// `cam_from_obj` rotation, row-major.
    rotation: [f32; 9],
    /// Side of the square around the silhouette's box, pixels of the geometry's camera.
    square_px: f32,
    /// (principal point − the square's centre) / its side.
    centre_offset: [f32; 2],
    /// `u32` row `j`, bit `i`: silhouette cell `(i, j)` is inside.
    silhouette: [u32; SILHOUETTE_SIDE],
    /// Bit `k`: colour cell `k` (row-major) has a colour.
    colour_valid: [u32; 2],
    /// Per colour cell and channel, (colour − mean) / std over the cells, × [`COLOUR_STEPS`].
    colour: [i8; COLOUR_CELLS * 3],
}

/// A descriptor of one crop, observed or rendered.
struct Descriptor {
    square_px: f64,
    /// Centre of the square, pixels.
    centre: [f64; 2],
    silhouette: [u32; SILHOUETTE_SIDE],
    /// Cells whose content is unknown (hidden), observations only.
    unknown: [u32; SILHOUETTE_SIDE],
    colour_valid: [u32; 2],
    colour: [i8; COLOUR_CELLS * 3],
}

/// A pose hypothesis from the bank.
#[derive(Clone, Debug, PartialEq)]
pub struct TemplateHypothesis {
    /// Metres.
    pub cam_from_obj: Se3,
    /// The match score (higher is better): silhouette IoU minus the colour penalty.
    pub score: f64,
    /// The silhouette IoU alone, 0 to 1.
    pub silhouette_iou: f64,
    /// Index of the bank entry.
    pub entry: usize,
}

/// How an observation is matched.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchOptions {
    /// Hypotheses returned, best first.
    pub hypotheses: usize,
    /// Weight of the mean absolute difference of normalised colours (in
    /// standard deviations) subtracted from the silhouette IoU.
    pub colour_weight: f64,
    /// Hypotheses are at least this far apart in rotation, degrees.
    pub min_separation_deg: f64,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self { hypotheses: 8, colour_weight: 0.1, min_separation_deg: 15.0 }
    }
}

#[derive(Serialize, Deserialize)]
struct FileHeader {
    geometry: TemplateGeometry,
    options: TemplateOptions,
    /// Names the model the bank was made from (the caller's hash of its file).
    model_fingerprint: u64,
    entries: usize,
}

/// The templates of one object model.
pub struct TemplateBank {
    geometry: TemplateGeometry,
    options: TemplateOptions,
    model_fingerprint: u64,
    entries: Vec<Entry>,
}

/// Collects the rendered views of [`view_rotations`] into a bank.
pub struct TemplateBankBuilder {
    bank: TemplateBank,
}

impl TemplateBankBuilder {
    pub fn new(geometry: TemplateGeometry, options: TemplateOptions, model_fingerprint: u64) -> Result<Self> {
        options.check()?;
        if geometry.side_px != options.render_side_px {
            return Err(CoarseError::InvalidOption { field: "render_side_px", reason: "differs from the geometry's side".into() });
        }
        Ok(Self { bank: TemplateBank { geometry, options, model_fingerprint, entries: Vec::new() } })
    }

    /// Adds the view rendered at `geometry.cam_from_obj(rotation)`, turned
    /// in-plane `options.in_plane_turns` times. A view in which nothing is
    /// seen adds nothing.
    pub fn add_view(&mut self, rotation: &So3, view: &RenderedView) -> Result<()> {
        let side = self.bank.geometry.side_px as usize;
        for (what, len) in [("rendered alpha", view.alpha.len()), ("rendered rgb", view.rgb.len())] {
            if len != side * side {
                return Err(CoarseError::ShapeMismatch { what, expected: format!("{side}×{side}"), got: len.to_string() });
            }
        }
        let pp = 0.5 * (side as f64 - 1.0);
        let turns = self.bank.options.in_plane_turns;
        let mut alpha = vec![0.0f32; side * side];
        let mut rgb = vec![[0.0f32; 3]; side * side];
        for k in 0..turns {
            let psi = std::f64::consts::TAU * k as f64 / turns as f64;
            let (s, c) = psi.sin_cos();
            // The image of a camera turned by ψ about its axis: pixel q shows
            // what the unturned view shows at pp + Rot(−ψ)(q − pp).
            for y in 0..side {
                for x in 0..side {
                    let (dx, dy) = (x as f64 - pp, y as f64 - pp);
                    let (sx, sy) = (pp + c * dx + s * dy, pp - s * dx + c * dy);
                    let (a, colour) = bilinear(view, side, sx, sy);
                    alpha[y * side + x] = a;
                    rgb[y * side + x] = colour;
                }
            }
            let coverage = |x: i64, y: i64| {
                if x < 0 || y < 0 || x >= side as i64 || y >= side as i64 {
                    return (0.0, [0.0; 3], false);
                }
                let p = y as usize * side + x as usize;
                (alpha[p], rgb[p], false)
            };
            let Some(d) = describe(side, side, coverage) else { continue };
            let turn = So3::exp(&Vector3::new(0.0, 0.0, psi));
            let r = (turn * *rotation).matrix().map(|v| v as f32);
            self.bank.entries.push(Entry {
                rotation: [r[(0, 0)], r[(0, 1)], r[(0, 2)], r[(1, 0)], r[(1, 1)], r[(1, 2)], r[(2, 0)], r[(2, 1)], r[(2, 2)]],
                square_px: d.square_px as f32,
                centre_offset: [((pp - d.centre[0]) / d.square_px) as f32, ((pp - d.centre[1]) / d.square_px) as f32],
                silhouette: d.silhouette,
                colour_valid: d.colour_valid,
                colour: d.colour,
            });
        }
        Ok(())
    }

    pub fn finish(self) -> Result<TemplateBank> {
        if self.bank.entries.is_empty() {
            return Err(CoarseError::InvalidOption { field: "views", reason: "the model is seen in none of the rendered views".into() });
        }
        Ok(self.bank)
    }
}

/// Alpha and colour at a sub-pixel point of a rendered view, bilinear
/// (colour weighted by alpha); outside the view nothing is seen.
fn bilinear(view: &RenderedView, side: usize, x: f64, y: f64) -> (f32, [f32; 3]) {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let (mut alpha, mut rgb) = (0.0f32, [0.0f32; 3]);
    for (dx, dy, w) in [(0, 0, (1.0 - fx) * (1.0 - fy)), (1, 0, fx * (1.0 - fy)), (0, 1, (1.0 - fx) * fy), (1, 1, fx * fy)] {
        let (px, py) = (x0 as i64 + dx, y0 as i64 + dy);
        if px < 0 || py < 0 || px >= side as i64 || py >= side as i64 || w == 0.0 {
            continue;
        }
        let p = py as usize * side + px as usize;
        alpha += w * view.alpha[p];
        for c in 0..3 {
            rgb[c] += w * view.alpha[p] * view.rgb[p][c];
        }
    }
    if alpha > 0.0 {
        rgb.iter_mut().for_each(|c| *c /= alpha);
    }
    (alpha, rgb)
}

/// The descriptor of the object in a `width` × `height` image, where
/// `pixel(x, y)` gives (coverage 0–1, colour, hidden) and is called outside
/// the image too. `None` when no pixel is covered (≥ 0.5).
fn describe(width: usize, height: usize, pixel: impl Fn(i64, i64) -> (f32, [f32; 3], bool)) -> Option<Descriptor> {
    // The silhouette's box, pixel edges.
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for y in 0..height as i64 {
        for x in 0..width as i64 {
            if pixel(x, y).0 >= 0.5 {
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
        }
    }
    if x0 > x1 {
        return None;
    }
    let centre = [0.5 * (x0 + x1) as f64, 0.5 * (y0 + y1) as f64];
    let square_px = ((x1 - x0 + 1).max(y1 - y0 + 1)) as f64;
    let cell = square_px / SILHOUETTE_SIDE as f64;
    let left = centre[0] - 0.5 * square_px;
    let top = centre[1] - 0.5 * square_px;
    let mut d = Descriptor {
        square_px,
        centre,
        silhouette: [0; SILHOUETTE_SIDE],
        unknown: [0; SILHOUETTE_SIDE],
        colour_valid: [0; 2],
        colour: [0; COLOUR_CELLS * 3],
    };
    let mut colour_sum = [[0.0f64; 4]; COLOUR_CELLS];
    for j in 0..SILHOUETTE_SIDE {
        for i in 0..SILHOUETTE_SIDE {
            let (mut inside, mut hidden) = (0, 0);
            let k = (j / CELL_GROUP) * COLOUR_SIDE + i / CELL_GROUP;
            for sj in 0..SAMPLES {
                for si in 0..SAMPLES {
                    // Pixel edges at half-integers: the pixel whose centre is nearest.
                    let x = left + cell * (i as f64 + (si as f64 + 0.5) / SAMPLES as f64);
                    let y = top + cell * (j as f64 + (sj as f64 + 0.5) / SAMPLES as f64);
                    let (coverage, colour, is_hidden) = pixel(x.round() as i64, y.round() as i64);
                    if coverage >= 0.5 {
                        inside += 1;
                        let sum = &mut colour_sum[k];
                        (0..3).for_each(|c| sum[c] += f64::from(colour[c]));
                        sum[3] += 1.0;
                    } else if is_hidden {
                        hidden += 1;
                    }
                }
            }
            let half = (SAMPLES * SAMPLES) / 2;
            if inside > half {
                d.silhouette[j] |= 1 << i;
            } else if hidden > half {
                d.unknown[j] |= 1 << i;
            }
        }
    }
    // Colours normalised over the object's cells: a change of exposure or
    // white balance scales and shifts every channel alike.
    let means: Vec<Option<[f64; 3]>> =
        colour_sum.iter().map(|s| (s[3] >= (CELL_GROUP * CELL_GROUP * SAMPLES * SAMPLES / 4) as f64).then(|| [s[0] / s[3], s[1] / s[3], s[2] / s[3]])).collect();
    let valid: Vec<[f64; 3]> = means.iter().flatten().copied().collect();
    if !valid.is_empty() {
        let n = valid.len() as f64;
        for c in 0..3 {
            let mean = valid.iter().map(|v| v[c]).sum::<f64>() / n;
            let std = (valid.iter().map(|v| (v[c] - mean).powi(2)).sum::<f64>() / n).sqrt().max(0.05);
            for (k, m) in means.iter().enumerate() {
                if let Some(m) = m {
                    d.colour[3 * k + c] = ((m[c] - mean) / std * f64::from(COLOUR_STEPS)).round().clamp(-127.0, 127.0) as i8;
                }
            }
        }
        for (k, m) in means.iter().enumerate() {
            if m.is_some() {
                d.colour_valid[k / 32] |= 1 << (k % 32);
            }
        }
    }
    Some(d)
}

impl TemplateBank {
    pub fn geometry(&self) -> &TemplateGeometry {
        &self.geometry
    }

    pub fn options(&self) -> &TemplateOptions {
        &self.options
    }

    pub fn model_fingerprint(&self) -> u64 {
        self.model_fingerprint
    }

    /// Rotations (entries) in the bank.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The rotation of entry `index`.
    pub fn rotation(&self, index: usize) -> So3 {
        let r = self.entries[index].rotation.map(f64::from);
        So3::from_matrix_with_tolerance(&Matrix3::from_row_slice(&r), 1e-4).expect("stored from a rotation")
    }

    /// The best `options.hypotheses` distinct poses for the object whose
    /// mask and colours `observation` holds, seen by `intrinsics`.
    pub fn hypotheses(&self, observation: &TemplateObservation, intrinsics: &Intrinsics, options: &MatchOptions) -> Result<Vec<TemplateHypothesis>> {
        let (w, h) = (observation.width as usize, observation.height as usize);
        for (what, len) in [("mask", observation.mask.len()), ("rgb", observation.rgb.len()), ("hidden", observation.hidden.map_or(w * h, <[bool]>::len))] {
            if len != w * h {
                return Err(CoarseError::ShapeMismatch { what, expected: format!("{w}×{h}"), got: len.to_string() });
            }
        }
        if options.hypotheses == 0 {
            return Err(CoarseError::InvalidOption { field: "hypotheses", reason: "at least one is needed".into() });
        }
        let pixel = |x: i64, y: i64| {
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                return (0.0, [0.0; 3], true);
            }
            let p = y as usize * w + x as usize;
            (if observation.mask[p] { 1.0 } else { 0.0 }, observation.rgb[p], observation.hidden.is_some_and(|m| m[p]))
        };
        let observed = describe(w, h, pixel).ok_or(CoarseError::EmptyMask)?;
        let mut scored: Vec<(f64, f64, usize)> = self
            .entries
            .iter()
            .enumerate()
            .map(|(index, entry)| {
                let iou = silhouette_iou(&observed, entry);
                (iou - options.colour_weight * colour_distance(&observed, entry), iou, index)
            })
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        // The neighbours that may refine a pick lie among the best few hundred.
        let near: Vec<(f64, So3)> = scored.iter().take(NEIGHBOURS_CONSIDERED).map(|&(score, _, index)| (score, self.rotation(index))).collect();
        let mut picked: Vec<TemplateHypothesis> = Vec::new();
        let mut rotations: Vec<So3> = Vec::new();
        for &(score, iou, index) in &scored {
            if picked.len() == options.hypotheses {
                break;
            }
            let rotation = self.rotation(index);
            if rotations.iter().any(|r| r.angle_to(&rotation).to_degrees() < options.min_separation_deg) {
                continue;
            }
            rotations.push(rotation);
            let rotation = between_entries(&rotation, score, &near);
            picked.push(TemplateHypothesis { cam_from_obj: self.pose(index, &rotation, &observed, intrinsics), score, silhouette_iou: iou, entry: index });
        }
        Ok(picked)
    }

    /// Entry `index` placed where its box matches the observed one.
    fn pose(&self, index: usize, rotation: &So3, observed: &Descriptor, intrinsics: &Intrinsics) -> Se3 {
        let entry = &self.entries[index];
        let scale = observed.square_px / f64::from(entry.square_px);
        // The box centre's pixel and its distance, from the entry's.
        let u = observed.centre[0] + f64::from(entry.centre_offset[0]) * observed.square_px;
        let v = observed.centre[1] + f64::from(entry.centre_offset[1]) * observed.square_px;
        let focal = 0.5 * (intrinsics.fx + intrinsics.fy);
        let distance = self.geometry.distance_m * focal / self.geometry.focal_px / scale;
        let ray = Vector3::new((u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, 1.0).normalize();
        // The template was seen on the optical axis; off the axis the same
        // view is the template turned toward the ray.
        let turned = rotation_onto(&ray) * *rotation;
        let centre = ray * distance;
        Se3::new(turned, centre - turned.transform(&self.geometry.centre()))
    }

    /// Writes the bank to `path` (a small JSON header and the raw entries).
    pub fn save(&self, path: &Path) -> Result<()> {
        let header = FileHeader { geometry: self.geometry, options: self.options, model_fingerprint: self.model_fingerprint, entries: self.entries.len() };
        let header = serde_json::to_vec(&header).expect("plain data");
        let io = |e: std::io::Error| CoarseError::TemplateFile { path: path.into(), reason: e.to_string() };
        let tmp = path.with_extension("partial");
        let mut file = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io)?);
        file.write_all(FILE_MAGIC).map_err(io)?;
        file.write_all(&(header.len() as u64).to_le_bytes()).map_err(io)?;
        file.write_all(&header).map_err(io)?;
        file.write_all(bytemuck::cast_slice(&self.entries)).map_err(io)?;
        file.into_inner().map_err(|e| io(e.into_error()))?.sync_all().map_err(io)?;
        // Written whole, then moved: a run killed mid-write leaves no half bank.
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Reads a bank written by [`Self::save`].
    pub fn load(path: &Path) -> Result<Self> {
        let bad = |reason: String| CoarseError::TemplateFile { path: path.into(), reason };
        let mut file = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(|e| bad(e.to_string()))?;
        if bytes.len() < 16 || &bytes[..8] != FILE_MAGIC {
            return Err(bad("not a gs2pose template bank (wrong magic bytes)".into()));
        }
        let header_len = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes")) as usize;
        let body = 16usize.checked_add(header_len).filter(|&end| end <= bytes.len()).ok_or_else(|| bad("truncated header".into()))?;
        let header: FileHeader = serde_json::from_slice(&bytes[16..body]).map_err(|e| bad(format!("header: {e}")))?;
        header.options.check().map_err(|e| bad(e.to_string()))?;
        let expected = header.entries.checked_mul(std::mem::size_of::<Entry>()).ok_or_else(|| bad("entry count overflows".into()))?;
        if bytes.len() - body != expected {
            return Err(bad(format!("{} bytes of entries, the header says {} entries ({expected} bytes)", bytes.len() - body, header.entries)));
        }
        let entries: Vec<Entry> = bytes[body..].chunks_exact(std::mem::size_of::<Entry>()).map(bytemuck::pod_read_unaligned).collect();
        if entries.iter().any(|e| !(e.square_px.is_finite() && e.square_px > 0.0) || e.rotation.iter().any(|v| !v.is_finite())) {
            return Err(bad("an entry has a non-finite or empty box".into()));
        }
        Ok(Self { geometry: header.geometry, options: header.options, model_fingerprint: header.model_fingerprint, entries })
    }
}

/// Entries looked at to refine a pick ([`between_entries`]).
const NEIGHBOURS_CONSIDERED: usize = 400;
/// Entries nearer than this to a pick refine it, degrees (a little more
/// than the spacing of the default bank's viewpoints, ≈ 8°).
const NEIGHBOURHOOD_DEG: f64 = 12.0;
/// Score difference that weighs a neighbour e⁻¹ of the pick.
const NEIGHBOUR_SCORE_SCALE: f64 = 0.02;

/// The rotation between the grid's entries: the chordal mean of the pick
/// and its well-scoring neighbours, weighted by how close their scores come
/// to the pick's. The grid is ≈ 8° coarse; where the truth falls between
/// entries their scores say on which side.
fn between_entries(pick: &So3, pick_score: f64, near: &[(f64, So3)]) -> So3 {
    let mut sum = Matrix3::zeros();
    for (score, rotation) in near {
        if rotation.angle_to(pick).to_degrees() < NEIGHBOURHOOD_DEG {
            sum += rotation.matrix() * ((score - pick_score) / NEIGHBOUR_SCORE_SCALE).min(0.0).exp();
        }
    }
    // The rotation nearest to the weighted sum (Procrustes).
    let svd = sum.svd(true, true);
    let (u, v_t) = (svd.u.expect("asked for"), svd.v_t.expect("asked for"));
    let d = (u * v_t).determinant().signum();
    let m = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    So3::from_matrix_with_tolerance(&m, 1e-6).unwrap_or(*pick)
}

/// IoU of the silhouettes over the cells whose content is known.
fn silhouette_iou(observed: &Descriptor, entry: &Entry) -> f64 {
    let (mut both, mut either) = (0u32, 0u32);
    for j in 0..SILHOUETTE_SIDE {
        let known = !observed.unknown[j];
        let (o, t) = (observed.silhouette[j], entry.silhouette[j] & known);
        both += (o & t).count_ones();
        either += (o | t).count_ones();
    }
    f64::from(both) / f64::from(either.max(1))
}

/// Mean absolute difference of the normalised colours over the colour
/// cells both have, in standard deviations; 1 where they share none.
fn colour_distance(observed: &Descriptor, entry: &Entry) -> f64 {
    let (mut sum, mut cells) = (0i32, 0i32);
    for k in 0..COLOUR_CELLS {
        let bit = 1 << (k % 32);
        if observed.colour_valid[k / 32] & entry.colour_valid[k / 32] & bit == 0 {
            continue;
        }
        for c in 0..3 {
            sum += (i32::from(observed.colour[3 * k + c]) - i32::from(entry.colour[3 * k + c])).abs();
        }
        cells += 1;
    }
    if cells == 0 {
        return 1.0;
    }
    f64::from(sum) / (3.0 * f64::from(cells) * f64::from(COLOUR_STEPS))
}

/// A 64-bit FNV-1a hash of `bytes`: how a bank names the model file it was
/// made from, so that a changed model is noticed.
pub fn fingerprint(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat, coloured L-shape in the object's z = 0 plane, drawn by
    /// projecting each pixel's ray onto it: an exact, GPU-free "renderer".
    fn render_l(geometry: &TemplateGeometry, rotation: &So3) -> (Vec<f32>, Vec<[f32; 3]>) {
        let side = geometry.side_px as usize;
        let pose = geometry.cam_from_obj(rotation);
        let obj_from_cam = pose.inverse();
        let k = geometry.intrinsics();
        let (mut alpha, mut rgb) = (vec![0.0; side * side], vec![[0.0; 3]; side * side]);
        for y in 0..side {
            for x in 0..side {
                let dir = obj_from_cam.rotation.transform(&Vector3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0));
                let origin = obj_from_cam.translation;
                if dir.z.abs() < 1e-9 {
                    continue;
                }
                let s = -origin.z / dir.z;
                let p = origin + dir * s;
                let in_l = (0.0..0.06).contains(&p.x) && (0.0..0.02).contains(&p.y) || (0.0..0.02).contains(&p.x) && (0.0..0.1).contains(&p.y);
                if s > 0.0 && in_l {
                    alpha[y * side + x] = 1.0;
                    rgb[y * side + x] = if p.y > 0.05 { [0.9, 0.2, 0.1] } else { [0.1, 0.3, 0.9] };
                }
            }
        }
        (alpha, rgb)
    }

    fn l_bank(options: TemplateOptions) -> TemplateBank {
        let geometry = TemplateGeometry::for_box(Vector3::new(0.0, 0.0, -0.01), Vector3::new(0.06, 0.1, 0.01), options.render_side_px).unwrap();
        let mut builder = TemplateBankBuilder::new(geometry, options, 7).unwrap();
        for r in view_rotations(options.views) {
            let (alpha, rgb) = render_l(&geometry, &r);
            builder.add_view(&r, &RenderedView { alpha: &alpha, rgb: &rgb }).unwrap();
        }
        builder.finish().unwrap()
    }

    #[test]
    fn view_rotations_look_at_the_object_from_all_sides() {
        let rotations = view_rotations(200);
        // The camera's position in the object frame, −Rᵀ·z, covers the sphere evenly.
        let positions: Vec<Vector3<f64>> = rotations.iter().map(|r| -(r.inverse().transform(&Vector3::z()))).collect();
        let mean = positions.iter().sum::<Vector3<f64>>() / 200.0;
        assert!(mean.norm() < 0.02, "lattice not balanced: {mean:?}");
        for dir in [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y(), Vector3::z(), -Vector3::z()] {
            let nearest = positions.iter().map(|p| p.angle(&dir).to_degrees()).fold(f64::MAX, f64::min);
            assert!(nearest < 12.0, "no view within 12° of {dir:?}: {nearest}");
        }
    }

    #[test]
    fn a_turned_rendered_view_is_the_view_of_the_turned_camera() {
        // The first of three viewpoints looks at the L from 42° above its plane.
        let options = TemplateOptions { views: 3, in_plane_turns: 4, render_side_px: 64 };
        let bank = l_bank(options);
        let geometry = bank.geometry;
        // Entry 1 is the first view turned by 90°: render that rotation directly.
        let (alpha, rgb) = render_l(&geometry, &bank.rotation(1));
        let mut direct = TemplateBankBuilder::new(geometry, TemplateOptions { in_plane_turns: 1, ..options }, 7).unwrap();
        direct.add_view(&bank.rotation(1), &RenderedView { alpha: &alpha, rgb: &rgb }).unwrap();
        let direct = direct.finish().unwrap();
        let (turned, rendered) = (&bank.entries[1], &direct.entries[0]);
        let differing: u32 = (0..SILHOUETTE_SIDE).map(|j| (turned.silhouette[j] ^ rendered.silhouette[j]).count_ones()).sum();
        let inside: u32 = rendered.silhouette.iter().map(|r| r.count_ones()).sum();
        assert!(inside > 100 && differing * 20 < inside, "{differing} of {inside} cells differ");
        assert!((turned.square_px - rendered.square_px).abs() < 1.5);
    }

    #[test]
    fn the_bank_finds_the_rotation_and_place_of_an_observed_view() {
        let bank = l_bank(TemplateOptions { views: 300, in_plane_turns: 36, render_side_px: 64 });
        // Observe the L off the optical axis at 0.8 m with a frame's camera.
        let intrinsics = Intrinsics { fx: 572.4, fy: 573.6, cx: 325.3, cy: 242.0 };
        let (w, h) = (640usize, 480usize);
        let truth = Se3::new(So3::exp(&Vector3::new(0.4, -0.3, 2.0)), Vector3::new(0.08, -0.05, 0.8));
        let obj_from_cam = truth.inverse();
        let (mut mask, mut rgb) = (vec![false; w * h], vec![[0.0f32; 3]; w * h]);
        for y in 0..h {
            for x in 0..w {
                let dir = obj_from_cam.rotation.transform(&Vector3::new((x as f64 - intrinsics.cx) / intrinsics.fx, (y as f64 - intrinsics.cy) / intrinsics.fy, 1.0));
                let s = -obj_from_cam.translation.z / dir.z;
                let p = obj_from_cam.translation + dir * s;
                if s > 0.0 && ((0.0..0.06).contains(&p.x) && (0.0..0.02).contains(&p.y) || (0.0..0.02).contains(&p.x) && (0.0..0.1).contains(&p.y)) {
                    mask[y * w + x] = true;
                    // A darker, warmer light than the templates': normalisation copes.
                    rgb[y * w + x] = if p.y > 0.05 { [0.6, 0.1, 0.05] } else { [0.1, 0.15, 0.5] };
                }
            }
        }
        let observation = TemplateObservation { width: w as u32, height: h as u32, mask: &mask, rgb: &rgb, hidden: None };
        let found = bank.hypotheses(&observation, &intrinsics, &MatchOptions::default()).unwrap();
        assert_eq!(found.len(), 8);
        let best = &found[0];
        let re = best.cam_from_obj.rotation.angle_to(&truth.rotation).to_degrees();
        let te = (best.cam_from_obj.translation - truth.translation).norm();
        assert!(re < 10.0, "rotation {re:.1}° off (iou {:.2})", best.silhouette_iou);
        assert!(te < 0.04, "translation {:.1} mm off", te * 1e3);
        for pair in found.windows(2) {
            assert!(pair[0].score >= pair[1].score);
        }
        for (i, a) in found.iter().enumerate() {
            for b in &found[i + 1..] {
                assert!(a.cam_from_obj.rotation.angle_to(&b.cam_from_obj.rotation).to_degrees() >= 15.0);
            }
        }
    }

    #[test]
    fn a_saved_bank_loads_the_same_and_a_broken_file_is_named() {
        let bank = l_bank(TemplateOptions { views: 4, in_plane_turns: 3, render_side_px: 32 });
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bank.templates");
        bank.save(&path).unwrap();
        let loaded = TemplateBank::load(&path).unwrap();
        assert_eq!(loaded.len(), bank.len());
        assert_eq!(loaded.model_fingerprint(), 7);
        assert_eq!(loaded.geometry(), bank.geometry());
        assert_eq!(bytemuck::cast_slice::<Entry, u8>(&loaded.entries), bytemuck::cast_slice::<Entry, u8>(&bank.entries));
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
        let message = TemplateBank::load(&path).err().unwrap().to_string();
        assert!(message.contains("bank.templates") && message.contains("bytes of entries"), "{message}");
        std::fs::write(&path, b"not a bank at all").unwrap();
        assert!(TemplateBank::load(&path).err().unwrap().to_string().contains("wrong magic"));
    }

    #[test]
    fn an_empty_mask_or_a_wrong_shape_is_refused() {
        let bank = l_bank(TemplateOptions { views: 4, in_plane_turns: 2, render_side_px: 32 });
        let k = Intrinsics { fx: 500.0, fy: 500.0, cx: 16.0, cy: 16.0 };
        let (mask, rgb) = (vec![false; 32 * 32], vec![[0.0; 3]; 32 * 32]);
        let obs = TemplateObservation { width: 32, height: 32, mask: &mask, rgb: &rgb, hidden: None };
        assert!(matches!(bank.hypotheses(&obs, &k, &MatchOptions::default()), Err(CoarseError::EmptyMask)));
        let short = TemplateObservation { mask: &mask[..100], ..obs };
        assert!(bank.hypotheses(&short, &k, &MatchOptions::default()).unwrap_err().to_string().contains("mask"));
    }
}
