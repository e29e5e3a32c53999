//! A render made at the frame's resolution, binned into a coarser crop on
//! the GPU as the crop bins the observed frame (`splat::binning`, the CPU
//! mirror the tests compare), and the transposed binning of the loss's
//! image gradients back to the render's pixels for the backward pass.
//!
//! ```text
//! renderer.render_into(&ctx, &mut frame, &model, &cam_from_obj, &fine_camera, &settings)?;
//! let coarse = binning.bin(&ctx, &frame, layout)?;          // RenderedPixels at the crop's size
//! loss.evaluate(&ctx, coarse, &observed, &config, &exposure)?;
//! let v_fine = binning.spread(&ctx, loss.image_gradients()?)?;
//! backward.run_into(&ctx, &mut grads, &model, &frame, v_fine, &options)?;
//! ```

use splat::binning::Binning;
use splat::RenderOutput;

use crate::backward::{BackwardError, GpuImageGradients, PixelGradient};
use crate::buffers::GrowBuffer;
use crate::context::GpuContext;
use crate::error::{RenderError, Result};
use crate::forward::{read_pixels, GpuFrame, Pixel};
use crate::loss::{LossError, RenderedPixels};
use crate::scan::{bind_group, compute_pipeline, params_buffer, DispatchGrid};
use crate::shaders;

/// Threads per workgroup of both kernels.
const THREADS: u32 = 256;

/// `Binning` in `shaders/bin_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct BinningUniforms {
    fine: [u32; 2],
    coarse: [u32; 2],
}

/// What binning refuses.
#[derive(Debug, thiserror::Error)]
pub enum BinningError {
    #[error("the frame is {frame_width}x{frame_height}, the binning's fine grid {fine_width}x{fine_height}")]
    FrameSize { frame_width: u32, frame_height: u32, fine_width: u32, fine_height: u32 },
    #[error("the gradients are {width}x{height}, the binning's coarse grid {coarse_width}x{coarse_height}")]
    GradientSize { width: u32, height: u32, coarse_width: u32, coarse_height: u32 },
    #[error("nothing binned yet")]
    NotBinned,
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Backward(#[from] BackwardError),
    #[error(transparent)]
    Loss(#[from] LossError),
}

/// The two kernels and their outputs, reused while the sizes stay.
pub struct GpuBinning {
    bin_pixels: wgpu::ComputePipeline,
    bin_gradients: wgpu::ComputePipeline,
    grid: DispatchGrid,
    coarse: GrowBuffer,
    fine_gradients: Option<GpuImageGradients>,
    binned: Option<Binning>,
}

impl GpuBinning {
    pub fn new(ctx: &GpuContext) -> Self {
        use wgpu::BufferUsages as U;
        let device = &ctx.device;
        let kernel = shaders::bin_pixels();
        let bin_pixels = compute_pipeline(device, kernel.name, &kernel.source);
        let kernel = shaders::bin_gradients();
        let bin_gradients = compute_pipeline(device, kernel.name, &kernel.source);
        Self {
            bin_pixels,
            bin_gradients,
            grid: DispatchGrid::new(device),
            coarse: GrowBuffer::new(ctx, "binned pixels", U::STORAGE | U::COPY_DST | U::COPY_SRC),
            fine_gradients: None,
            binned: None,
        }
    }

    /// Bins the frame's last render (at `binning.fine()`) into the coarse
    /// grid; the result stays here for the loss.
    pub fn bin(&mut self, ctx: &GpuContext, frame: &GpuFrame, binning: Binning) -> Result<RenderedPixels<'_>, BinningError> {
        self.binned = None;
        let camera = frame.camera().ok_or(BinningError::Loss(LossError::NoRender))?;
        let [fine_width, fine_height] = binning.fine();
        if [camera.width, camera.height] != binning.fine() {
            return Err(BinningError::FrameSize { frame_width: camera.width, frame_height: camera.height, fine_width, fine_height });
        }
        let [cw, ch] = binning.coarse();
        let coarse_pixels = cw * ch;
        self.coarse.ensure(ctx, u64::from(coarse_pixels) * std::mem::size_of::<Pixel>() as u64)?;
        self.record(ctx, &self.bin_pixels, binning, frame.pixels(), self.coarse.buffer(), coarse_pixels, "bin pixels")?;
        self.binned = Some(binning);
        Ok(self.pixels()?)
    }

    /// The last binned render, for the loss.
    pub fn pixels(&self) -> Result<RenderedPixels<'_>, BinningError> {
        let [w, h] = self.binned.ok_or(BinningError::NotBinned)?.coarse();
        Ok(RenderedPixels::new(self.coarse.buffer(), w, h)?)
    }

    /// Copies the last binned render to the host.
    pub fn read(&self, ctx: &GpuContext) -> Result<RenderOutput, BinningError> {
        let [w, h] = self.binned.ok_or(BinningError::NotBinned)?.coarse();
        Ok(read_pixels(ctx, self.coarse.buffer(), w, h)?)
    }

    /// ∂L/∂ the fine render's pixels from `v_coarse`, ∂L/∂ the binned ones
    /// (the transpose of the last [`Self::bin`]).
    pub fn spread(&mut self, ctx: &GpuContext, v_coarse: &GpuImageGradients) -> Result<&GpuImageGradients, BinningError> {
        let binning = self.binned.ok_or(BinningError::NotBinned)?;
        let [coarse_width, coarse_height] = binning.coarse();
        if [v_coarse.width(), v_coarse.height()] != binning.coarse() {
            let (width, height) = (v_coarse.width(), v_coarse.height());
            return Err(BinningError::GradientSize { width, height, coarse_width, coarse_height });
        }
        let [fw, fh] = binning.fine();
        let fine = match self.fine_gradients.take() {
            Some(g) if g.width() == fw && g.height() == fh => g,
            _ => GpuImageGradients::zeros(ctx, fw, fh)?,
        };
        self.record(ctx, &self.bin_gradients, binning, v_coarse.buffer(), fine.buffer(), fw * fh, "bin gradients")?;
        Ok(self.fine_gradients.insert(fine))
    }

    /// Submits one dispatch of `pipeline` from `input` into `output`, one
    /// thread per `outputs` element.
    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        ctx: &GpuContext,
        pipeline: &wgpu::ComputePipeline,
        binning: Binning,
        input: &wgpu::Buffer,
        output: &wgpu::Buffer,
        outputs: u32,
        label: &'static str,
    ) -> Result<()> {
        ctx.scoped(label, || {
            let device = &ctx.device;
            let uniforms = BinningUniforms { fine: binning.fine(), coarse: binning.coarse() };
            let params = params_buffer(device, label, &uniforms);
            let group = bind_group(device, pipeline, [params.as_entire_binding(), input.as_entire_binding(), output.as_entire_binding()]);
            let mut encoder = device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some(label),
                    timestamp_writes: crate::profile::pass(label),
                });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &group, &[]);
                self.grid.dispatch(&mut pass, outputs.div_ceil(THREADS));
            }
            ctx.queue.submit([encoder.finish()]);
            Ok(())
        })
    }
}

const _: () = assert!(std::mem::size_of::<PixelGradient>() == 32, "bin_gradients.wgsl strides 8 f32");
