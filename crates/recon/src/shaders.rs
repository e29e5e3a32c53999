//! The WGSL kernels of this crate, compiled from `shaders/` at the workspace root.

use render::GpuContext;

/// A kernel: its name and WGSL source.
pub(crate) type Kernel = (&'static str, &'static str);

pub(crate) const ALPHA_MASK: Kernel =
    ("recon_alpha_mask", include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/recon_alpha_mask.wgsl")));
pub(crate) const ADAM: Kernel = ("recon_adam", include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/recon_adam.wgsl")));

/// The WGSL source of every kernel of this crate, for validation tests:
/// (name, source).
pub fn kernels() -> Vec<(&'static str, &'static str)> {
    vec![ALPHA_MASK, ADAM]
}

/// The compute pipeline of `kernel` (entry point `main`, layout from the shader).
pub(crate) fn pipeline(ctx: &GpuContext, (name, source): Kernel) -> wgpu::ComputePipeline {
    let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(name),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    })
}
