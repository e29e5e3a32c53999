//! Randomisation of the synthetic training crops ([`CropRandomisation`]),
//! so that a net trained on renders of the models alone has met, in
//! training, what differs in a real frame: other backgrounds, occluders no
//! model shows, a detector's inexact box, a segmenter's ragged mask and a
//! real camera's blur, noise, compression and colours.
//!
//! Each step is a function over a crop's `RgbImage`, its [`Mask`] or its
//! NOCS target; [`randomise_crop`] chains them with the probabilities of a
//! [`CropRandomisation`]. Crop pixel `(x, y)` is index `y·width + x` of a
//! mask or NOCS vector, as in [`NocsCrop`].

use std::f64::consts::{PI, TAU};
use std::io::Cursor;

use bop::{BBox, Mask};
use image::codecs::jpeg::JpegEncoder;
use image::{Rgb, RgbImage};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Result, SynthError};
use crate::nocs_data::NocsCrop;

/// What a synthetic crop shows around the object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CropBackground {
    /// The rendered scene, where the background plane is replaced by a
    /// procedural texture with probability [`CropRandomisation::background_p`].
    Random,
    /// Black outside the (noisy) input mask, whatever the scene showed: the
    /// net then sees only what the mask selects.
    Blank,
}

/// How [`randomise_crop`] changes each synthetic crop. Every step happens
/// with its own probability; [`Default`] turns all of them on,
/// [`CropRandomisation::off`] turns all off (the crops are then exactly the
/// rendered ones).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CropRandomisation {
    /// What the crop shows around the object.
    pub background: CropBackground,
    /// With [`CropBackground::Random`]: probability that the pixels showing
    /// the background plane get a procedural texture (value noise, stripes,
    /// checkers or random filled shapes, sometimes blurred).
    pub background_p: f64,
    /// Probability of occluders: random polygons and ellipses, in one
    /// colour or textured, drawn over the crop.
    pub occluder_p: f64,
    /// Occluders hide a fraction of the object's visible pixels drawn
    /// uniformly in `[0, occluder_max_fract]`.
    pub occluder_max_fract: f64,
    /// Probability that the box the crop is cut around is moved and scaled
    /// as a detector's box would be ([`jitter_box`]).
    pub jitter_p: f64,
    /// Largest move of the box centre along each axis, fraction of the
    /// box's larger side.
    pub jitter_shift: f64,
    /// The range of the factor the box's sides are scaled by.
    pub jitter_scale: [f64; 2],
    /// Probability that the input mask is a noisy copy of the visible one
    /// ([`noisy_mask`]); the NOCS target keeps the exact mask.
    pub mask_noise_p: f64,
    /// Probability of the colour changes of [`colour_jitter`].
    pub colour_p: f64,
    /// Probability that a colour-jittered crop is turned grey.
    pub grayscale_p: f64,
    /// Probability of a motion blur ([`motion_blur`]).
    pub motion_blur_p: f64,
    /// Its length is drawn in `[0, motion_blur_max_px]` crop pixels.
    pub motion_blur_max_px: f64,
    /// Probability of a defocus (a Gaussian blur).
    pub defocus_p: f64,
    /// Its σ is drawn in `[0, defocus_max_sigma_px]` crop pixels.
    pub defocus_max_sigma_px: f64,
    /// Probability of Gaussian sensor noise ([`sensor_noise`]).
    pub noise_p: f64,
    /// Its σ is drawn in `[0, noise_max_sigma]`, in units of full scale (1 = 255).
    pub noise_max_sigma: f64,
    /// Probability of a JPEG round trip ([`jpeg_reencode`]).
    pub jpeg_p: f64,
    /// Its quality is drawn in this range (1–100).
    pub jpeg_quality: [u8; 2],
}

