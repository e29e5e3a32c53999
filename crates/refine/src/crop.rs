//! The window of the image the refiner works on, and the observation
//! resampled into it.
//!
//! The window is the projection of the model's bounding box at the initial
//! pose, grown by a margin and clipped to the image (pixels outside the
//! image have no observation, and an SSIM over them would pull the object
//! inwards). It is rendered at its native pixels (`Camera::crop`) unless its
//! longer side exceeds the cap; then the crop camera's intrinsics are scaled
//! by `render / window` per axis and every render pixel averages the image
//! pixels whose centres fall inside it (`splat::binning`).

use lie::{Camera, Intrinsics, Se3, Vector3};
use splat::binning::Binning;

use crate::error::{RefineError, Result};

/// An observed full frame. Colours in [0, 1] (the same colour space as the
/// model's), depth in metres along the optical axis (≤ 0 or non-finite:
/// missing), the object's mask; all row-major, `camera.width × camera.height`.
#[derive(Clone, Copy, Debug)]
pub struct ObservedFrame<'a> {
    pub rgb: &'a [[f32; 3]],
    /// `None`: RGB-only refinement (no depth loss).
    pub depth: Option<&'a [f32]>,
    pub mask: &'a [bool],
    /// Pixels outside the mask where something else stands in front (the
    /// other objects' masks): whether the object lies behind them is
    /// unknown, so the silhouette term never counts them, and with
    /// [`crate::RefineOptions::occluders_unknown`] no loss term does (the
    /// object may then extend under them unpunished). `None`: nothing is
    /// known to hide the object.
    pub occluders: Option<&'a [bool]>,
    pub camera: Camera,
}

/// Where the refiner looked: a window of the full image and the camera that
/// renders it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropWindow {
    /// Left column of the window in the full image.
    pub x0: i64,
    /// Top row of the window in the full image.
    pub y0: i64,
    /// Window size in full-image pixels.
    pub width: u32,
    pub height: u32,
    /// The camera the refiner renders with: the window, downscaled to at
    /// most `max_crop_side` pixels on its longer side.
    pub camera: Camera,
    /// The window at the frame's resolution (`width × height`).
    pub native: Camera,
}

impl CropWindow {
    /// The window around `box_obj` (min, max corners, object frame, metres)
    /// seen from `cam_from_obj`.
    pub fn around(
        camera: &Camera,
        box_obj: ([f32; 3], [f32; 3]),
        cam_from_obj: &Se3,
        margin: f64,
        max_side: u32,
        near_m: f64,
    ) -> Result<Self> {
        let (lo, hi) = box_obj;
        let (mut u_min, mut u_max, mut v_min, mut v_max) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for corner in 0..8 {
            let pick = |axis: usize| f64::from(if corner >> axis & 1 == 0 { lo[axis] } else { hi[axis] });
            let p = cam_from_obj.transform(&Vector3::new(pick(0), pick(1), pick(2)));
            if p.z <= near_m {
                return Err(RefineError::BehindCamera { z_m: p.z, near_m });
            }
            let [u, v] = camera.intrinsics.project(&p);
            (u_min, u_max, v_min, v_max) = (u_min.min(u), u_max.max(u), v_min.min(v), v_max.max(v));
        }
        let grow_u = margin * (u_max - u_min) + 1.0;
        let grow_v = margin * (v_max - v_min) + 1.0;
        let x0 = (u_min - grow_u).floor() as i64;
        let x1 = (u_max + grow_u).ceil() as i64 + 1;
        let y0 = (v_min - grow_v).floor() as i64;
        let y1 = (v_max + grow_v).ceil() as i64 + 1;
        let (w, h) = (i64::from(camera.width), i64::from(camera.height));
        let (cx0, cx1, cy0, cy1) = (x0.max(0), x1.min(w), y0.max(0), y1.min(h));
        if cx1 <= cx0 || cy1 <= cy0 {
            return Err(RefineError::CropOutsideImage { x0, x1, y0, y1, width: camera.width, height: camera.height });
        }
        let (width, height) = ((cx1 - cx0) as u32, (cy1 - cy0) as u32);
        let native = camera.crop(cx0, cy0, width, height)?;
        let scale = (f64::from(max_side) / f64::from(width.max(height))).min(1.0);
        let render_width = ((f64::from(width) * scale).round() as u32).max(1);
        let render_height = ((f64::from(height) * scale).round() as u32).max(1);
        let (sx, sy) = (f64::from(render_width) / f64::from(width), f64::from(render_height) / f64::from(height));
        let k = native.intrinsics;
        // Pixel centres are integers: the window pixel c spans [c − ½, c + ½),
        // which is [(c − ½)·s, (c + ½)·s) in render pixels, centre (c + ½)·s − ½.
        let intrinsics = Intrinsics::new(k.fx * sx, k.fy * sy, (k.cx + 0.5) * sx - 0.5, (k.cy + 0.5) * sy - 0.5)?;
        Ok(Self { x0: cx0, y0: cy0, width, height, camera: Camera::new(intrinsics, render_width, render_height), native })
    }

