//! The Adam step on the GPU (`shaders/recon_adam.wgsl`): the moments live
//! next to the model's parameter buffers and the backward's gradient
//! buffers, so an iteration reads nothing back for the optimiser. The host
//! [`AdamState`] is the mirror it is tested against, and the form the
//! moments take while densification gathers rows.

use render::{GpuContext, Span};
use wgpu::util::DeviceExt;

use crate::adam::{AdamConfig, AdamState, RowRates};
use crate::error::Result;

const WORKGROUP: u32 = 256;

/// `Step` in recon_adam.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct StepUniforms {
    rows: u32,
    width: u32,
    lead_len: u32,
    grid_width: u32,
    lead_lr: f32,
    rest_lr: f32,
    beta1: f32,
    beta2: f32,
    epsilon: f32,
    correction1: f32,
    correction2: f32,
    isotropic_norm: f32,
}

/// The compiled kernel.
pub(crate) struct AdamKernel {
    pipeline: wgpu::ComputePipeline,
    max_workgroups: u32,
}

/// What one group's step works on besides its moments.
pub(crate) struct GroupStep<'a> {
    /// The group's parameters, `rows × width` f32, updated in place.
    pub params: &'a wgpu::Buffer,
    /// ∂L/∂params in the same layout.
    pub grads: &'a wgpu::Buffer,
    pub rates: RowRates,
    /// Weight of the isotropic-scale penalty, for the log-scales group
    /// (width 3); 0 for the others.
    pub isotropic_weight: f32,
}

impl AdamKernel {
    pub(crate) fn new(ctx: &GpuContext) -> Self {
        let pipeline = crate::shaders::pipeline(ctx, crate::shaders::ADAM);
        Self { pipeline, max_workgroups: ctx.device.limits().max_compute_workgroups_per_dimension }
    }

    /// Records one step of `moments`' group (its step count goes up by one).
    pub(crate) fn record(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        config: &AdamConfig,
        moments: &mut GpuMoments,
        step: &GroupStep<'_>,
    ) {
        let floats = u64::from(moments.rows) * u64::from(moments.width);
        debug_assert!(step.params.size() >= 4 * floats && step.grads.size() >= 4 * floats);
        debug_assert!(step.isotropic_weight == 0.0 || moments.width == 3);
        moments.steps += 1;
        let (correction1, correction2) = config.corrections(moments.steps);
        let workgroups = moments.rows.div_ceil(WORKGROUP);
        let grid_width = workgroups.clamp(1, self.max_workgroups);
        let uniforms = StepUniforms {
            rows: moments.rows,
            width: moments.width,
            lead_len: step.rates.lead_len as u32,
            grid_width,
            lead_lr: step.rates.lead,
            rest_lr: step.rates.rest,
            beta1: config.beta1,
            beta2: config.beta2,
            epsilon: config.epsilon,
            correction1,
            correction2,
            isotropic_norm: step.isotropic_weight / (3 * moments.rows) as f32,
        };
        let uniforms = render::params_buffer(&ctx.device, "recon adam step", &uniforms);
        let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("recon adam"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: step.grads.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: step.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: moments.m.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: moments.v.as_entire_binding() },
            ],
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("recon adam"), timestamp_writes: None });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(grid_width, workgroups.div_ceil(grid_width), 1);
    }
}

/// The first and second moments of one parameter group on the GPU,
/// `width` f32 per Gaussian each, and the group's step count.
pub(crate) struct GpuMoments {
    width: u32,
    rows: u32,
    steps: i32,
    m: wgpu::Buffer,
    v: wgpu::Buffer,
}

