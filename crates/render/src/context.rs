//! The wgpu device: adapter choice, limits, optional features, and the error
//! plumbing that turns wgpu's validation errors and device loss into
//! [`RenderError`]s instead of panics.

use std::sync::{Arc, Mutex};

use crate::error::{RenderError, Result};

/// Storage buffers one kernel binds at most (the 3D backward projection:
/// its two parameter blocks, three model arrays, the camera-space
/// gradients, three gradient outputs, the pose partials and the batch's
/// per-view poses; parameters are storage, see `scan::params_buffer`). Native
/// Vulkan, Metal and DX12 (binding tier 2+) adapters offer 16 or more.
const STORAGE_BUFFERS_PER_STAGE: u32 = 11;

/// Optional adapter features, recorded so that later passes pick a path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GpuFeatures {
    /// `atomicAdd` on f32 in storage buffers (the backward pass's fast path).
    pub float32_atomics: bool,
    /// Subgroup operations (the backward pass's fast path); never required.
    pub subgroups: bool,
}

/// One device and its queue, shared by every renderer and model built on it.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    features: GpuFeatures,
    lost: Arc<Mutex<Option<String>>>,
}

impl GpuContext {
    /// Picks an adapter the way `WGPU_BACKEND` / `WGPU_ADAPTER_NAME` say
    /// (any adapter otherwise, lavapipe included) and opens a device with the
    /// adapter's largest storage binding and, where present, float atomics
    /// and subgroups.
    pub fn new() -> Result<Self> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance),
            ..Default::default()
        }))?;
        let info = adapter.get_info();
        let available = adapter.limits();
        if available.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS_PER_STAGE {
            return Err(RenderError::MissingLimit {
                adapter: info.name.clone(),
                limit: "max_storage_buffers_per_shader_stage",
                available: available.max_storage_buffers_per_shader_stage.into(),
                required: STORAGE_BUFFERS_PER_STAGE.into(),
            });
        }
        let required_limits = wgpu::Limits {
            max_storage_buffer_binding_size: available.max_storage_buffer_binding_size,
            max_buffer_size: available.max_buffer_size,
            max_storage_buffers_per_shader_stage: STORAGE_BUFFERS_PER_STAGE,
            max_compute_workgroup_storage_size: available.max_compute_workgroup_storage_size,
            ..wgpu::Limits::default()
        };
        let mut optional = wgpu::Features::SHADER_FLOAT32_ATOMIC | wgpu::Features::SUBGROUP;
        if crate::profile::wanted() {
            optional |= wgpu::Features::TIMESTAMP_QUERY;
        }
        let required_features = adapter.features() & optional;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("render"),
            required_features,
            required_limits,
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|source| RenderError::RequestDevice { adapter: info.name.clone(), source })?;

        crate::profile::start(&device, &queue);
        let lost = Arc::new(Mutex::new(None));
        let lost_in_callback = Arc::clone(&lost);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut slot) = lost_in_callback.lock() {
                *slot = Some(format!("{reason:?}: {message}"));
            }
        });
        // Errors outside our error scopes would otherwise panic inside wgpu.
        let lost_in_handler = Arc::clone(&lost);
        device.on_uncaptured_error(Arc::new(move |error: wgpu::Error| {
            if let Ok(mut slot) = lost_in_handler.lock() {
                slot.get_or_insert_with(|| format!("uncaptured: {error}"));
            }
        }));

        let features = GpuFeatures {
            float32_atomics: required_features.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC),
            subgroups: required_features.contains(wgpu::Features::SUBGROUP),
        };
        Ok(Self { device, queue, info, features, lost })
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// "name (backend, driver driver_info)", for logs and reports.
    pub fn describe(&self) -> String {
        let i = &self.info;
        format!("{} ({:?}, {} {})", i.name, i.backend, i.driver, i.driver_info)
    }

    pub fn features(&self) -> GpuFeatures {
        self.features
    }

    /// The largest buffer one storage binding may cover, in bytes.
    pub fn max_storage_binding(&self) -> u64 {
        self.device.limits().max_storage_buffer_binding_size
    }

    /// Refuses buffers that one storage binding cannot cover.
    pub(crate) fn check_binding_size(&self, buffer: &'static str, bytes: u64) -> Result<()> {
        let limit = self.max_storage_binding();
        if bytes > limit {
            return Err(RenderError::BufferTooLarge { buffer, bytes, limit, adapter: self.info.name.clone() });
        }
        Ok(())
    }

    pub(crate) fn check_alive(&self) -> Result<()> {
        match self.lost.lock() {
            Ok(slot) => match slot.as_ref() {
                Some(message) => Err(RenderError::DeviceLost(message.clone())),
                None => Ok(()),
            },
            Err(_) => Err(RenderError::DeviceLost("device-lost flag poisoned".into())),
        }
    }

    /// Runs `work` (which records and submits GPU commands) inside validation
    /// and out-of-memory error scopes, so that a wgpu error becomes
    /// `RenderError::Gpu` naming `stage`.
    pub(crate) fn scoped<T>(&self, stage: &'static str, work: impl FnOnce() -> Result<T>) -> Result<T> {
        self.check_alive()?;
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let result = work();
        let validation = pollster::block_on(validation.pop());
        let oom = pollster::block_on(oom.pop());
        if let Some(error) = validation.or(oom) {
            return Err(RenderError::Gpu { stage, message: error.to_string() });
        }
        self.check_alive()?;
        result
    }

    /// Blocks until all submitted work is done (the renderer's reads do
    /// this themselves; a caller that shares the device until `exit`
    /// leaves it idle with this).
    pub fn wait(&self) -> Result<()> {
        self.device.poll(wgpu::PollType::wait_indefinitely())?;
        self.check_alive()
    }
}