    /// Window pixels per render pixel along x and y (1 when not downscaled):
    /// the `RenderSettings::pixel_scale` that renders what [`Self::resample`]
    /// makes of the frame.
    pub fn pixel_scale(&self) -> [f64; 2] {
        [f64::from(self.width) / f64::from(self.camera.width), f64::from(self.height) / f64::from(self.camera.height)]
    }

    /// How the window's pixels bin into the render's.
    pub fn binning(&self) -> Result<Binning> {
        Binning::new([self.width, self.height], [self.camera.width, self.camera.height]).map_err(RefineError::Crop)
    }

    /// The render pixel that image pixel (x, y) of the window falls into.
    fn render_index(&self, binning: &Binning, x: i64, y: i64) -> usize {
        let col = binning.coarse_of(0, (x - self.x0) as u32);
        let row = binning.coarse_of(1, (y - self.y0) as u32);
        (row * self.camera.width + col) as usize
    }

    /// The observation inside the window at render resolution. The colour
    /// is the frame's masked by the object's mask (black, the render
    /// background, outside), as the reference masks its target image. With
    /// `masked_average` it is the average of that masked colour over the
    /// render pixel's frame pixels, so a pixel on the silhouette is
    /// partly dark, as a render of it downscaled is; without, a render
    /// pixel is either the mean of all its frame pixels (when most are in
    /// the mask) or black, which makes a downscaled silhouette look
    /// smaller. Depth is averaged over valid pixels on the render pixel's
    /// side of the mask, so silhouettes do not blend the object's depth
    /// with the background's. A render pixel outside the mask is hidden when
    /// any of its pixels is an occluder, and with `occluders_unknown`
    /// unknown when most of them are. The coverage is the share of its frame
    /// pixels in the mask.
    pub(crate) fn resample(
        &self,
        observed: &ObservedFrame,
        masked_average: bool,
        occluders_unknown: bool,
    ) -> Result<CroppedObservation> {
        let n = (self.camera.width * self.camera.height) as usize;
        let binning = self.binning()?;
        let mut rgb_sum = vec![[0.0f64; 3]; n];
        let mut count = vec![0u32; n];
        let mut masked = vec![0u32; n];
        let mut hidden = vec![0u32; n];
        let image_width = i64::from(observed.camera.width);
        let index = |x: i64, y: i64| (y * image_width + x) as usize;
        for y in self.y0..self.y0 + i64::from(self.height) {
            for x in self.x0..self.x0 + i64::from(self.width) {
                let (r, s) = (self.render_index(&binning, x, y), index(x, y));
                if observed.mask[s] || !masked_average {
                    for (sum, &c) in rgb_sum[r].iter_mut().zip(&observed.rgb[s]) {
                        *sum += f64::from(c);
                    }
                }
                count[r] += 1;
                masked[r] += u32::from(observed.mask[s]);
                hidden[r] += u32::from(!observed.mask[s] && observed.occluders.is_some_and(|o| o[s]));
            }
        }
        let mask: Vec<bool> = (0..n).map(|r| 2 * masked[r] > count[r]).collect();
        let unknown = (0..n).map(|r| occluders_unknown && !mask[r] && 2 * hidden[r] > count[r]).collect();
        let rgb = (0..n)
            .map(|r| match (mask[r] || masked_average, count[r]) {
                (true, c) if c > 0 => rgb_sum[r].map(|v| (v / f64::from(c)) as f32),
                _ => [0.0; 3],
            })
            .collect();
        let depth = observed.depth.map(|depth| {
            let mut sum = vec![0.0f64; n];
            let mut valid = vec![0u32; n];
            for y in self.y0..self.y0 + i64::from(self.height) {
                for x in self.x0..self.x0 + i64::from(self.width) {
                    let (r, s) = (self.render_index(&binning, x, y), index(x, y));
                    let d = depth[s];
                    if d.is_finite() && d > 0.0 && observed.mask[s] == mask[r] {
                        sum[r] += f64::from(d);
                        valid[r] += 1;
                    }
                }
            }
            (0..n).map(|r| if valid[r] > 0 { (sum[r] / f64::from(valid[r])) as f32 } else { 0.0 }).collect()
        });
        let coverage = (0..n).map(|r| if count[r] > 0 { masked[r] as f32 / count[r] as f32 } else { 0.0 }).collect();
        let hidden = (0..n).map(|r| !mask[r] && hidden[r] > 0).collect();
        Ok(CroppedObservation { rgb, depth, mask, unknown, hidden, coverage })
    }
}