impl Default for CropRandomisation {
    /// Every step on.
    fn default() -> Self {
        Self {
            background: CropBackground::Random,
            background_p: 0.8,
            occluder_p: 0.5,
            occluder_max_fract: 0.7,
            jitter_p: 0.8,
            jitter_shift: 0.15,
            jitter_scale: [0.8, 1.25],
            mask_noise_p: 0.7,
            colour_p: 0.8,
            grayscale_p: 0.05,
            motion_blur_p: 0.3,
            motion_blur_max_px: 7.0,
            defocus_p: 0.3,
            defocus_max_sigma_px: 2.0,
            noise_p: 0.5,
            noise_max_sigma: 0.04,
            jpeg_p: 0.5,
            jpeg_quality: [30, 95],
        }
    }
}

impl CropRandomisation {
    /// Nothing randomised: the crop is the rendered frame's.
    pub fn off() -> Self {
        Self::default().scaled(0.0).expect("0 is a valid strength")
    }

    /// These settings with every probability multiplied by `strength`
    /// (0: none, 1: as they are); the ranges stay. A `Blank` background
    /// stays blank, being a choice of input rather than a random change.
    pub fn scaled(mut self, strength: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&strength) {
            return Err(SynthError::InvalidConfig { field: "randomise_strength", reason: format!("must be in [0, 1], got {strength}") });
        }
        for p in self.probabilities_mut() {
            *p *= strength;
        }
        Ok(self)
    }

    fn probabilities_mut(&mut self) -> [&mut f64; 10] {
        [
            &mut self.background_p,
            &mut self.occluder_p,
            &mut self.jitter_p,
            &mut self.mask_noise_p,
            &mut self.colour_p,
            &mut self.grayscale_p,
            &mut self.motion_blur_p,
            &mut self.defocus_p,
            &mut self.noise_p,
            &mut self.jpeg_p,
        ]
    }

    /// An error naming the first setting out of its range.
    pub fn validate(&self) -> Result<()> {
        let invalid = |field, reason: String| Err(SynthError::InvalidConfig { field, reason });
        let unit = [
            ("randomise.background_p", self.background_p),
            ("randomise.occluder_p", self.occluder_p),
            ("randomise.occluder_max_fract", self.occluder_max_fract),
            ("randomise.jitter_p", self.jitter_p),
            ("randomise.jitter_shift", self.jitter_shift),
            ("randomise.mask_noise_p", self.mask_noise_p),
            ("randomise.colour_p", self.colour_p),
            ("randomise.grayscale_p", self.grayscale_p),
            ("randomise.motion_blur_p", self.motion_blur_p),
            ("randomise.defocus_p", self.defocus_p),
            ("randomise.noise_p", self.noise_p),
            ("randomise.noise_max_sigma", self.noise_max_sigma),
            ("randomise.jpeg_p", self.jpeg_p),
        ];
        for (field, value) in unit {
            if !(0.0..=1.0).contains(&value) {
                return invalid(field, format!("must be in [0, 1], got {value}"));
            }
        }
        for (field, value) in [("randomise.motion_blur_max_px", self.motion_blur_max_px), ("randomise.defocus_max_sigma_px", self.defocus_max_sigma_px)] {
            if !(value.is_finite() && value >= 0.0) {
                return invalid(field, format!("must be a length ≥ 0, got {value}"));
            }
        }
        let [lo, hi] = self.jitter_scale;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi) {
            return invalid("randomise.jitter_scale", format!("must be a range of positive factors, got [{lo}, {hi}]"));
        }
        let [lo, hi] = self.jpeg_quality;
        if !(1 <= lo && lo <= hi && hi <= 100) {
            return invalid("randomise.jpeg_quality", format!("must be a range within 1–100, got [{lo}, {hi}]"));
        }
        Ok(())
    }
}

