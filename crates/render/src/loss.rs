//! The image losses of the render-and-compare refiner and of 3DGS
//! reconstruction on the GPU, with their gradients:
//! `λ·L1(x) + (1 − λ)·(1 − SSIM(x)) + β·L1(depth) + σ·L2(s(alpha) − coverage)` of the exposed render
//! `x = scale·rgb + offset` against an observation. The semantics are those
//! of [`splat::loss`] (same [`LossConfig`], same [`LossTerms`]), whose f64 CPU
//! reference `splat::reference::loss` is the oracle of the tests; the
//! exposure affine is ours.
//!
//! One evaluation is one compute pass:
//! ```text
//! pointwise   render, observation → planes x, x², x·y; L1, depth, silhouette partials
//! blur ×2     horizontal, then vertical: the SSIM window on those 9 planes
//! ssim        the SSIM map → its derivatives w.r.t. the blurred moments
//! blur ×2     the blur's adjoint (the same blur) on those derivatives
//! reduce      L1 and depth sums and pixel counts, Σ(1 − SSIM), Σ silhouette → sums[0..6]
//! gradient    ∂L/∂images (the backward pass's input), exposure partials
//! reduce      ∂L/∂scale, ∂L/∂offset → sums[6..12]
//! ```
//! The observation's own blurred moments (blur(y), blur(y²)) depend on
//! nothing else, so [`GpuLoss::upload_observation`] computes them once per
//! frame and every iteration reuses them. Every sum is a fixed tree, so the
//! same inputs give the same bits; no kernel loops more than 11 times per
//! thread (lavapipe stops loops after 65,535 iterations).
//!
//! Buffer layouts (all row-major, origin top-left, n = width·height):
//! - the render: [`GpuFrame::pixels`], `Pixel` of `shaders/render_common.wgsl`;
//! - the observation: 6 × 4 bytes per pixel, `Observed` of `shaders/loss_common.wgsl`;
//! - the gradient images: a [`GpuImageGradients`], one [`PixelGradient`] per
//!   pixel (∂L/∂rgb, ∂L/∂depth, ∂L/∂alpha, ∂L/∂nocs); alpha's is the
//!   silhouette term's alone and NOCS's 0, as in the reference (the alpha
//!   threshold is a constant mask);
//! - the sums: 12 f32, the slots `SUM_*` of `shaders/loss_common.wgsl`.
//!
//! ```text
//! let mut loss = GpuLoss::new(&ctx);
//! let observed = loss.upload_observation(&ctx, width, height, &observation)?;
//! for _ in 0..iterations {
//!     let frame = renderer.render(&ctx, &model, &cam_from_obj, &camera, &settings)?;
//!     let values = loss.evaluate(&ctx, RenderedPixels::of_frame(&frame)?, &observed, &config, &exposure)?;
//!     let grads = backward.run(&ctx, &model, &frame, loss.image_gradients()?, &options)?;
//! }
//! ```

use splat::gradients::ImageGradients;
use splat::loss::{LossConfig, LossTerms, Observation};

use crate::backward::{BackwardError, GpuImageGradients, PixelGradient};
use crate::buffers::{read_back, storage_from, GrowBuffer, Span};
use crate::context::GpuContext;
use crate::error::RenderError;
use crate::forward::GpuFrame;
use crate::scan::{bind_group, compute_pipeline, params_buffer, DispatchGrid};
use crate::shaders::{self, Kernel};

/// Bytes of one `Pixel` of `shaders/render_common.wgsl` (11 four-byte fields).
const RENDERED_PIXEL_BYTES: u64 = 44;
/// Threads per workgroup of the per-pixel kernels.
const THREADS: u32 = 256;
/// `RUN` of `shaders/loss_blur.wgsl`: pixels one blur thread computes.
const BLUR_RUN: u32 = 4;
/// `REDUCE_BLOCK` of `shaders/loss_reduce.wgsl`: values one workgroup sums.
const REDUCE_BLOCK: u32 = 2048;
/// Planes of the rendered moments x, x², x·y (3 channels each).
const MOMENT_PLANES: u32 = 9;
/// Planes of the observed moments y, y².
const OBSERVED_MOMENT_PLANES: u32 = 6;
/// Planes of `partials`: the most any reduction sums at once (the exposure's 6).
const PARTIAL_PLANES: u32 = 6;
/// Pixel counts are summed in f32, exact up to 2^24.
pub const MAX_PIXELS: u32 = 1 << 24;
const SSIM_WINDOW_RADIUS: usize = 5;
const SSIM_WINDOW_SIGMA: f64 = 1.5;

/// The slots of the reduced sums (`SUM_*` in `shaders/loss_common.wgsl`).
mod slot {
    pub const L1: usize = 0;
    pub const L1_PIXELS: usize = 1;
    pub const DEPTH: usize = 2;
    pub const DEPTH_PIXELS: usize = 3;
    pub const DSSIM: usize = 4;
    pub const SILHOUETTE: usize = 5;
    pub const V_SCALE: usize = 6;
    pub const V_OFFSET: usize = 9;
    pub const COUNT: usize = 12;
}

