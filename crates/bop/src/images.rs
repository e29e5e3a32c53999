//! Decoding frame images: depth PNGs to metres, mask PNGs to booleans.

use std::path::Path;

use image::DynamicImage;

use crate::error::{BopError, Result};
use crate::json::M_PER_MM;

/// A depth image in metres, row-major from the top-left; 0 marks pixels
/// without a measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub depth_m: Vec<f32>,
}

impl DepthMap {
    /// Depth at column `x`, row `y`, metres (0 = invalid); panics outside the image.
    pub fn get(&self, x: u32, y: u32) -> f32 {
        self.depth_m[y as usize * self.width as usize + x as usize]
    }
}

/// A binary object mask, row-major from the top-left.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask {
    pub width: u32,
    pub height: u32,
    pub inside: Vec<bool>,
}

impl Mask {
    /// Whether column `x`, row `y` is inside; panics outside the image.
    pub fn get(&self, x: u32, y: u32) -> bool {
        self.inside[y as usize * self.width as usize + x as usize]
    }

    /// Number of pixels inside the mask.
    pub fn count(&self) -> usize {
        self.inside.iter().filter(|&&v| v).count()
    }

    /// BOP's box of the pixels inside (`bbox_visib` of a visibility mask);
    /// `None` for an empty mask.
    pub fn bbox(&self) -> Option<crate::BBox> {
        let width = self.width as usize;
        crate::BBox::of_pixels(
            self.inside.iter().enumerate().filter(|(_, &v)| v).map(|(i, _)| ((i % width) as i64, (i / width) as i64)),
        )
    }
}

pub(crate) fn decode(path: &Path) -> Result<DynamicImage> {
    if !path.is_file() {
        return Err(BopError::MissingFile { path: path.into() });
    }
    image::open(path).map_err(|source| BopError::Image {
        path: path.into(),
        source,
    })
}

pub(crate) fn check_size(
    path: &Path,
    expected: Option<(u32, u32)>,
    (actual_width, actual_height): (u32, u32),
) -> Result<()> {
    match expected {
        Some((width, height)) if (width, height) != (actual_width, actual_height) => {
            Err(BopError::ImageSize {
                path: path.into(),
                width,
                height,
                actual_width,
                actual_height,
            })
        }
        _ => Ok(()),
    }
}

/// A 16-bit depth PNG where value · `depth_scale` is millimetres.
pub(crate) fn read_depth_m(path: &Path, depth_scale: f64) -> Result<DepthMap> {
    // An 8-bit image here is a wrong file, not a coarse depth map: refuse it
    // rather than let `into_luma16` rescale it.
    let raw = match decode(path)? {
        DynamicImage::ImageLuma16(raw) => raw,
        other => {
            return Err(BopError::ImageFormat {
                path: path.into(),
                expected: "a 16-bit grayscale PNG",
                found: format!("{:?} pixels", other.color()),
            })
        }
    };
    let m_per_unit = (depth_scale * M_PER_MM) as f32;
    Ok(DepthMap {
        width: raw.width(),
        height: raw.height(),
        depth_m: raw
            .pixels()
            .map(|p| f32::from(p.0[0]) * m_per_unit)
            .collect(),
    })
}

/// Any grayscale (or colour) PNG; non-zero pixels are inside.
pub(crate) fn read_mask(path: &Path) -> Result<Mask> {
    let gray = decode(path)?.into_luma8();
    Ok(Mask {
        width: gray.width(),
        height: gray.height(),
        inside: gray.pixels().map(|p| p.0[0] > 0).collect(),
    })
}

/// The pixels as RGB in [0, 1], row-major: what renders are compared with.
pub fn unit_rgb(rgb: &image::RgbImage) -> Vec<[f32; 3]> {
    rgb.pixels().map(|p| p.0.map(|v| f32::from(v) / 255.0)).collect()
}

/// The 8-bit image of `width`×`height` colours in [0, 1] (clamped), the
/// inverse of [`unit_rgb`] to the byte; `None` when the sizes disagree.
pub fn rgb8_from_unit(rgb: &[[f32; 3]], width: u32, height: u32) -> Option<image::RgbImage> {
    let bytes = rgb.iter().flatten().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
    image::RgbImage::from_raw(width, height, bytes)
}

/// An 8-bit RGB image sampled bilinearly at frame point (u, v), pixel centres
/// at integers, as sRGB values in [0, 1]; texels outside the image count as
/// black. Crops for the Pose-Unet are cut with it, at training
/// (synth) and at inference (coarse), so the two see the same pixels.
pub fn sample_rgb_bilinear(rgb: &image::RgbImage, u: f64, v: f64) -> [f32; 3] {
    let (x0, y0) = (u.floor(), v.floor());
    let (fx, fy) = ((u - x0) as f32, (v - y0) as f32);
    let texel = |x: f64, y: f64| -> [f32; 3] {
        if x < 0.0 || y < 0.0 || x >= f64::from(rgb.width()) || y >= f64::from(rgb.height()) {
            return [0.0; 3];
        }
        rgb.get_pixel(x as u32, y as u32).0.map(|c| f32::from(c) / 255.0)
    };
    let [a, b, c, d] = [texel(x0, y0), texel(x0 + 1.0, y0), texel(x0, y0 + 1.0), texel(x0 + 1.0, y0 + 1.0)];
    std::array::from_fn(|ch| (a[ch] * (1.0 - fx) + b[ch] * fx) * (1.0 - fy) + (c[ch] * (1.0 - fx) + d[ch] * fx) * fy)
}

#[cfg(test)]
mod tests {
    use super::sample_rgb_bilinear;

    #[test]
    fn bilinear_sampling_weights_the_four_texels_and_is_black_outside() {
        let rgb = image::RgbImage::from_fn(2, 2, |x, y| image::Rgb([(100 * x + 50 * y) as u8, 255, 0]));
        let at = |u, v| sample_rgb_bilinear(&rgb, u, v);
        assert_eq!(at(1.0, 1.0), [150.0 / 255.0, 1.0, 0.0]);
        // A quarter of the way from (0,0) to (1,0), halfway down to row 1.
        let [r, g, _] = at(0.25, 0.5);
        // Row 0 gives 25, row 1 gives 75: their mean.
        assert!((r - 50.0 / 255.0).abs() < 1e-6, "{r}");
        assert!((g - 1.0).abs() < 1e-6);
        // Half outside on the right: the missing texels are black.
        let [_, g, _] = at(1.5, 0.0);
        assert!((g - 0.5).abs() < 1e-6, "{g}");
        assert_eq!(at(-2.0, 0.0), [0.0; 3]);
    }
}