/// The observation at render resolution.
#[derive(Clone, Debug)]
pub(crate) struct CroppedObservation {
    pub rgb: Vec<[f32; 3]>,
    /// Metres, 0 where missing.
    pub depth: Option<Vec<f32>>,
    pub mask: Vec<bool>,
    /// Outside the mask and hidden by occluders: counted by no loss term.
    pub unknown: Vec<bool>,
    /// Outside the mask, some of it an occluder's: not counted by the
    /// silhouette term.
    pub hidden: Vec<bool>,
    /// The share of each pixel's frame pixels in the mask (the silhouette
    /// term's target). The outlier rejection leaves it as it is: a pixel
    /// it drops from the mask is the object's behind an occluder.
    pub coverage: Vec<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use lie::So3;

    fn camera() -> Camera {
        Camera::new(Intrinsics::new(500.0, 500.0, 320.0, 240.0).unwrap(), 640, 480)
    }

    fn at(z: f64) -> Se3 {
        Se3::new(So3::identity(), Vector3::new(0.0, 0.0, z))
    }

    const BOX: ([f32; 3], [f32; 3]) = ([-0.05; 3], [0.05; 3]);

    #[test]
    fn window_holds_the_projected_box_with_its_margin() {
        let w = CropWindow::around(&camera(), BOX, &at(1.0), 0.1, 1000, 0.01).unwrap();
        // The near face projects to ±0.05/0.95·500 ≈ ±26.3 px around the centre.
        assert!(w.x0 <= 320 - 29 && w.x0 >= 320 - 36, "{w:?}");
        assert_eq!(w.camera, camera().crop(w.x0, w.y0, w.width, w.height).unwrap());
        assert_eq!(w.native, w.camera);
    }

    #[test]
    fn large_windows_render_downscaled_with_consistent_intrinsics() {
        let w = CropWindow::around(&camera(), BOX, &at(0.3), 0.1, 64, 0.01).unwrap();
        assert_eq!(w.camera.width.max(w.camera.height), 64);
        assert_eq!(w.native, camera().crop(w.x0, w.y0, w.width, w.height).unwrap());
        let binning = w.binning().unwrap();
        assert!(binning.downscales() && binning.fine() == [w.width, w.height] && binning.coarse() == [w.camera.width, w.camera.height]);
        // The object centre must land on the same spot in both cameras.
        let p = Vector3::new(0.01, -0.02, 0.3);
        let [u, v] = camera().intrinsics.project(&p);
        let [ur, vr] = w.camera.intrinsics.project(&p);
        let expect_u = (u - w.x0 as f64 + 0.5) * f64::from(w.camera.width) / f64::from(w.width) - 0.5;
        let expect_v = (v - w.y0 as f64 + 0.5) * f64::from(w.camera.height) / f64::from(w.height) - 0.5;
        assert!((ur - expect_u).abs() < 1e-9 && (vr - expect_v).abs() < 1e-9);
    }