/// The per-image exposure affine the refiner learns, applied to the rendered
/// colour before the loss: `x = scale·rgb + offset` per channel. A global
/// exposure has three equal channels (see [`ExposureGradient::global`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exposure {
    pub scale: [f32; 3],
    pub offset: [f32; 3],
}

impl Default for Exposure {
    /// The identity: the loss sees the render as it is.
    fn default() -> Self {
        Self { scale: [1.0; 3], offset: [0.0; 3] }
    }
}

impl Exposure {
    /// The same affine on every channel.
    pub fn global(scale: f32, offset: f32) -> Self {
        Self { scale: [scale; 3], offset: [offset; 3] }
    }
}

/// ∂L/∂ of the [`Exposure`] parameters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExposureGradient {
    pub v_scale: [f64; 3],
    pub v_offset: [f64; 3],
}

impl ExposureGradient {
    /// (∂L/∂scale, ∂L/∂offset) of a global exposure: the sums over the channels.
    pub fn global(&self) -> (f64, f64) {
        (self.v_scale.iter().sum(), self.v_offset.iter().sum())
    }
}

/// What one evaluation gives back to the host.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossValues {
    pub terms: LossTerms,
    pub v_exposure: ExposureGradient,
}

/// What the GPU loss refuses.
#[derive(Debug, thiserror::Error)]
pub enum LossError {
    #[error("observed `{field}` has {len} pixels, the {width}x{height} image has {expected}")]
    SizeMismatch { field: &'static str, len: usize, expected: usize, width: u32, height: u32 },
    #[error("observed `{field}` is {value} at pixel ({x}, {y}): not finite")]
    NonFinite { field: &'static str, x: u32, y: u32, value: f32 },
    #[error("the observation is {observed_width}x{observed_height}, the render {rendered_width}x{rendered_height}")]
    FrameSize { observed_width: u32, observed_height: u32, rendered_width: u32, rendered_height: u32 },
    #[error("image is {width}x{height}: the loss needs 1 to {MAX_PIXELS} pixels")]
    ImageSize { width: u32, height: u32 },
    #[error("the rendered-pixel buffer holds {bytes} bytes, a {width}x{height} image needs {needed}")]
    PixelBufferTooSmall { bytes: u64, needed: u64, width: u32, height: u32 },
    #[error("the frame holds no finished render of one pose (for a batch's views: RenderedPixels::of_view, GpuLossBatch)")]
    NoRender,
    #[error("view {view} asked of a frame of {views} views")]
    NoView { view: u32, views: u32 },
    #[error("{exposures} exposures for a frame of {views} views: one per view")]
    ExposureCount { exposures: usize, views: u32 },
    #[error("nothing evaluated yet: record or evaluate a loss first")]
    NotEvaluated,
    #[error("observed coverage is {value} at pixel ({x}, {y}): not in [0, 1]")]
    CoverageRange { x: u32, y: u32, value: f32 },
    #[error("loss setting `{field}` is {value}: not finite")]
    NonFiniteSetting { field: &'static str, value: f64 },
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("image gradients: {0}")]
    ImageGradients(#[from] BackwardError),
}

pub type Result<T, E = LossError> = std::result::Result<T, E>;

/// A render on the GPU as the loss reads it: a buffer of `Pixel`s
/// (`shaders/render_common.wgsl`), `width × height`, row-major, from pixel
/// `first` on.
#[derive(Clone, Copy, Debug)]
pub struct RenderedPixels<'a> {
    buffer: &'a wgpu::Buffer,
    first: u32,
    width: u32,
    height: u32,
}

impl<'a> RenderedPixels<'a> {
    /// The images of the frame's last render.
    pub fn of_frame(frame: &'a GpuFrame) -> Result<Self> {
        let camera = frame.camera().ok_or(LossError::NoRender)?;
        Self::new(frame.pixels(), camera.width, camera.height)
    }

    /// The images of view `view` of the frame's last batch
    /// ([`crate::Renderer::render_views_into`]).
    pub fn of_view(frame: &'a GpuFrame, view: u32) -> Result<Self> {
        let camera = frame.view_camera().ok_or(LossError::NoRender)?;
        if view >= frame.views() {
            return Err(LossError::NoView { view, views: frame.views() });
        }
        Self::at(frame.pixels(), frame.view_first_pixel(view), camera.width, camera.height)
    }

    /// Any buffer in the `Pixel` layout, at least `44·width·height` bytes.
    pub fn new(buffer: &'a wgpu::Buffer, width: u32, height: u32) -> Result<Self> {
        Self::at(buffer, 0, width, height)
    }

    fn at(buffer: &'a wgpu::Buffer, first: u32, width: u32, height: u32) -> Result<Self> {
        let n = checked_pixels(width, height)?;
        let needed = (u64::from(first) + u64::from(n)) * RENDERED_PIXEL_BYTES;
        if buffer.size() < needed {
            return Err(LossError::PixelBufferTooSmall { bytes: buffer.size(), needed, width, height });
        }
        Ok(Self { buffer, first, width, height })
    }
}

/// An observed frame on the GPU, uploaded once and reused by every
/// evaluation against it: colour, depth (0 where absent), mask (with the
/// unknown pixels), and the blurred moments blur(y), blur(y²) of its colour.
#[derive(Debug)]
pub struct GpuObservation {
    width: u32,
    height: u32,
    /// Pixels that are not unknown: the SSIM mean's count.
    known_pixels: u32,
    pixels: wgpu::Buffer,
    moments: wgpu::Buffer,
}

impl GpuObservation {
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }
}

/// `MASK_*` of `shaders/loss_common.wgsl`: the values of [`ObservedPixel::mask`].
const MASK_OUTSIDE: u32 = 0;
const MASK_INSIDE: u32 = 1;
const MASK_UNKNOWN: u32 = 2;
const MASK_HIDDEN: u32 = 3;

/// `Observed` in `shaders/loss_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ObservedPixel {
    rgb: [f32; 3],
    depth: f32,
    mask: u32,
    coverage: f32,
}