/// Applies `config` to a synthetic crop just cut (its box already
/// jittered: the box decides where the crop is cut), in the order a real
/// frame gets them: scene (background, occluders), then camera (colour,
/// blur, noise, JPEG), then segmenter (input mask). `background` holds the
/// crop pixels that show the frame's background plane or nothing. Occluded
/// object pixels leave `crop.mask` and `crop.nocs`; the visible fraction
/// returned is `visib_fract` scaled by the object pixels they leave.
pub fn randomise_crop(crop: &mut NocsCrop, background: &Mask, visib_fract: f64, config: &CropRandomisation, rng: &mut impl Rng) -> Result<f64> {
    let (width, height) = crop.rgb.dimensions();
    if config.background == CropBackground::Random && rng.random_bool(config.background_p) {
        let texture = procedural_texture(width, height, rng);
        for i in (0..background.inside.len()).filter(|&i| background.inside[i]) {
            let (x, y) = (i as u32 % width, i as u32 / width);
            crop.rgb.put_pixel(x, y, *texture.get_pixel(x, y));
        }
    }
    let mut visib_fract = visib_fract;
    if rng.random_bool(config.occluder_p) {
        let before = crop.mask.inside.iter().filter(|&&m| m).count();
        let hidden = draw_occluders(&mut crop.rgb, &mut crop.mask, &mut crop.nocs, config.occluder_max_fract, rng);
        if before > 0 {
            visib_fract *= (before - hidden) as f64 / before as f64;
        }
    }
    if rng.random_bool(config.colour_p) {
        colour_jitter(&mut crop.rgb, config.grayscale_p, rng);
    }
    if rng.random_bool(config.motion_blur_p) {
        let length = rng.random_range(0.0..=config.motion_blur_max_px);
        crop.rgb = motion_blur(&crop.rgb, length, rng.random_range(0.0..PI));
    }
    if rng.random_bool(config.defocus_p) {
        let sigma = rng.random_range(0.0..=config.defocus_max_sigma_px);
        // image's blur of σ 0 divides by zero.
        if sigma > 0.05 {
            crop.rgb = image::imageops::blur(&crop.rgb, sigma as f32);
        }
    }
    if rng.random_bool(config.noise_p) {
        sensor_noise(&mut crop.rgb, rng.random_range(0.0..=config.noise_max_sigma), rng);
    }
    if rng.random_bool(config.jpeg_p) {
        crop.rgb = jpeg_reencode(&crop.rgb, rng.random_range(config.jpeg_quality[0]..=config.jpeg_quality[1]))?;
    }
    crop.input_mask = if rng.random_bool(config.mask_noise_p) { noisy_mask(&crop.mask, rng) } else { crop.mask.clone() };
    if config.background == CropBackground::Blank {
        for (pixel, &inside) in crop.rgb.pixels_mut().zip(&crop.input_mask.inside) {
            if !inside {
                *pixel = Rgb([0, 0, 0]);
            }
        }
    }
    Ok(visib_fract)
}

/// `bbox` as a detector might give it: its centre moved along each axis
/// by up to ±`shift` of its larger side, its sides scaled by one factor
/// drawn in `scale`, at least 1 pixel each, and the centre then kept inside
/// the `width` × `height` frame (a detector boxes something it sees).
pub fn jitter_box(bbox: &BBox, shift: f64, [lo, hi]: [f64; 2], width: u32, height: u32, rng: &mut impl Rng) -> BBox {
    let side = f64::from(bbox.width.max(bbox.height).max(1));
    let scale = rng.random_range(lo..=hi);
    let (dx, dy) = (rng.random_range(-shift..=shift) * side, rng.random_range(-shift..=shift) * side);
    let (w, h) = ((f64::from(bbox.width) * scale).round().max(1.0), (f64::from(bbox.height) * scale).round().max(1.0));
    let centre_x = (f64::from(bbox.x) + 0.5 * f64::from(bbox.width) + dx).clamp(0.0, f64::from(width));
    let centre_y = (f64::from(bbox.y) + 0.5 * f64::from(bbox.height) + dy).clamp(0.0, f64::from(height));
    BBox::from([(centre_x - 0.5 * w).round() as i32, (centre_y - 0.5 * h).round() as i32, w as i32, h as i32])
}

/// A filled shape in crop pixel coordinates (pixel centres at integers).
enum Shape {
    /// Vertices in order; pixels inside by the even-odd rule.
    Polygon(Vec<[f64; 2]>),
    Ellipse { centre: [f64; 2], radii: [f64; 2], angle: f64 },
}

