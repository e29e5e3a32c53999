//! Overlay pictures of estimated poses: the model rendered at a pose,
//! blended onto the frame, with its silhouette's contour.

use image::{Rgb, RgbImage};
use lie::{Camera, Se3};
use refine::CropWindow;
use render::{GpuContext, Renderer};
use splat::RenderSettings;

use crate::error::Result;
use crate::models::ObjectModel;

/// How a pose is drawn: its contour's colour and the weight of the render
/// blended onto the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    pub contour: [u8; 3],
    pub blend: f32,
}

impl Stroke {
    /// The pose a run started from: a red contour only.
    pub const INIT: Self = Self { contour: [230, 40, 40], blend: 0.0 };
    /// The estimated pose: a green contour over the half-blended render.
    pub const ESTIMATE: Self = Self { contour: [40, 230, 40], blend: 0.5 };
}

/// Draws models onto frames; holds the renderer it uses.
pub struct Overlay {
    renderer: Renderer,
}

impl Overlay {
    pub fn new(ctx: &GpuContext) -> Self {
        Self { renderer: Renderer::new(ctx) }
    }

    /// Renders `model` at `cam_from_obj` (metres) seen by `camera` (the
    /// frame's) and draws it onto `canvas` in `stroke`.
    /// A pose that puts the model outside the frame draws nothing.
    pub fn draw(
        &mut self,
        ctx: &GpuContext,
        canvas: &mut RgbImage,
        camera: &Camera,
        model: &ObjectModel,
        cam_from_obj: &Se3,
        stroke: Stroke,
    ) -> Result<()> {
        let settings = RenderSettings::default();
        let Some(bounds) = model.host.bounding_box() else { return Ok(()) };
        let Ok(window) = CropWindow::around(camera, bounds, cam_from_obj, 0.05, u32::MAX, settings.near) else {
            return Ok(());
        };
        let out = self.renderer.render(ctx, &model.gpu, cam_from_obj, &window.camera, &settings)?.read(ctx)?;
        let (w, h) = (window.width as i64, window.height as i64);
        let covered = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && out.alpha[(y * w + x) as usize] > 0.5;
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = ((x + window.x0) as u32, (y + window.y0) as u32);
                if fx >= canvas.width() || fy >= canvas.height() {
                    continue;
                }
                let i = (y * w + x) as usize;
                let a = out.alpha[i].clamp(0.0, 1.0) * stroke.blend;
                let pixel = canvas.get_pixel_mut(fx, fy);
                for k in 0..3 {
                    let rendered = out.rgb[i][k].clamp(0.0, 1.0) * 255.0;
                    pixel.0[k] = (f32::from(pixel.0[k]) * (1.0 - a) + rendered * a).round() as u8;
                }
                let edge = covered(x, y) && [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(dx, dy)| !covered(x + dx, y + dy));
                if edge {
                    *pixel = Rgb(stroke.contour);
                }
            }
        }
        Ok(())
    }
}
