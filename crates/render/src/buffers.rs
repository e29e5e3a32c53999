//! Grow-only GPU buffers and read-back, shared by models and frames.

use wgpu::util::DeviceExt;

use crate::context::GpuContext;
use crate::error::{RenderError, Result};

/// Buffers are never bound empty: wgpu refuses zero-size bindings and ones
/// shorter than one array element (72 bytes for `Projected`).
const MIN_BYTES: u64 = 256;

/// A storage buffer that is reallocated only when a frame needs more room,
/// so that repeated renders of the same size allocate nothing.
pub(crate) struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
}

impl GrowBuffer {
    pub(crate) fn new(ctx: &GpuContext, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Self { label, usage, buffer: create(ctx, label, usage, MIN_BYTES) }
    }

    /// Makes room for `bytes`, keeping the buffer when it is already large enough.
    pub(crate) fn ensure(&mut self, ctx: &GpuContext, bytes: u64) -> Result<()> {
        ctx.check_binding_size(self.label, bytes)?;
        if bytes > self.buffer.size() {
            self.buffer = create(ctx, self.label, self.usage, bytes);
        }
        Ok(())
    }

    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }
}

fn create(ctx: &GpuContext, label: &'static str, usage: wgpu::BufferUsages, bytes: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(MIN_BYTES).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
        usage,
        mapped_at_creation: false,
    })
}

/// A storage buffer initialised from `data` (at least `MIN_BYTES` long).
pub(crate) fn storage_from<T: bytemuck::Pod>(ctx: &GpuContext, label: &'static str, data: &[T]) -> wgpu::Buffer {
    let mut bytes = bytemuck::cast_slice::<T, u8>(data).to_vec();
    bytes.resize(bytes.len().max(MIN_BYTES as usize).next_multiple_of(4), 0);
    ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: &bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
    })
}

/// One piece of a buffer to read back: `count` elements of `T` from element `first`.
pub struct Span<'a> {
    pub buffer: &'a wgpu::Buffer,
    pub first: u64,
    pub count: u64,
}

/// Copies `spans` to the host in one submission and returns them concatenated
/// (blocking until the GPU has finished all work submitted before).
pub fn read_back<T: bytemuck::Pod>(ctx: &GpuContext, spans: &[Span<'_>]) -> Result<Vec<T>> {
    let elem = std::mem::size_of::<T>() as u64;
    let bytes: u64 = spans.iter().map(|s| s.count * elem).sum();
    if bytes == 0 {
        return Ok(Vec::new());
    }
    let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("read back"),
        size: bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    ctx.scoped("read back", || {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let mut at = 0;
        for span in spans {
            encoder.copy_buffer_to_buffer(span.buffer, span.first * elem, &staging, at, span.count * elem);
            at += span.count * elem;
        }
        ctx.queue.submit([encoder.finish()]);
        Ok(())
    })?;
    let (sender, receiver) = std::sync::mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, .., move |result| {
        // The receiver waits below, so the send cannot fail.
        let _ = sender.send(result);
    });
    ctx.wait()?;
    receiver.recv().map_err(|_| RenderError::DeviceLost("buffer mapping callback never ran".into()))??;
    let values = {
        let view = staging
            .get_mapped_range(..)
            .map_err(|e| RenderError::Gpu { stage: "read back", message: e.to_string() })?;
        bytemuck::pod_collect_to_vec::<u8, T>(&view[..bytes as usize])
    };
    staging.unmap();
    Ok(values)
}