impl Shape {
    fn contains(&self, x: f64, y: f64) -> bool {
        match self {
            Shape::Polygon(vertices) => {
                let mut inside = false;
                for (k, &[x1, y1]) in vertices.iter().enumerate() {
                    let [x0, y0] = vertices[(k + vertices.len() - 1) % vertices.len()];
                    if (y0 > y) != (y1 > y) && x < x0 + (y - y0) / (y1 - y0) * (x1 - x0) {
                        inside = !inside;
                    }
                }
                inside
            }
            Shape::Ellipse { centre, radii, angle } => {
                let (dx, dy) = (x - centre[0], y - centre[1]);
                let (sin, cos) = angle.sin_cos();
                let (u, v) = ((cos * dx + sin * dy) / radii[0], (-sin * dx + cos * dy) / radii[1]);
                u * u + v * v <= 1.0
            }
        }
    }

    /// A random star-shaped polygon (3–6 vertices) or ellipse around
    /// `centre`, `radius` pixels across at most.
    fn random_blob(centre: [f64; 2], radius: f64, rng: &mut impl Rng) -> Self {
        if rng.random_bool(0.5) {
            let radii = [radius * rng.random_range(0.3..=1.0), radius * rng.random_range(0.3..=1.0)];
            return Shape::Ellipse { centre, radii, angle: rng.random_range(0.0..PI) };
        }
        let n = rng.random_range(3..=6);
        let mut angles: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..TAU)).collect();
        angles.sort_by(f64::total_cmp);
        Shape::Polygon(angles.iter().map(|a| {
            let r = radius * rng.random_range(0.4..=1.0);
            [centre[0] + r * a.cos(), centre[1] + r * a.sin()]
        }).collect())
    }
}

fn random_colour(rng: &mut impl Rng) -> Rgb<u8> {
    Rgb([rng.random(), rng.random(), rng.random()])
}

fn lerp(a: Rgb<u8>, b: Rgb<u8>, t: f64) -> Rgb<u8> {
    Rgb(std::array::from_fn(|c| (f64::from(a.0[c]) + t * (f64::from(b.0[c]) - f64::from(a.0[c]))).round() as u8))
}

/// A random procedural texture: value noise, stripes, checkers, or random
/// filled circles, rectangles and triangles, in random colours, blurred
/// half of the time.
pub fn procedural_texture(width: u32, height: u32, rng: &mut impl Rng) -> RgbImage {
    let (a, b) = (random_colour(rng), random_colour(rng));
    let angle = rng.random_range(0.0..PI);
    let (sin, cos) = angle.sin_cos();
    let texture = match rng.random_range(0..4) {
        0 => {
            let cell = rng.random_range(3.0..=16.0);
            let (nx, ny) = ((f64::from(width) / cell) as usize + 2, (f64::from(height) / cell) as usize + 2);
            let grid: Vec<f64> = (0..nx * ny).map(|_| rng.random()).collect();
            RgbImage::from_fn(width, height, |x, y| {
                let (u, v) = (f64::from(x) / cell, f64::from(y) / cell);
                let (i, j) = (u as usize, v as usize);
                // Smoothstep weights hide the grid's lines.
                let (s, t) = ((u.fract() * u.fract() * (3.0 - 2.0 * u.fract())), (v.fract() * v.fract() * (3.0 - 2.0 * v.fract())));
                let at = |i: usize, j: usize| grid[j * nx + i];
                let top = at(i, j) + s * (at(i + 1, j) - at(i, j));
                let bottom = at(i, j + 1) + s * (at(i + 1, j + 1) - at(i, j + 1));
                lerp(a, b, top + t * (bottom - top))
            })
        }
        1 => {
            let period = rng.random_range(3.0..=20.0);
            RgbImage::from_fn(width, height, |x, y| if ((f64::from(x) * cos + f64::from(y) * sin) / period).rem_euclid(1.0) < 0.5 { a } else { b })
        }
        2 => {
            let cell = rng.random_range(3.0..=16.0);
            RgbImage::from_fn(width, height, |x, y| {
                let (u, v) = (f64::from(x) * cos + f64::from(y) * sin, f64::from(y) * cos - f64::from(x) * sin);
                if ((u / cell).floor() + (v / cell).floor()).rem_euclid(2.0) < 1.0 { a } else { b }
            })
        }
        _ => {
            let mut image = RgbImage::from_pixel(width, height, a);
            let extent = f64::from(width.max(height));
            for _ in 0..rng.random_range(5..=20) {
                let centre = [rng.random_range(0.0..=f64::from(width)), rng.random_range(0.0..=f64::from(height))];
                let r = extent * rng.random_range(0.05..=0.3);
                let shape = match rng.random_range(0..3) {
                    0 => Shape::Ellipse { centre, radii: [r, r], angle: 0.0 },
                    1 => {
                        let (rx, ry) = (r, r * rng.random_range(0.3..=1.0));
                        Shape::Polygon(vec![[centre[0] - rx, centre[1] - ry], [centre[0] + rx, centre[1] - ry], [centre[0] + rx, centre[1] + ry], [centre[0] - rx, centre[1] + ry]])
                    }
                    _ => Shape::Polygon((0..3).map(|_| [centre[0] + r * rng.random_range(-1.0..=1.0), centre[1] + r * rng.random_range(-1.0..=1.0)]).collect()),
                };
                let colour = random_colour(rng);
                for (x, y, pixel) in image.enumerate_pixels_mut() {
                    if shape.contains(f64::from(x), f64::from(y)) {
                        *pixel = colour;
                    }
                }
            }
            image
        }
    };
    if rng.random_bool(0.5) {
        image::imageops::blur(&texture, rng.random_range(0.5..=2.0))
    } else {
        texture
    }
}

