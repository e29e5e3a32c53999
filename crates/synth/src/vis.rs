//! Overlays for a person to look at: each ground-truth instance tinted on
//! its frame in its own colour, so that a wrong mask or box shows at a
//! glance.

use std::path::Path;

use bop::{BBox, Dataset};
use image::{Rgb, RgbImage};

use crate::bop_files::{create_dir, write_rgb};
use crate::error::{Result, SynthError};
use crate::gt::ObjectGt;

/// Instance colours, sRGB; instance `i` of a frame takes entry `i mod 8`.
/// Saturated and far apart in hue, so that neighbours are told apart.
pub const PALETTE: [[u8; 3]; 8] = [[230, 25, 75], [60, 180, 75], [0, 130, 200], [255, 225, 25], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230]];

/// Period of the diagonal hatching of the occluded part, pixels; the first
/// `HATCH_WIDTH` diagonals of each period are tinted.
const HATCH_PERIOD: u32 = 6;
const HATCH_WIDTH: u32 = 2;

/// A mask whose size is not that of the image it is drawn on.
#[derive(Debug, thiserror::Error)]
#[error("the masks of instance {gt_index} are {mask_size:?} and {visib_size:?} pixels, the image {image_size:?}")]
pub struct MaskSizeMismatch {
    pub gt_index: usize,
    pub mask_size: (u32, u32),
    pub visib_size: (u32, u32),
    pub image_size: (u32, u32),
}

/// `rgb` with, for each object in order (later ones drawn over earlier
/// ones), its visible mask tinted half-way to its [`PALETTE`] colour, the
/// occluded rest of its silhouette hatched in that colour, and its
/// `bbox_obj` outlined in it (the parts inside the image; an empty box,
/// as BOP writes for invisible objects, is not drawn). The outlines are
/// drawn over every tint so that no mask hides a box.
pub fn overlay(rgb: &RgbImage, objects: &[ObjectGt]) -> Result<RgbImage, MaskSizeMismatch> {
    let image_size = rgb.dimensions();
    for (gt_index, object) in objects.iter().enumerate() {
        let (mask_size, visib_size) = ((object.mask.width, object.mask.height), (object.mask_visib.width, object.mask_visib.height));
        if mask_size != image_size || visib_size != image_size {
            return Err(MaskSizeMismatch { gt_index, mask_size, visib_size, image_size });
        }
    }
    let mut out = rgb.clone();
    for (index, object) in objects.iter().enumerate() {
        let colour = PALETTE[index % PALETTE.len()];
        for (x, y, pixel) in out.enumerate_pixels_mut() {
            let hatched = (x + y) % HATCH_PERIOD < HATCH_WIDTH;
            if object.mask_visib.get(x, y) || (hatched && object.mask.get(x, y)) {
                *pixel = half_way(*pixel, colour);
            }
        }
    }
    for (index, object) in objects.iter().enumerate() {
        outline(&mut out, &object.info.bbox_obj, Rgb(PALETTE[index % PALETTE.len()]));
    }
    Ok(out)
}

fn half_way(pixel: Rgb<u8>, colour: [u8; 3]) -> Rgb<u8> {
    Rgb(std::array::from_fn(|c| (u16::from(pixel.0[c]) + u16::from(colour[c])).div_ceil(2) as u8))
}

/// The border pixels of a BOP box (`x..=x + width`, `y..=y + height`),
/// clipped to the image.
fn outline(image: &mut RgbImage, bbox: &BBox, colour: Rgb<u8>) {
    if bbox.width < 0 || bbox.height < 0 {
        return;
    }
    let (x0, y0) = (i64::from(bbox.x), i64::from(bbox.y));
    let (x1, y1) = (x0 + i64::from(bbox.width), y0 + i64::from(bbox.height));
    let (w, h) = (i64::from(image.width()), i64::from(image.height()));
    let mut put = |x: i64, y: i64| {
        if (0..w).contains(&x) && (0..h).contains(&y) {
            image.put_pixel(x as u32, y as u32, colour);
        }
    };
    for x in x0.max(0)..=x1.min(w - 1) {
        put(x, y0);
        put(x, y1);
    }
    for y in y0.max(0)..=y1.min(h - 1) {
        put(x0, y);
        put(x1, y);
    }
}

