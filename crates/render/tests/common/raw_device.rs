//! A bare wgpu device and `u32` buffers for the tests of the sort and scan
//! primitives, which take a `wgpu::Device` rather than a `GpuContext`.

use wgpu::util::DeviceExt;

pub struct RawGpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
}

/// A device with the adapter's storage-buffer limits. `max_workgroups_per_dimension`
/// lowers the dispatch limit so that small inputs take the 2D-grid path.
pub fn raw_gpu(label: &str, max_workgroups_per_dimension: Option<u32>) -> RawGpu {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
            .expect("no GPU adapter (on lavapipe set WGPU_BACKEND=vulkan)");
    let supported = adapter.limits();
    let defaults = wgpu::Limits::default();
    let required_limits = wgpu::Limits {
        max_storage_buffer_binding_size: supported.max_storage_buffer_binding_size,
        max_buffer_size: supported.max_buffer_size,
        max_compute_workgroups_per_dimension: max_workgroups_per_dimension
            .unwrap_or(defaults.max_compute_workgroups_per_dimension),
        ..defaults
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some(label),
        required_limits,
        ..Default::default()
    }))
    .expect("request_device");
    RawGpu { device, queue }
}

impl RawGpu {
    /// A storage buffer holding `data`, readable back with [`RawGpu::read`].
    pub fn buffer(&self, data: &[u32]) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytemuck::cast_slice(data),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST
                | wgpu::BufferUsages::COPY_SRC,
        })
    }

    pub fn read(&self, buffer: &wgpu::Buffer) -> Vec<u32> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: buffer.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, buffer.size());
        self.queue.submit([encoder.finish()]);
        staging.map_async(wgpu::MapMode::Read, .., |result| result.expect("map"));
        self.device.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
        let view = staging.get_mapped_range(..).expect("mapped range");
        bytemuck::cast_slice(&view).to_vec()
    }
}