/// `LossParams` in `shaders/loss_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct LossUniforms {
    exposure_scale: [f32; 4],
    exposure_offset: [f32; 4],
    width: u32,
    height: u32,
    use_min_alpha: u32,
    min_alpha: f32,
    l1_weight: f32,
    dssim_weight: f32,
    depth_weight: f32,
    ssim_pixels: u32,
    silhouette_weight: f32,
    render_first: u32,
    gradient_first: u32,
    _pad: u32,
}

/// `Blur` in `shaders/loss_blur.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct BlurUniforms {
    taps: [[f32; 4]; 3],
    width: u32,
    height: u32,
    axis: u32,
    _pad: u32,
}

/// `Reduce` in `shaders/loss_reduce.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ReduceUniforms {
    len: u32,
    in_stride: u32,
    out_stride: u32,
    out_offset: u32,
}

/// The weights of the last recorded evaluation, to turn its sums into terms.
#[derive(Clone, Copy, Debug)]
struct Recorded {
    /// Pixels the SSIM mean counts.
    ssim_pixels: u32,
    l1_weight: f64,
    depth_weight: f64,
    silhouette_weight: f64,
}

/// The compiled loss kernels (cheap to clone: wgpu's handles are shared).
#[derive(Clone)]
struct LossKernels {
    pointwise: wgpu::ComputePipeline,
    blur: wgpu::ComputePipeline,
    ssim: wgpu::ComputePipeline,
    gradient: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
    grid: DispatchGrid,
}

/// The compiled loss kernels and the buffers of one evaluation, reused (and
/// grown when an image is larger) from one evaluation to the next.
pub struct GpuLoss {
    kernels: LossKernels,
    /// The rendered moments, blurred in place (through `scratch`).
    moments: GrowBuffer,
    /// The SSIM map's derivatives, blurred in place (through `moments`).
    scratch: GrowBuffer,
    /// Per-pixel shares of the sums, `PARTIAL_PLANES` planes.
    partials: GrowBuffer,
    /// Block sums of the reduction levels between `partials` and `sums`.
    levels: [GrowBuffer; 2],
    sums: wgpu::Buffer,
    v_images: Option<GpuImageGradients>,
    recorded: Option<Recorded>,
}

impl GpuLoss {
    /// Compiles the pipelines (lavapipe finishes compiling at the first dispatch).
    pub fn new(ctx: &GpuContext) -> Self {
        let device = &ctx.device;
        let pipeline = |kernel: Kernel| compute_pipeline(device, kernel.name, &kernel.source);
        let kernels = LossKernels {
            pointwise: pipeline(shaders::loss_pointwise()),
            blur: pipeline(shaders::loss_blur()),
            ssim: pipeline(shaders::loss_ssim()),
            gradient: pipeline(shaders::loss_gradient()),
            reduce: pipeline(shaders::loss_reduce()),
            grid: DispatchGrid::new(device),
        };
        Self::with_kernels(ctx, kernels)
    }

