//! The silhouette term: `weight · mean |alpha − mask|` over a view's pixels,
//! added on the GPU to the image gradients the render loss wrote
//! (`shaders/recon_alpha_mask.wgsl`). The render loss leaves ∂L/∂alpha at 0;
//! without this term nothing stops Gaussians in front of the black background.

use render::GpuContext;
use wgpu::util::DeviceExt;

const WORKGROUP: u32 = 256;

/// `Params` in recon_alpha_mask.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    pixels: u32,
    scale: f32,
    _pad: [u32; 2],
}

/// A view's mask on the GPU as the kernel's target alpha (1 on, 0 off).
pub(crate) struct AlphaTarget {
    buffer: wgpu::Buffer,
    pixels: u32,
}

impl AlphaTarget {
    pub(crate) fn upload(ctx: &GpuContext, mask: &[bool]) -> Self {
        let target: Vec<f32> = mask.iter().map(|&m| f32::from(u8::from(m))).collect();
        let buffer = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("recon alpha target"),
            contents: bytemuck::cast_slice(&target),
            usage: wgpu::BufferUsages::STORAGE,
        });
        Self { buffer, pixels: mask.len() as u32 }
    }
}

/// The compiled kernel.
pub(crate) struct AlphaMask {
    pipeline: wgpu::ComputePipeline,
}

impl AlphaMask {
    pub(crate) fn new(ctx: &GpuContext) -> Self {
        let pipeline = crate::shaders::pipeline(ctx, crate::shaders::ALPHA_MASK);
        Self { pipeline }
    }

    /// Records the term for one view: `rendered` is the frame's pixel buffer,
    /// `v_images` the loss's image-gradient buffer (both of `target`'s size).
    pub(crate) fn record(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        rendered: &wgpu::Buffer,
        v_images: &wgpu::Buffer,
        target: &AlphaTarget,
        weight: f32,
    ) {
        let params = Params { pixels: target.pixels, scale: weight / target.pixels as f32, _pad: [0; 2] };
        let params = render::params_buffer(&ctx.device, "recon alpha params", &params);
        let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("recon alpha mask"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: rendered.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: target.buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: v_images.as_entire_binding() },
            ],
        });
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("recon alpha mask"), timestamp_writes: None });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(target.pixels.div_ceil(WORKGROUP), 1, 1);
    }
}