impl GpuMoments {
    pub(crate) fn upload(ctx: &GpuContext, state: &AdamState) -> Self {
        let (m, v) = state.moments();
        let buffer = |label, values: &[f32]| {
            // Never bound empty: one padding float for a group of no rows.
            let padded: Vec<f32> = if values.is_empty() { vec![0.0] } else { values.to_vec() };
            ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(&padded),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            })
        };
        Self {
            width: state.width() as u32,
            rows: (m.len() / state.width()) as u32,
            steps: state.steps(),
            m: buffer("adam m", m),
            v: buffer("adam v", v),
        }
    }

    /// Copies the moments to the host (blocking until submitted work is done).
    pub(crate) fn read(&self, ctx: &GpuContext) -> Result<AdamState> {
        let floats = self.rows as usize * self.width as usize;
        let count = floats as u64;
        let mut m: Vec<f32> = render::read_back(ctx, &[Span { buffer: &self.m, first: 0, count }, Span { buffer: &self.v, first: 0, count }])?;
        let v = m.split_off(floats);
        Ok(AdamState::from_parts(self.width as usize, m, v, self.steps))
    }

    /// Zeroes both moments (the step count goes on), as 3DGS does for the
    /// opacity group after an opacity reset.
    pub(crate) fn reset(&self, ctx: &GpuContext) {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&self.m, 0, None);
        encoder.clear_buffer(&self.v, 0, None);
        ctx.queue.submit([encoder.finish()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use wgpu::util::DeviceExt;

    fn context() -> GpuContext {
        GpuContext::new().expect("GPU (set WGPU_BACKEND=vulkan for lavapipe)")
    }

    fn storage(ctx: &GpuContext, values: &[f32]) -> wgpu::Buffer {
        ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("test values"),
            contents: bytemuck::cast_slice(values),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        })
    }

    /// ∂/∂log_scales of `weight · mean_i mean_a |s_ia − s̄_i|` (s = exp(log_scales)),
    /// added to `v_log_scales`: the host form of the kernel's penalty.
    fn add_isotropic_gradient(log_scales: &[f32], weight: f32, v_log_scales: &mut [f32]) {
        let norm = weight / log_scales.len() as f32;
        for (row, v_row) in log_scales.chunks_exact(3).zip(v_log_scales.chunks_exact_mut(3)) {
            let s = [row[0].exp(), row[1].exp(), row[2].exp()];
            let mean = (s[0] + s[1] + s[2]) / 3.0;
            let signs = s.map(|v| (v - mean).signum() * f32::from(u8::from(v != mean)));
            let mean_sign = (signs[0] + signs[1] + signs[2]) / 3.0;
            for a in 0..3 {
                v_row[a] += norm * (signs[a] - mean_sign) * s[a];
            }
        }
    }

    #[test]
    fn isotropic_gradient_pulls_scales_together() {
        let log_scales = [0.1f32.ln(), 0.2f32.ln(), 0.6f32.ln()];
        let mut v = [0.0; 3];
        add_isotropic_gradient(&log_scales, 3.0, &mut v);
        // mean 0.3: signs (−1, −1, +1), mean sign −1/3, weight/3 = 1:
        // (−2/3·0.1, −2/3·0.2, 4/3·0.6).
        let expected = [-0.2 / 3.0, -0.4 / 3.0, 0.8];
        assert!(v.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-5), "{v:?}");
    }

    /// `a` and `b` agree to `rel` of their size, or of `scale` where both are
    /// much smaller than the group's typical value (moments that cancel).
    fn assert_close(what: &str, a: &[f32], b: &[f32], rel: f32, scale: f32) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (j, (&x, &y)) in a.iter().zip(b).enumerate() {
            let tolerance = rel * x.abs().max(y.abs()).max(scale);
            assert!((x - y).abs() <= tolerance, "{what}[{j}]: GPU {x} vs host {y}");
        }
    }

    /// One group run for `steps` steps on the GPU and on the host from the
    /// same random parameters and per-step gradients.
    fn gpu_matches_host(width: usize, rows: usize, rates: RowRates, isotropic_weight: f32, seed: u64, rel: f32) {
        let ctx = context();
        let kernel = AdamKernel::new(&ctx);
        let config = AdamConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut host_params: Vec<f32> = (0..width * rows).map(|_| rng.random_range(-2.0..0.5)).collect();
        let start = host_params.clone();
        let params = storage(&ctx, &host_params);
        let mut host = AdamState::new(width, rows);
        let mut gpu = GpuMoments::upload(&ctx, &host);
        for _ in 0..6 {
            // Gradients over six orders of magnitude, a few exactly zero.
            let grads: Vec<f32> = (0..width * rows)
                .map(|_| if rng.random_bool(0.05) { 0.0 } else { rng.random_range(-1.0..1.0) * 10f32.powi(rng.random_range(-6..0)) })
                .collect();
            let grads_buffer = storage(&ctx, &grads);
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            let step = GroupStep { params: &params, grads: &grads_buffer, rates, isotropic_weight };
            kernel.record(&ctx, &mut encoder, &config, &mut gpu, &step);
            ctx.queue.submit([encoder.finish()]);

            let mut host_grads = grads.clone();
            if isotropic_weight > 0.0 {
                add_isotropic_gradient(&host_params, isotropic_weight, &mut host_grads);
            }
            host.step(&config, &mut host_params, &host_grads, rates);
        }
        let gpu_params: Vec<f32> =
            render::read_back(&ctx, &[Span { buffer: &params, first: 0, count: (width * rows) as u64 }]).expect("read params");
        let gpu_state = gpu.read(&ctx).expect("read moments");
        assert_eq!(gpu_state.steps(), host.steps());
        let (m, v) = gpu_state.moments();
        let (host_m, host_v) = host.moments();
        // The updates, not the parameters, carry the differences: an Adam
        // update is about lr, whatever the gradient's size.
        let moved = |params: &[f32]| -> Vec<f32> { params.iter().zip(&start).map(|(p, q)| p - q).collect() };
        assert_close("updates", &moved(&gpu_params), &moved(&host_params), rel, rates.lead.min(rates.rest));
        assert_close("m", m, host_m, rel, 1e-3);
        assert_close("v", v, host_v, rel, 1e-7);
        // The rates made a difference: the DC columns moved further than the rest.
        if rates.lead != rates.rest {
            let moved = |column_filter: &dyn Fn(usize) -> bool| -> f32 {
                let (sum, count) = gpu_params
                    .iter()
                    .zip(&start)
                    .enumerate()
                    .filter(|(j, _)| column_filter(j % width))
                    .fold((0.0, 0), |(s, c), (_, (p, q))| (s + (p - q).abs(), c + 1));
                sum / count as f32
            };
            let lead = moved(&|c| c < rates.lead_len);
            let rest = moved(&|c| c >= rates.lead_len);
            assert!(lead > 5.0 * rest, "lead columns moved {lead}, the rest {rest}");
        }
    }

    #[test]
    fn gpu_step_matches_the_host_mirror_with_per_column_rates() {
        // The SH group of degree 3 (16 coefficients × RGB), DC at 20× the rest.
        gpu_matches_host(48, 300, RowRates { lead: 2.5e-3, rest: 2.5e-3 / 20.0, lead_len: 3 }, 0.0, 1, 1e-6);
        // More rows than one workgroup, a single rate.
        gpu_matches_host(4, 1000, RowRates::uniform(1e-3), 0.0, 2, 1e-6);
    }

    #[test]
    fn gpu_step_matches_the_host_mirror_with_the_isotropic_penalty() {
        // The GPU's exp is not correctly rounded (Vulkan allows a few ULP);
        // the penalty carries that into g, and moments of gradients that
        // change sign cancel, so the update agrees to 1e-4 of lr, not 1e-6
        // (a wrong formula is off by the whole update).
        gpu_matches_host(3, 700, RowRates::uniform(5e-3), 10.0, 3, 1e-4);
    }

    #[test]
    fn reset_zeroes_the_moments_and_keeps_the_step_count() {
        let ctx = context();
        let kernel = AdamKernel::new(&ctx);
        let params = storage(&ctx, &[1.0, 2.0]);
        let grads = storage(&ctx, &[0.5, -0.5]);
        let mut moments = GpuMoments::upload(&ctx, &AdamState::new(1, 2));
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let step = GroupStep { params: &params, grads: &grads, rates: RowRates::uniform(0.1), isotropic_weight: 0.0 };
        kernel.record(&ctx, &mut encoder, &AdamConfig::default(), &mut moments, &step);
        ctx.queue.submit([encoder.finish()]);
        assert!(moments.read(&ctx).expect("read").moments().0.iter().all(|&m| m != 0.0));
        moments.reset(&ctx);
        let state = moments.read(&ctx).expect("read");
        assert_eq!(state.moments(), (&[0.0; 2][..], &[0.0; 2][..]));
        assert_eq!(state.steps(), 1);
    }
}