    /// Fresh buffers around compiled kernels.
    fn with_kernels(ctx: &GpuContext, kernels: LossKernels) -> Self {
        use wgpu::BufferUsages as U;
        let device = &ctx.device;
        let buffer = |label| GrowBuffer::new(ctx, label, U::STORAGE | U::COPY_DST | U::COPY_SRC);
        Self {
            kernels,
            moments: buffer("loss moments"),
            scratch: buffer("loss blur scratch"),
            partials: buffer("loss partials"),
            levels: [buffer("loss reduction level"), buffer("loss reduction level")],
            sums: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("loss sums"),
                size: (slot::COUNT * 4) as u64,
                usage: U::STORAGE | U::COPY_DST | U::COPY_SRC,
                mapped_at_creation: false,
            }),
            v_images: None,
            recorded: None,
        }
    }

    /// Checks and uploads an observed `width × height` frame (row-major; the
    /// same type as the CPU reference's), and blurs its moments.
    pub fn upload_observation(
        &mut self,
        ctx: &GpuContext,
        width: u32,
        height: u32,
        observation: &Observation,
    ) -> Result<GpuObservation> {
        let n = checked_pixels(width, height)?;
        let expected = n as usize;
        let check_len = |field, len| {
            if len == expected {
                Ok(())
            } else {
                Err(LossError::SizeMismatch { field, len, expected, width, height })
            }
        };
        check_len("rgb", observation.rgb.len())?;
        if let Some(depth) = observation.depth {
            check_len("depth", depth.len())?;
        }
        if let Some(mask) = observation.mask {
            check_len("mask", mask.len())?;
        }
        if let Some(unknown) = observation.unknown {
            check_len("unknown", unknown.len())?;
        }
        if let Some(hidden) = observation.hidden {
            check_len("hidden", hidden.len())?;
        }
        if let Some(coverage) = observation.coverage {
            check_len("coverage", coverage.len())?;
        }
        let non_finite = |field, p: usize, value: f32| LossError::NonFinite {
            field,
            x: p as u32 % width,
            y: p as u32 / width,
            value,
        };
        if let Some((p, &value)) =
            observation.rgb.iter().enumerate().find_map(|(p, c)| c.iter().find(|v| !v.is_finite()).map(|v| (p, v)))
        {
            return Err(non_finite("rgb", p, value));
        }
        if let Some((p, &value)) =
            observation.depth.unwrap_or_default().iter().enumerate().find(|(_, d)| !d.is_finite())
        {
            return Err(non_finite("depth", p, value));
        }
        if let Some((p, &value)) =
            observation.coverage.unwrap_or_default().iter().enumerate().find(|(_, c)| !(0.0..=1.0).contains(*c))
        {
            return Err(LossError::CoverageRange { x: p as u32 % width, y: p as u32 / width, value });
        }

        let unknown = |p: usize| observation.unknown.is_some_and(|u| u[p]);
        let observed: Vec<ObservedPixel> = (0..expected)
            .map(|p| ObservedPixel {
                rgb: observation.rgb[p],
                depth: observation.depth.map_or(0.0, |d| d[p]),
                mask: if unknown(p) {
                    MASK_UNKNOWN
                } else if observation.mask.is_none_or(|m| m[p]) {
                    MASK_INSIDE
                } else if observation.hidden.is_some_and(|h| h[p]) {
                    MASK_HIDDEN
                } else {
                    MASK_OUTSIDE
                },
                coverage: observation.coverage_at(p),
            })
            .collect();
        let known_pixels = (0..expected).filter(|&p| !unknown(p)).count() as u32;
        // Planes y (r, g, b), then y² (r, g, b).
        let planes: Vec<f32> = (0..OBSERVED_MOMENT_PLANES as usize)
            .flat_map(|k| observation.rgb.iter().map(move |c| if k < 3 { c[k] } else { c[k - 3] * c[k - 3] }))
            .collect();
        let f32s = |planes: u32| u64::from(planes) * u64::from(n) * 4;
        ctx.check_binding_size("observed pixels", u64::from(n) * std::mem::size_of::<ObservedPixel>() as u64)?;
        ctx.check_binding_size("observed moments", f32s(OBSERVED_MOMENT_PLANES))?;
        self.scratch.ensure(ctx, f32s(OBSERVED_MOMENT_PLANES))?;
        let uploaded = GpuObservation {
            width,
            height,
            known_pixels,
            pixels: storage_from(ctx, "observed pixels", &observed),
            moments: storage_from(ctx, "observed moments", &planes),
        };
        ctx.scoped("observation moments", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("observation moments"),
                    timestamp_writes: crate::profile::pass("observation moments"),
                });
                self.record_blur(
                    ctx,
                    &mut pass,
                    (width, height),
                    &uploaded.moments,
                    self.scratch.buffer(),
                    OBSERVED_MOMENT_PLANES,
                );
            }
            ctx.queue.submit([encoder.finish()]);
            Ok(())
        })?;
        Ok(uploaded)
    }

    /// Records the loss of `rendered` against `observed` and its gradients
    /// into `encoder`. After the encoder is submitted, [`Self::read_values`]
    /// gives the terms and [`Self::image_gradients`] holds ∂L/∂images.
    pub fn record(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        rendered: RenderedPixels<'_>,
        observed: &GpuObservation,
        config: &LossConfig,
        exposure: &Exposure,
    ) -> Result<()> {
        // Invalidate first: a refused call must not leave the old results readable.
        self.recorded = None;
        let (width, height) = (rendered.width, rendered.height);
        let v_images = reused_or_zeros(ctx, self.v_images.take(), width, height)?;
        let recorded = self.record_to(ctx, encoder, rendered, observed, config, exposure, (v_images.buffer(), 0));
        self.v_images = Some(v_images);
        recorded.map(|_| ())
    }

    /// [`Self::record`] with ∂L/∂images written to `v_images` from pixel
    /// `first` on (a buffer of [`PixelGradient`]s large enough, checked by
    /// the caller) instead of to the loss's own image.
    #[allow(clippy::too_many_arguments)]
    fn record_to(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        rendered: RenderedPixels<'_>,
        observed: &GpuObservation,
        config: &LossConfig,
        exposure: &Exposure,
        (v_images, first): (&wgpu::Buffer, u32),
    ) -> Result<Recorded> {
        self.recorded = None;
        let (width, height) = (rendered.width, rendered.height);
        if (width, height) != (observed.width, observed.height) {
            return Err(LossError::FrameSize {
                observed_width: observed.width,
                observed_height: observed.height,
                rendered_width: width,
                rendered_height: height,
            });
        }
        let mut params = loss_uniforms(width, height, observed.known_pixels, config, exposure)?;
        params.render_first = rendered.first;
        params.gradient_first = first;
        let n = width * height;
        let f32s = |planes: u32| u64::from(planes) * u64::from(n) * 4;
        self.moments.ensure(ctx, f32s(MOMENT_PLANES))?;
        self.scratch.ensure(ctx, f32s(MOMENT_PLANES))?;
        self.partials.ensure(ctx, f32s(PARTIAL_PLANES))?;
        for level in &mut self.levels {
            level.ensure(ctx, u64::from(PARTIAL_PLANES * n.div_ceil(REDUCE_BLOCK)) * 4)?;
        }
        let device = &ctx.device;
        let params = params_buffer(device, "loss params", &params);
        let pointwise = bind_group(
            device,
            &self.kernels.pointwise,
            [
                params.as_entire_binding(),
                rendered.buffer.as_entire_binding(),
                observed.pixels.as_entire_binding(),
                self.moments.buffer().as_entire_binding(),
                self.partials.buffer().as_entire_binding(),
            ],
        );
        let ssim = bind_group(
            device,
            &self.kernels.ssim,
            [
                params.as_entire_binding(),
                self.moments.buffer().as_entire_binding(),
                observed.moments.as_entire_binding(),
                self.scratch.buffer().as_entire_binding(),
                self.partials.buffer().as_entire_binding(),
                observed.pixels.as_entire_binding(),
            ],
        );
        let gradient = bind_group(
            device,
            &self.kernels.gradient,
            [
                params.as_entire_binding(),
                rendered.buffer.as_entire_binding(),
                observed.pixels.as_entire_binding(),
                self.scratch.buffer().as_entire_binding(),
                self.sums.as_entire_binding(),
                v_images.as_entire_binding(),
                self.partials.buffer().as_entire_binding(),
            ],
        );

        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("loss"), timestamp_writes: crate::profile::pass("loss") });
        let size = (width, height);
        self.record_per_pixel(&mut pass, &self.kernels.pointwise, &pointwise, n);
        self.record_blur(ctx, &mut pass, size, self.moments.buffer(), self.scratch.buffer(), MOMENT_PLANES);
        self.record_per_pixel(&mut pass, &self.kernels.ssim, &ssim, n);
        // loss_ssim wrote the derivatives into `scratch`; their blur stays there.
        self.record_blur(ctx, &mut pass, size, self.scratch.buffer(), self.moments.buffer(), MOMENT_PLANES);
        self.record_sum(ctx, &mut pass, n, slot::L1 as u32, (slot::SILHOUETTE + 1) as u32);
        self.record_per_pixel(&mut pass, &self.kernels.gradient, &gradient, n);
        self.record_sum(ctx, &mut pass, n, slot::V_SCALE as u32, PARTIAL_PLANES);
        drop(pass);

        let recorded = Recorded {
            ssim_pixels: observed.known_pixels,
            l1_weight: config.l1_weight,
            depth_weight: config.depth_weight,
            silhouette_weight: config.silhouette_weight,
        };
        self.recorded = Some(recorded);
        Ok(recorded)
    }

    /// Records, submits and reads back: the loss of `rendered` against
    /// `observed` (the gradients stay on the GPU, [`Self::image_gradients`]).
    pub fn evaluate(
        &mut self,
        ctx: &GpuContext,
        rendered: RenderedPixels<'_>,
        observed: &GpuObservation,
        config: &LossConfig,
        exposure: &Exposure,
    ) -> Result<LossValues> {
        // Inside the error scope: bind-group creation reports wgpu errors too.
        let mut recorded = Ok(());
        ctx.scoped("loss", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            recorded = self.record(ctx, &mut encoder, rendered, observed, config, exposure);
            if recorded.is_ok() {
                ctx.queue.submit([encoder.finish()]);
            }
            Ok(())
        })?;
        recorded?;
        self.read_values(ctx)
    }

    /// The terms and the exposure gradient of the last recorded evaluation,
    /// once its encoder has been submitted.
    pub fn read_values(&self, ctx: &GpuContext) -> Result<LossValues> {
        let recorded = self.recorded.ok_or(LossError::NotEvaluated)?;
        let sums: Vec<f32> = read_back(ctx, &[self.sums_span()])?;
        Ok(values_from_sums(&recorded, &sums))
    }

    fn sums_span(&self) -> Span<'_> {
        Span { buffer: &self.sums, first: 0, count: slot::COUNT as u64 }
    }

    /// ∂L/∂images of the last recorded evaluation, for [`crate::Backward`].
    pub fn image_gradients(&self) -> Result<&GpuImageGradients> {
        self.recorded.and(self.v_images.as_ref()).ok_or(LossError::NotEvaluated)
    }

    /// Copies ∂L/∂images of the last evaluation to the host, in the CPU
    /// reference's type.
    pub fn read_gradients(&self, ctx: &GpuContext) -> Result<ImageGradients> {
        let v_images = self.image_gradients()?;
        let count = u64::from(v_images.width()) * u64::from(v_images.height());
        let pixels: Vec<PixelGradient> = read_back(ctx, &[Span { buffer: v_images.buffer(), first: 0, count }])?;
        let widen = |v: [f32; 3]| v.map(f64::from);
        Ok(ImageGradients {
            rgb: pixels.iter().map(|p| widen(p.rgb)).collect(),
            depth: pixels.iter().map(|p| f64::from(p.depth)).collect(),
            alpha: pixels.iter().map(|p| f64::from(p.alpha)).collect(),
            nocs: pixels.iter().map(|p| widen(p.nocs)).collect(),
        })
    }

    /// Overwrites every buffer the evaluation writes with NaN bit patterns,
    /// so that tests catch kernels that rely on freshly allocated (zeroed) memory.
    pub fn fill_with_garbage(&self, ctx: &GpuContext) {
        let buffers =
            [&self.moments, &self.scratch, &self.partials, &self.levels[0], &self.levels[1]].map(GrowBuffer::buffer);
        for buffer in
            buffers.into_iter().chain([&self.sums]).chain(self.v_images.as_ref().map(GpuImageGradients::buffer))
        {
            ctx.queue.write_buffer(buffer, 0, &vec![0xff; buffer.size() as usize]);
        }
    }

    /// One thread per pixel, on the 2D grid that `linear_index` unfolds.
    fn record_per_pixel(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        pipeline: &wgpu::ComputePipeline,
        group: &wgpu::BindGroup,
        n: u32,
    ) {
        let (x, y) = self.kernels.grid.shape(n.div_ceil(THREADS));
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// The SSIM window on the first `planes` planes of `data`, in place
    /// (through `scratch`, which it overwrites).
    fn record_blur(
        &self,
        ctx: &GpuContext,
        pass: &mut wgpu::ComputePass<'_>,
        (width, height): (u32, u32),
        data: &wgpu::Buffer,
        scratch: &wgpu::Buffer,
        planes: u32,
    ) {
        let taps = ssim_window();
        pass.set_pipeline(&self.kernels.blur);
        for (axis, src, dst) in [(0, data, scratch), (1, scratch, data)] {
            // One thread per run of BLUR_RUN pixels along the axis.
            let runs = if axis == 0 { width.div_ceil(BLUR_RUN) * height } else { height.div_ceil(BLUR_RUN) * width };
            let (x, y) = self.kernels.grid.shape(runs.div_ceil(THREADS));
            let params = BlurUniforms {
                taps: std::array::from_fn(|i| std::array::from_fn(|j| taps.get(4 * i + j).map_or(0.0, |&w| w as f32))),
                width,
                height,
                axis,
                _pad: 0,
            };
            let params = params_buffer(&ctx.device, "loss blur", &params);
            let group = bind_group(
                &ctx.device,
                &self.kernels.blur,
                [params.as_entire_binding(), src.as_entire_binding(), dst.as_entire_binding()],
            );
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(x, y, planes);
        }
    }

    /// Sums the first `planes` planes of `partials` (n values each) into
    /// `sums[first_slot..first_slot + planes]`, one reduction level per dispatch.
    fn record_sum(&self, ctx: &GpuContext, pass: &mut wgpu::ComputePass<'_>, n: u32, first_slot: u32, planes: u32) {
        pass.set_pipeline(&self.kernels.reduce);
        let (mut src, mut stride, mut len) = (self.partials.buffer(), n, n);
        for level in 0.. {
            let blocks = len.div_ceil(REDUCE_BLOCK);
            let (dst, out_stride, out_offset) =
                if blocks == 1 { (&self.sums, 1, first_slot) } else { (self.levels[level % 2].buffer(), blocks, 0) };
            let params = ReduceUniforms { len, in_stride: stride, out_stride, out_offset };
            let params = params_buffer(&ctx.device, "loss reduce", &params);
            let group = bind_group(
                &ctx.device,
                &self.kernels.reduce,
                [params.as_entire_binding(), src.as_entire_binding(), dst.as_entire_binding()],
            );
            pass.set_bind_group(0, &group, &[]);
            let (x, y) = self.kernels.grid.shape(blocks);
            pass.dispatch_workgroups(x, y, planes);
            if blocks == 1 {
                break;
            }
            (src, stride, len) = (dst, blocks, blocks);
        }
    }
}

