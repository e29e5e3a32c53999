//! What the renderer refuses, and why.

/// Errors of device creation, uploads and renders. None of them leaves the
/// device unusable, except [`RenderError::DeviceLost`].
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no GPU adapter found (set WGPU_BACKEND=vulkan and install mesa-vulkan-drivers for lavapipe): {0}")]
    NoAdapter(#[from] wgpu::RequestAdapterError),
    #[error("adapter `{adapter}` offers {limit} = {available}, the renderer needs at least {required}")]
    MissingLimit { adapter: String, limit: &'static str, available: u64, required: u64 },
    #[error("could not create a device on adapter `{adapter}`: {source}")]
    RequestDevice { adapter: String, source: wgpu::RequestDeviceError },
    #[error("the GPU device was lost: {0}")]
    DeviceLost(String),
    #[error("GPU buffer `{buffer}` would need {bytes} bytes, more than one storage binding allows on `{adapter}` ({limit} bytes)")]
    BufferTooLarge { buffer: &'static str, bytes: u64, limit: u64, adapter: String },
    #[error("invalid model: {0}")]
    InvalidModel(#[from] splat::SplatError),
    #[error("model has {0} Gaussians, more than the renderer indexes (2^32 − 1)")]
    TooManyGaussians(usize),
    #[error("pose cam_from_obj has a non-finite entry")]
    NonFinitePose,
    #[error("camera has zero size ({width}x{height})")]
    EmptyCamera { width: u32, height: u32 },
    #[error("camera intrinsics unusable: {0}")]
    InvalidIntrinsics(String),
    #[error("adapter `{0}` has no subgroup operations")]
    NoSubgroups(String),
    #[error("render settings: {0}")]
    InvalidSettings(String),
    #[error("GPU error in {stage}: {message}")]
    Gpu { stage: &'static str, message: String },
    #[error("GPU sort: {0}")]
    Sort(#[from] crate::sort::SortError),
    #[error("GPU scan: {0}")]
    Scan(#[from] crate::scan::ScanError),
    #[error("reading a GPU buffer back failed: {0}")]
    Map(#[from] wgpu::BufferAsyncError),
    #[error("waiting for the GPU failed: {0}")]
    Poll(#[from] wgpu::PollError),
}

pub type Result<T, E = RenderError> = std::result::Result<T, E>;