/// Draws random polygons and ellipses (one colour or a procedural texture
/// each) over the crop until they hide a fraction of the object's visible
/// pixels drawn in `[0, max_fract]`; a shape that would hide more than
/// `max_fract` in all is not drawn. Hidden pixels leave `mask` and `nocs`.
/// Returns how many object pixels were hidden.
pub fn draw_occluders(rgb: &mut RgbImage, mask: &mut Mask, nocs: &mut [Option<[f32; 3]>], max_fract: f64, rng: &mut impl Rng) -> usize {
    let width = mask.width as usize;
    let visible: Vec<usize> = (0..mask.inside.len()).filter(|&i| mask.inside[i]).collect();
    if visible.is_empty() {
        return 0;
    }
    let target = rng.random_range(0.0..=max_fract) * visible.len() as f64;
    let limit = (max_fract * visible.len() as f64).floor() as usize;
    // The object's own scale, so that an occluder hides a part of it.
    let extent = (visible.len() as f64).sqrt();
    let mut hidden = 0;
    for _ in 0..12 {
        if hidden as f64 >= target {
            break;
        }
        let seed = visible[rng.random_range(0..visible.len())];
        let offset = [rng.random_range(-0.5..=0.5) * extent, rng.random_range(-0.5..=0.5) * extent];
        let centre = [(seed % width) as f64 + offset[0], (seed / width) as f64 + offset[1]];
        let shape = Shape::random_blob(centre, extent * rng.random_range(0.2..=0.8), rng);
        let covered: Vec<usize> = (0..mask.inside.len()).filter(|&i| shape.contains((i % width) as f64, (i / width) as f64)).collect();
        let newly = covered.iter().filter(|&&i| mask.inside[i]).count();
        if hidden + newly > limit {
            continue;
        }
        let texture = rng.random_bool(0.5).then(|| procedural_texture(rgb.width(), rgb.height(), rng));
        let colour = random_colour(rng);
        for &i in &covered {
            let (x, y) = ((i % width) as u32, (i / width) as u32);
            rgb.put_pixel(x, y, texture.as_ref().map_or(colour, |t| *t.get_pixel(x, y)));
            mask.inside[i] = false;
            nocs[i] = None;
        }
        hidden += newly;
    }
    hidden
}