/// The loss of every view of a batch ([`crate::Renderer::render_views_into`])
/// against one observation, each view with its own exposure: one submit and
/// one read-back for all of them. ∂L/∂images lands in one image of the
/// frame's [`GpuFrame::image_size`], each view's gradients in its band, which
/// is what [`crate::Backward`] takes for the batch (the padding rows below
/// each view are left as they are: the backward reads no gradient there).
///
/// ```text
/// let mut losses = GpuLossBatch::new(&ctx);
/// let observed = losses.upload_observation(&ctx, width, height, &observation)?;
/// renderer.render_views_into(&ctx, &mut frame, &model, &poses, &camera, &settings)?;
/// let values = losses.evaluate(&ctx, &frame, &observed, &config, &exposures)?;
/// let grads = backward.run(&ctx, &model, &frame, losses.image_gradients()?, &BackwardOptions::pose_only())?;
/// let twists = grads.read_view_twists(&ctx)?;
/// ```
pub struct GpuLossBatch {
    /// One per view evaluated so far (their sums and scratch), sharing kernels.
    losses: Vec<GpuLoss>,
    v_images: Option<GpuImageGradients>,
    evaluated: bool,
}

impl GpuLossBatch {
    pub fn new(ctx: &GpuContext) -> Self {
        Self { losses: vec![GpuLoss::new(ctx)], v_images: None, evaluated: false }
    }