    #[test]
    fn refuses_a_box_behind_the_camera_or_off_the_image() {
        assert!(matches!(
            CropWindow::around(&camera(), BOX, &at(0.02), 0.1, 64, 0.01),
            Err(RefineError::BehindCamera { .. })
        ));
        let aside = Se3::new(So3::identity(), Vector3::new(5.0, 0.0, 1.0));
        assert!(matches!(
            CropWindow::around(&camera(), BOX, &aside, 0.1, 64, 0.01),
            Err(RefineError::CropOutsideImage { .. })
        ));
    }

    #[test]
    fn resampling_averages_and_blanks_outside_the_mask() {
        let cam = Camera::new(Intrinsics::new(10.0, 10.0, 2.0, 2.0).unwrap(), 4, 4);
        let window = CropWindow {
            x0: 0,
            y0: 0,
            width: 4,
            height: 4,
            camera: Camera::new(Intrinsics::new(5.0, 5.0, 0.75, 0.75).unwrap(), 2, 2),
            native: cam,
        };
        let rgb: Vec<[f32; 3]> = (0..16).map(|i| [i as f32 / 16.0; 3]).collect();
        let mask: Vec<bool> = (0..16).map(|i| i % 4 < 2).collect();
        let depth: Vec<f32> = (0..16).map(|i| if i == 0 { 0.0 } else { 1.0 }).collect();
        let observed = ObservedFrame { rgb: &rgb, depth: Some(&depth), mask: &mask, occluders: None, camera: cam };
        let out = window.resample(&observed, true, true).unwrap();
        assert_eq!(out.mask, vec![true, false, true, false]);
        assert_eq!(out.coverage, vec![1.0, 0.0, 1.0, 0.0]);
        // Top-left block: pixels 0, 1, 4, 5.
        assert!((out.rgb[0][0] - 10.0 / 64.0).abs() < 1e-6);
        assert_eq!(out.rgb[1], [0.0; 3]);
        assert_eq!(out.depth.unwrap()[0], 1.0);
        assert_eq!(out.unknown, vec![false; 4]);
        assert_eq!(out.hidden, vec![false; 4]);

        // Occluders over columns 2–3 of the top rows and over mask pixel 0:
        // the mask wins where they overlap; a render pixel outside the mask
        // is hidden where any of its pixels is an occluder, and (when
        // occluders are unknown) unknown where most are.
        let occluders: Vec<bool> = (0..16).map(|i| i == 0 || (i < 8 && i % 4 >= 2) || i == 14).collect();
        let occluded = ObservedFrame { occluders: Some(&occluders), ..observed };
        let out = window.resample(&occluded, true, true).unwrap();
        assert_eq!(out.mask, vec![true, false, true, false]);
        assert_eq!(out.unknown, vec![false, true, false, false]);
        assert_eq!(out.hidden, vec![false, true, false, true]);
        let known = window.resample(&occluded, true, false).unwrap();
        assert_eq!(known.unknown, vec![false; 4]);
        assert_eq!(known.hidden, out.hidden);

        // A mask of column 0 only: half of each left block, not a majority.
        // The masked average darkens the edge by that half; without it the
        // block is black.
        let mask: Vec<bool> = (0..16).map(|i| i % 4 == 0).collect();
        let observed = ObservedFrame { mask: &mask, ..observed };
        let (averaged, blanked) =
            (window.resample(&observed, true, false).unwrap(), window.resample(&observed, false, false).unwrap());
        assert_eq!(averaged.mask, vec![false; 4]);
        assert_eq!(averaged.coverage, vec![0.5, 0.0, 0.5, 0.0]);
        assert!((averaged.rgb[0][0] - 4.0 / 64.0).abs() < 1e-6, "{:?}", averaged.rgb[0]);
        assert!((averaged.rgb[2][0] - 20.0 / 64.0).abs() < 1e-6, "{:?}", averaged.rgb[2]);
        assert_eq!(averaged.rgb[1], [0.0; 3]);
        assert_eq!(blanked.rgb, vec![[0.0; 3]; 4]);
    }
}