/// The pixels within `radius` of a mask pixel (`grow`) or whose every pixel
/// within `radius` is a mask pixel (shrink); offsets off the image are
/// ignored, so the border does not erode.
fn morph(mask: &Mask, radius: i32, grow: bool) -> Mask {
    let (w, h) = (mask.width as i32, mask.height as i32);
    let disc: Vec<(i32, i32)> = (-radius..=radius).flat_map(|dy| (-radius..=radius).map(move |dx| (dx, dy))).filter(|(dx, dy)| dx * dx + dy * dy <= radius * radius).collect();
    let inside = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let mut near = disc.iter().map(|(dx, dy)| (x + dx, y + dy)).filter(|&(u, v)| u >= 0 && v >= 0 && u < w && v < h).map(|(u, v)| mask.inside[(v * w + u) as usize]);
            if grow { near.any(|m| m) } else { near.all(|m| m) }
        })
        .collect();
    Mask { width: mask.width, height: mask.height, inside }
}

/// Sets the disc of `radius` around `(cx, cy)` to `value`.
fn paint_disc(mask: &mut Mask, cx: i32, cy: i32, radius: i32, value: bool) {
    let (w, h) = (mask.width as i32, mask.height as i32);
    for y in (cy - radius).max(0)..=(cy + radius).min(h - 1) {
        for x in (cx - radius).max(0)..=(cx + radius).min(w - 1) {
            if (x - cx).pow(2) + (y - cy).pow(2) <= radius * radius {
                mask.inside[(y * w + x) as usize] = value;
            }
        }
    }
}

/// `mask` as a segmenter might give it: eroded or dilated by 1–3 pixels,
/// then, each half of the time, 1–3 holes and 1–3 blobs (discs of radius
/// 1–3 pixels) around its pixels.
pub fn noisy_mask(mask: &Mask, rng: &mut impl Rng) -> Mask {
    let mut noisy = morph(mask, rng.random_range(1..=3), rng.random_bool(0.5));
    let w = mask.width as usize;
    let on: Vec<usize> = (0..mask.inside.len()).filter(|&i| mask.inside[i]).collect();
    if on.is_empty() {
        return noisy;
    }
    for value in [false, true] {
        if !rng.random_bool(0.5) {
            continue;
        }
        for _ in 0..rng.random_range(1..=3) {
            let i = on[rng.random_range(0..on.len())];
            let radius = rng.random_range(1..=3);
            // Blobs spill over the edge; holes stay on the object.
            let spread = if value { radius + 3 } else { 0 };
            let (cx, cy) = ((i % w) as i32 + rng.random_range(-spread..=spread), (i / w) as i32 + rng.random_range(-spread..=spread));
            paint_disc(&mut noisy, cx, cy, radius, value);
        }
    }
    noisy
}

/// The pixel value at `(u, v)`, bilinear, with the border repeated.
fn sample_clamped(rgb: &RgbImage, u: f64, v: f64) -> [f64; 3] {
    let (w, h) = (f64::from(rgb.width() - 1), f64::from(rgb.height() - 1));
    let (u, v) = (u.clamp(0.0, w), v.clamp(0.0, h));
    let (x0, y0) = (u.floor(), v.floor());
    let (fx, fy) = (u - x0, v - y0);
    let (x1, y1) = ((x0 + 1.0).min(w), (y0 + 1.0).min(h));
    let at = |x: f64, y: f64| rgb.get_pixel(x as u32, y as u32).0.map(f64::from);
    let (p00, p10, p01, p11) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
    std::array::from_fn(|c| (p00[c] * (1.0 - fx) + p10[c] * fx) * (1.0 - fy) + (p01[c] * (1.0 - fx) + p11[c] * fx) * fy)
}