    /// As [`GpuLoss::upload_observation`]: one observation serves every view.
    pub fn upload_observation(&mut self, ctx: &GpuContext, width: u32, height: u32, observation: &Observation) -> Result<GpuObservation> {
        self.losses[0].upload_observation(ctx, width, height, observation)
    }

    /// The loss of each view of `frame` against `observed`, in the order of
    /// the poses, view b under `exposures[b]`.
    pub fn evaluate(
        &mut self,
        ctx: &GpuContext,
        frame: &GpuFrame,
        observed: &GpuObservation,
        config: &LossConfig,
        exposures: &[Exposure],
    ) -> Result<Vec<LossValues>> {
        self.evaluated = false;
        let views = frame.views();
        if exposures.len() != views as usize {
            return Err(LossError::ExposureCount { exposures: exposures.len(), views });
        }
        let [width, height] = frame.image_size().ok_or(LossError::NoRender)?;
        while self.losses.len() < exposures.len() {
            let kernels = self.losses[0].kernels.clone();
            self.losses.push(GpuLoss::with_kernels(ctx, kernels));
        }
        let v_images = reused_or_zeros(ctx, self.v_images.take(), width, height)?;
        let mut recorded = Ok(Vec::new());
        ctx.scoped("batch loss", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            recorded = (0..views)
                .zip(&mut self.losses)
                .zip(exposures)
                .map(|((view, loss), exposure)| {
                    let rendered = RenderedPixels::of_view(frame, view)?;
                    loss.record_to(ctx, &mut encoder, rendered, observed, config, exposure, (v_images.buffer(), rendered.first))
                })
                .collect::<Result<Vec<_>>>();
            if recorded.is_ok() {
                ctx.queue.submit([encoder.finish()]);
            }
            Ok(())
        })?;
        self.v_images = Some(v_images);
        let recorded = recorded?;
        let spans: Vec<Span> = self.losses[..views as usize].iter().map(GpuLoss::sums_span).collect();
        let sums: Vec<f32> = read_back(ctx, &spans)?;
        self.evaluated = true;
        Ok(recorded.iter().zip(sums.chunks_exact(slot::COUNT)).map(|(recorded, sums)| values_from_sums(recorded, sums)).collect())
    }

    /// ∂L/∂images of the last evaluation, every view in its band.
    pub fn image_gradients(&self) -> Result<&GpuImageGradients> {
        self.v_images.as_ref().filter(|_| self.evaluated).ok_or(LossError::NotEvaluated)
    }
}

