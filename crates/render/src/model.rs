//! A Gaussian model's parameters on the GPU, validated once at upload.

use splat::model::sh_coeffs_for_degree;
use splat::GaussianModel;

use crate::buffers::{read_back, storage_from, Span};
use crate::context::GpuContext;
use crate::error::{RenderError, Result};

/// The parameter arrays of a [`GaussianModel`] as flat f32 storage buffers,
/// in the model's own layout (means xyz, log-scales xyz, quaternions wxyz,
/// opacity logits, SH coefficient-major RGB). Re-upload with [`GpuModel::update`].
pub struct GpuModel {
    pub(crate) means: wgpu::Buffer,
    pub(crate) log_scales: wgpu::Buffer,
    pub(crate) rotations: wgpu::Buffer,
    pub(crate) opacity_logits: wgpu::Buffer,
    pub(crate) sh: wgpu::Buffer,
    len: u32,
    sh_degree: u32,
    /// Axis-aligned box of the means (the default NOCS box); `None` when empty.
    bounds: Option<([f32; 3], [f32; 3])>,
}

impl GpuModel {
    /// Checks the model ([`GaussianModel::validate`]: shapes, SH degree,
    /// finiteness, zero quaternions) and the binding sizes, then uploads.
    pub fn upload(ctx: &GpuContext, model: &GaussianModel) -> Result<Self> {
        let len = validate(ctx, model)?;
        Ok(Self {
            means: storage_from(ctx, "means", &model.means),
            log_scales: storage_from(ctx, "log_scales", &model.log_scales),
            rotations: storage_from(ctx, "rotations", &model.rotations),
            opacity_logits: storage_from(ctx, "opacity_logits", &model.opacity_logits),
            sh: storage_from(ctx, "sh", &model.sh),
            len,
            sh_degree: model.sh_degree,
            bounds: model.bounding_box(),
        })
    }

    /// The parameters the buffers hold now (after optimiser steps on the GPU).
    pub fn read(&self, ctx: &GpuContext) -> Result<GaussianModel> {
        let n = u64::from(self.len);
        let k = sh_coeffs_for_degree(self.sh_degree) as u64;
        let counts = [3 * n, 3 * n, 4 * n, n, 3 * k * n];
        let spans: Vec<Span> =
            self.buffers().iter().zip(counts).map(|(&buffer, count)| Span { buffer, first: 0, count }).collect();
        let values: Vec<f32> = read_back(ctx, &spans)?;
        let mut rest = values.as_slice();
        let mut take = |count: u64| {
            let (head, tail) = rest.split_at(count as usize);
            rest = tail;
            head
        };
        let rows3 = |values: &[f32]| -> Vec<[f32; 3]> { bytemuck::cast_slice(values).to_vec() };
        let (means, log_scales) = (rows3(take(counts[0])), rows3(take(counts[1])));
        let rotations = bytemuck::cast_slice(take(counts[2])).to_vec();
        let opacity_logits = take(counts[3]).to_vec();
        let sh = rows3(take(counts[4]));
        Ok(GaussianModel::new(means, log_scales, rotations, opacity_logits, self.sh_degree, sh)?)
    }

    /// Replaces the parameters, writing into the existing buffers when the
    /// model has the same number of Gaussians and SH degree (the optimiser's
    /// case), reallocating otherwise.
    pub fn update(&mut self, ctx: &GpuContext, model: &GaussianModel) -> Result<()> {
        if model.len() != self.len as usize || model.sh_degree != self.sh_degree || model.is_empty() {
            *self = Self::upload(ctx, model)?;
            return Ok(());
        }
        validate(ctx, model)?;
        let write = |buffer: &wgpu::Buffer, bytes: &[u8]| ctx.queue.write_buffer(buffer, 0, bytes);
        write(&self.means, bytemuck::cast_slice(&model.means));
        write(&self.log_scales, bytemuck::cast_slice(&model.log_scales));
        write(&self.rotations, bytemuck::cast_slice(&model.rotations));
        write(&self.opacity_logits, bytemuck::cast_slice(&model.opacity_logits));
        write(&self.sh, bytemuck::cast_slice(&model.sh));
        self.bounds = model.bounding_box();
        Ok(())
    }

    pub fn len(&self) -> u32 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn sh_degree(&self) -> u32 {
        self.sh_degree
    }

    /// (min, max) of the means, the NOCS box when the settings give none;
    /// `None` for an empty model.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        self.bounds
    }

    /// The parameter buffers (means, log_scales, rotations, opacity_logits, sh),
    /// for passes that read or write the model in place.
    pub fn buffers(&self) -> [&wgpu::Buffer; 5] {
        [&self.means, &self.log_scales, &self.rotations, &self.opacity_logits, &self.sh]
    }
}

fn validate(ctx: &GpuContext, model: &GaussianModel) -> Result<u32> {
    model.validate()?;
    let n = model.len();
    // Indices are u32 on the GPU, and u32::MAX marks nothing.
    let len = u32::try_from(n).ok().filter(|&n| n < u32::MAX).ok_or(RenderError::TooManyGaussians(n))?;
    let k = sh_coeffs_for_degree(model.sh_degree);
    let f32s = |count: usize| (count * 4) as u64;
    ctx.check_binding_size("sh", f32s(3 * k * n))?;
    // The per-Gaussian projection record is the largest per-Gaussian buffer.
    ctx.check_binding_size("projected", (n * std::mem::size_of::<crate::forward::Projected>()) as u64)?;
    Ok(len)
}