/// `rgb` as a camera moving along direction `angle` (radians from +x,
/// towards +y) during the exposure sees it: each pixel the mean of the
/// image along a segment of `length_px` centred on it.
pub fn motion_blur(rgb: &RgbImage, length_px: f64, angle: f64) -> RgbImage {
    // Two samples per pixel of length: no gaps along the segment.
    let samples = (2.0 * length_px).ceil() as usize + 1;
    if samples < 2 {
        return rgb.clone();
    }
    let (sin, cos) = angle.sin_cos();
    let offsets: Vec<[f64; 2]> = (0..samples).map(|k| length_px * (k as f64 / (samples - 1) as f64 - 0.5)).map(|t| [t * cos, t * sin]).collect();
    RgbImage::from_fn(rgb.width(), rgb.height(), |x, y| {
        let mut sum = [0.0; 3];
        for [du, dv] in &offsets {
            let value = sample_clamped(rgb, f64::from(x) + du, f64::from(y) + dv);
            for (s, v) in sum.iter_mut().zip(value) {
                *s += v;
            }
        }
        Rgb(sum.map(|s| (s / samples as f64).round() as u8))
    })
}

/// Adds independent Gaussian noise of standard deviation `sigma` (in units
/// of full scale) to every channel of every pixel.
pub fn sensor_noise(rgb: &mut RgbImage, sigma: f64, rng: &mut impl Rng) {
    for value in rgb.iter_mut() {
        let noise: f64 = StandardNormal.sample(rng);
        *value = (f64::from(*value) + 255.0 * sigma * noise).round().clamp(0.0, 255.0) as u8;
    }
}

/// `rgb` after a round trip through JPEG at `quality` (1–100), the
/// compression of most real cameras' frames.
pub fn jpeg_reencode(rgb: &RgbImage, quality: u8) -> Result<RgbImage> {
    let mut bytes = Vec::new();
    JpegEncoder::new_with_quality(&mut bytes, quality).encode_image(rgb).map_err(|source| SynthError::Jpeg { source })?;
    let decoded = image::load(Cursor::new(bytes), image::ImageFormat::Jpeg).map_err(|source| SynthError::Jpeg { source })?;
    Ok(decoded.to_rgb8())
}

/// Random colour changes of another camera and light: a gain per channel
/// (0.85–1.15), a hue rotation about the grey axis (±0.3 rad), saturation
/// (0.5–1.5, or grey with probability `grayscale_p`), contrast about the
/// mean (0.7–1.3) and brightness (±0.15 of full scale).
pub fn colour_jitter(rgb: &mut RgbImage, grayscale_p: f64, rng: &mut impl Rng) {
    let gain: [f64; 3] = std::array::from_fn(|_| rng.random_range(0.85..=1.15));
    let hue = rng.random_range(-0.3..=0.3f64);
    let saturation = if rng.random_bool(grayscale_p) { 0.0 } else { rng.random_range(0.5..=1.5) };
    let contrast = rng.random_range(0.7..=1.3);
    let brightness = rng.random_range(-0.15..=0.15);
    let luma = |c: [f64; 3]| 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
    // Rodrigues' rotation about k = (1,1,1)/√3: v cos θ + (k × v) sin θ + k (k·v)(1 − cos θ).
    let (sin, cos) = hue.sin_cos();
    let k = 1.0 / 3f64.sqrt();
    let rotate = |v: [f64; 3]| {
        let dot = k * (v[0] + v[1] + v[2]);
        let cross = [k * (v[2] - v[1]), k * (v[0] - v[2]), k * (v[1] - v[0])];
        std::array::from_fn::<f64, 3, _>(|c| v[c] * cos + cross[c] * sin + k * dot * (1.0 - cos))
    };
    let colours: Vec<[f64; 3]> = rgb
        .pixels()
        .map(|p| {
            let v = rotate(std::array::from_fn(|c| f64::from(p.0[c]) / 255.0 * gain[c]));
            let grey = luma(v);
            v.map(|c| grey + saturation * (c - grey))
        })
        .collect();
    let mean = colours.iter().map(|&c| luma(c)).sum::<f64>() / colours.len().max(1) as f64;
    for (pixel, colour) in rgb.pixels_mut().zip(colours) {
        *pixel = Rgb(colour.map(|c| ((mean + contrast * (c - mean) + brightness).clamp(0.0, 1.0) * 255.0).round() as u8));
    }
}