/// `old` where it has the size, else a new image of zeros.
fn reused_or_zeros(ctx: &GpuContext, old: Option<GpuImageGradients>, width: u32, height: u32) -> Result<GpuImageGradients> {
    match old {
        Some(v) if (v.width(), v.height()) == (width, height) => Ok(v),
        _ => Ok(GpuImageGradients::zeros(ctx, width, height)?),
    }
}

/// The terms and the exposure gradient from one evaluation's reduced sums.
fn values_from_sums(recorded: &Recorded, sums: &[f32]) -> LossValues {
    let sum = |s: usize| f64::from(sums[s]);
    let mean = |total: f64, count: f64| if count > 0.0 { total / count } else { 0.0 };
    let l1 = mean(sum(slot::L1), 3.0 * sum(slot::L1_PIXELS));
    let depth_l1 = mean(sum(slot::DEPTH), sum(slot::DEPTH_PIXELS));
    let dssim = mean(sum(slot::DSSIM), 3.0 * f64::from(recorded.ssim_pixels));
    let silhouette = mean(sum(slot::SILHOUETTE), f64::from(recorded.ssim_pixels));
    let total = recorded.l1_weight * l1
        + (1.0 - recorded.l1_weight) * dssim
        + recorded.depth_weight * depth_l1
        + recorded.silhouette_weight * silhouette;
    LossValues {
        terms: LossTerms { total, l1, dssim, depth_l1, silhouette },
        v_exposure: ExposureGradient {
            v_scale: std::array::from_fn(|c| sum(slot::V_SCALE + c)),
            v_offset: std::array::from_fn(|c| sum(slot::V_OFFSET + c)),
        },
    }
}

/// `width·height`, refused when zero or beyond [`MAX_PIXELS`].
fn checked_pixels(width: u32, height: u32) -> Result<u32> {
    let n = u64::from(width) * u64::from(height);
    if n == 0 || n > u64::from(MAX_PIXELS) {
        return Err(LossError::ImageSize { width, height });
    }
    Ok(n as u32)
}