/// Writes [`overlay`] of every frame of `split` that has ground truth to
/// `out_dir/{scene_id:06}_{im_id:06}.png`, from the colour images, `mask/`,
/// `mask_visib/` and `scene_gt_info.json` on disk (so it shows what the
/// dataset holds, whoever wrote it). `on_frame(done, total)` is called
/// after each frame; returns the number of images written.
pub fn write_overlays(dataset: &Dataset, split: &str, out_dir: &Path, mut on_frame: impl FnMut(usize, usize)) -> Result<usize> {
    let mut scenes = dataset.split(split)?.scenes().collect::<bop::Result<Vec<_>>>()?;
    scenes.retain(|s| s.has_gt());
    create_dir(out_dir)?;
    let total = scenes.iter().map(|s| s.frames().len()).sum();
    let mut done = 0;
    for scene in &scenes {
        for frame in scene.frames() {
            let objects = frame
                .gt
                .iter()
                .enumerate()
                .map(|(gt_index, gt)| {
                    let info =
                        gt.info.ok_or_else(|| SynthError::MissingGtInfo { path: scene.dir().join("scene_gt_info.json"), im_id: frame.im_id, gt_index })?;
                    Ok(ObjectGt { mask: frame.mask(gt_index)?, mask_visib: frame.mask_visib(gt_index)?, info })
                })
                .collect::<Result<Vec<_>>>()?;
            let rgb_path = frame.rgb_path()?;
            let picture = overlay(&frame.rgb()?, &objects).map_err(|source| SynthError::Overlay { rgb: rgb_path, source })?;
            write_rgb(&out_dir.join(format!("{:06}_{:06}.png", frame.scene_id, frame.im_id)), &picture)?;
            done += 1;
            on_frame(done, total);
        }
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bop::{GtInfo, Mask};

    const GREY: Rgb<u8> = Rgb([100, 100, 100]);

    fn mask(width: u32, height: u32, inside: impl Fn(u32, u32) -> bool) -> Mask {
        Mask { width, height, inside: (0..width * height).map(|i| inside(i % width, i / width)).collect() }
    }

    fn object(mask: Mask, mask_visib: Mask, bbox_obj: BBox) -> ObjectGt {
        let info = GtInfo { bbox_obj, bbox_visib: bbox_obj, px_count_all: 0, px_count_valid: 0, px_count_visib: 0, visib_fract: 0.0 };
        ObjectGt { mask, mask_visib, info }
    }

    #[test]
    fn tints_the_visible_mask_hatches_the_occluded_part_and_outlines_the_box() {
        let (w, h) = (24, 16);
        let rgb = RgbImage::from_pixel(w, h, GREY);
        // Silhouette: columns 4..=11, rows 4..=11; visible: its left half.
        let silhouette = |x: u32, y: u32| (4..=11).contains(&x) && (4..=11).contains(&y);
        let first = object(mask(w, h, silhouette), mask(w, h, |x, y| silhouette(x, y) && x <= 7), BBox { x: 3, y: 3, width: 9, height: 9 });
        // A second instance with a box running off the image's right edge.
        let second = object(mask(w, h, |x, y| x == 18 && y == 8), mask(w, h, |x, y| x == 18 && y == 8), BBox { x: 16, y: 6, width: 20, height: 4 });
        let out = overlay(&rgb, &[first, second]).unwrap();

        let [red, green] = [PALETTE[0], PALETTE[1]];
        let tinted_red = Rgb([165, 63, 88]); // half-way from grey 100 to (230, 25, 75), rounded up
        assert_eq!(*out.get_pixel(5, 5), tinted_red, "visible pixel");
        assert_eq!(*out.get_pixel(7, 11), tinted_red, "visible pixel");
        // Occluded part: tinted on the hatch diagonals only.
        assert_eq!((9 + 9) % HATCH_PERIOD, 0);
        assert_eq!(*out.get_pixel(9, 9), tinted_red, "occluded pixel on a hatch line");
        assert_eq!((10 + 10) % HATCH_PERIOD, 2);
        assert_eq!(*out.get_pixel(10, 10), GREY, "occluded pixel between hatch lines");
        // The box: its border, in full colour; nothing inside it off the mask.
        for (x, y) in [(3, 3), (12, 3), (3, 12), (12, 12), (8, 3), (3, 8)] {
            assert_eq!(out.get_pixel(x, y).0, red, "box border at ({x}, {y})");
        }
        assert_eq!(*out.get_pixel(13, 13), GREY, "outside everything");
        assert_eq!(*out.get_pixel(2, 8), GREY, "left of the box");
        // The second instance in its own colour; its box clipped, not wrapped.
        assert_eq!(*out.get_pixel(18, 8), Rgb([80, 140, 88]));
        for (x, y) in [(16, 6), (23, 6), (16, 10), (23, 10), (16, 8)] {
            assert_eq!(out.get_pixel(x, y).0, green, "second box at ({x}, {y})");
        }
        assert_eq!(*out.get_pixel(23, 8), GREY, "no right edge inside the image");
        assert_eq!(*out.get_pixel(0, 6), GREY, "a clipped box does not wrap around");
    }

    #[test]
    fn an_empty_box_is_not_drawn_and_a_mask_of_another_size_is_an_error() {
        let rgb = RgbImage::from_pixel(8, 8, GREY);
        let none = |_, _| false;
        let invisible = object(mask(8, 8, none), mask(8, 8, none), BBox { x: -1, y: -1, width: -1, height: -1 });
        assert_eq!(overlay(&rgb, &[invisible]).unwrap(), rgb);

        let wrong = object(mask(8, 8, none), mask(8, 4, none), BBox { x: 0, y: 0, width: 1, height: 1 });
        let err = overlay(&rgb, &[object(mask(8, 8, none), mask(8, 8, none), BBox { x: -1, y: -1, width: -1, height: -1 }), wrong]).unwrap_err();
        assert_eq!((err.gt_index, err.visib_size, err.image_size), (1, (8, 4), (8, 8)));
    }
}