fn loss_uniforms(
    width: u32,
    height: u32,
    ssim_pixels: u32,
    config: &LossConfig,
    exposure: &Exposure,
) -> Result<LossUniforms> {
    let settings = [
        ("l1_weight", config.l1_weight),
        ("depth_weight", config.depth_weight),
        ("silhouette_weight", config.silhouette_weight),
        ("min_rendered_alpha", config.min_rendered_alpha.unwrap_or(0.0)),
    ];
    let exposure_values = exposure
        .scale
        .iter()
        .map(|&v| ("exposure scale", v))
        .chain(exposure.offset.iter().map(|&v| ("exposure offset", v)));
    for (field, value) in settings.into_iter().chain(exposure_values.map(|(f, v)| (f, f64::from(v)))) {
        if !value.is_finite() {
            return Err(LossError::NonFiniteSetting { field, value });
        }
    }
    let vec4 = |v: [f32; 3]| [v[0], v[1], v[2], 0.0];
    Ok(LossUniforms {
        exposure_scale: vec4(exposure.scale),
        exposure_offset: vec4(exposure.offset),
        width,
        height,
        use_min_alpha: u32::from(config.min_rendered_alpha.is_some()),
        min_alpha: config.min_rendered_alpha.map_or(0.0, f32_at_or_below),
        l1_weight: config.l1_weight as f32,
        dssim_weight: (1.0 - config.l1_weight) as f32,
        depth_weight: config.depth_weight as f32,
        ssim_pixels,
        silhouette_weight: config.silhouette_weight as f32,
        render_first: 0,
        gradient_first: 0,
        _pad: 0,
    })
}

/// The largest f32 ≤ `v`: for every f32 alpha, `alpha > f32_at_or_below(v)`
/// decides exactly as the reference's f64 `alpha > v`.
fn f32_at_or_below(v: f64) -> f32 {
    let rounded = v as f32;
    if f64::from(rounded) > v {
        rounded.next_down()
    } else {
        rounded
    }
}

/// The normalised 11-tap Gaussian (σ = 1.5) of the SSIM window, in f64 as
/// the reference computes it.
fn ssim_window() -> [f64; 2 * SSIM_WINDOW_RADIUS + 1] {
    let taps: [f64; 2 * SSIM_WINDOW_RADIUS + 1] = std::array::from_fn(|i| {
        let d = i as f64 - SSIM_WINDOW_RADIUS as f64;
        (-d * d / (2.0 * SSIM_WINDOW_SIGMA * SSIM_WINDOW_SIGMA)).exp()
    });
    let total: f64 = taps.iter().sum();
    taps.map(|w| w / total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_and_sizes_match_the_shaders() {
        assert!(shaders::loss_blur().source.contains(&format!("const RUN: u32 = {BLUR_RUN}u;")));
        let common = shaders::loss_pointwise().source;
        for (name, value) in [
            ("SUM_L1", slot::L1),
            ("SUM_L1_PIXELS", slot::L1_PIXELS),
            ("SUM_DEPTH", slot::DEPTH),
            ("SUM_DEPTH_PIXELS", slot::DEPTH_PIXELS),
            ("SUM_DSSIM", slot::DSSIM),
            ("SUM_SILHOUETTE", slot::SILHOUETTE),
            ("SUM_V_SCALE", slot::V_SCALE),
            ("SUM_V_OFFSET", slot::V_OFFSET),
        ] {
            assert!(common.contains(&format!("const {name}: u32 = {value}u;")), "{name}");
        }
        for (name, value) in
            [("MASK_OUTSIDE", MASK_OUTSIDE), ("MASK_INSIDE", MASK_INSIDE), ("MASK_UNKNOWN", MASK_UNKNOWN), ("MASK_HIDDEN", MASK_HIDDEN)]
        {
            assert!(common.contains(&format!("const {name}: u32 = {value}u;")), "{name}");
        }
        assert!(shaders::loss_reduce().source.contains(&format!("const REDUCE_BLOCK: u32 = {REDUCE_BLOCK}u;")));
        let sharpness = format!("const SILHOUETTE_SHARPNESS: f32 = {:.1};", splat::loss::SILHOUETTE_SHARPNESS);
        assert!(common.contains(&sharpness), "{sharpness}");
        assert_eq!(std::mem::size_of::<LossUniforms>(), 80);
        assert_eq!(std::mem::size_of::<ObservedPixel>(), 24);
        assert_eq!(std::mem::size_of::<PixelGradient>(), 32, "loss_gradient.wgsl writes 8 floats per pixel");
    }

    #[test]
    fn alpha_threshold_rounds_down_to_f32() {
        for v in [0.99, 0.5, 0.1, 1.0 / 3.0, 0.0] {
            let t = f32_at_or_below(v);
            assert!(f64::from(t) <= v && f64::from(t.next_up()) > v, "{v}");
        }
    }

    #[test]
    fn window_is_normalised_and_symmetric() {
        let w = ssim_window();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!((0..w.len()).all(|i| w[i] == w[w.len() - 1 - i]));
    }
}
