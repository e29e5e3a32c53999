//! The reverse-mode pass: image gradients → dL/d(every Gaussian parameter)
//! and dL/d(pose twists), on the GPU, for a [`GpuFrame`] the forward pass left
//! behind. It differentiates exactly what `docs/renderer.md` specifies (its
//! "Backward pass" section); the CPU oracle is `splat::reference::backward`.
//!
//! ```text
//! rasterize backward (per tile, chunks of the lists, back to front)  → v_projected (13 per Gaussian)
//! project backward 2D (per Gaussian: colour, opacity, NOCS, mean2d, conic) → v_sh, v_opacity_logits, v_camera
//! project backward 3D (per Gaussian: J, Σ, quaternion; pose per workgroup) → v_means, v_log_scales, v_rotations, pose partials
//! reduce pose (one workgroup, fixed order)                              → twists (left, right)
//! ```
//!
//! The stage split keeps every kernel within 8 storage bindings, the limit
//! [`GpuContext`] asks for. The per-Gaussian gradient buffers have the layout
//! of [`GpuModel`]'s parameter buffers (flat f32, same order), so that an
//! optimiser can bind both side by side.

use lie::Vector6;
use splat::model::sh_coeffs_for_degree;
use splat::gradients::{Gradients, Gradients2d, ImageGradients, ModelGradients};

use crate::buffers::{read_back, GrowBuffer, Span};
use crate::context::{GpuContext, GpuFeatures};
use crate::error::RenderError;
use crate::forward::{GpuFrame, TileSize};
use crate::model::GpuModel;
use crate::scan::{bind_group, compute_pipeline, params_buffer, DispatchGrid};
use crate::shaders::{
    self, Kernel, SUBGROUP_BALLOT, SUBGROUP_BUILTINS, SUBGROUP_MAX, SUBGROUP_MIN, SUBGROUP_SHUFFLE, THREAD_BALLOT, THREAD_MAX, THREAD_MIN, THREAD_SHUFFLE,
};

/// List entries of each tile one backward rasterizer dispatch walks;
/// `BACKWARD_CHUNK_LEN` in `shaders/backward_rasterize.wgsl`.
pub const BACKWARD_CHUNK_LEN: u32 = 4096;
/// f32 per Gaussian in the rasterizer's output (`V_STRIDE`, backward_common.wgsl).
const V_STRIDE: usize = 13;
/// Components of `v_projected` (bit positions of `BackwardChunk::components`).
const V_OPACITY: u32 = 5;
const V_RGB: u32 = 6;
const V_NOCS: u32 = 10;
/// Gaussians per workgroup of the per-Gaussian kernels (and per pose partial).
const GAUSSIANS_PER_WORKGROUP: u32 = 256;
/// dL/dR (9) and dL/dt (3) per pose partial.
const POSE_PARTIAL_LEN: u64 = 12;
/// `CameraGradient` in backward_common.wgsl.
const CAMERA_GRADIENT_BYTES: u64 = 64;
/// Per-pixel walk state carried between rasterizer chunks (4 vec4).
const CARRY_BYTES: u64 = 64;

/// How the rasterizer adds per-Gaussian gradients from many workgroups.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FloatAtomics {
    /// `atomicAdd` on `atomic<f32>` (needs `SHADER_FLOAT32_ATOMIC`).
    Native,
    /// A compare-exchange loop on `atomic<u32>` holding the f32 bits; works
    /// everywhere, slower under contention.
    CompareExchange,
}

/// The lines of backward_rasterize.wgsl that differ between the variants:
/// the float atomics' two, and the subgroup operations'.
const NATIVE_ALIAS: &str = "alias GradientAtomic = atomic<f32>;";
const NATIVE_ADD: &str = "fn add_gradient(i: u32, v: f32) { atomicAdd(&v_projected[i], v); }";
const FALLBACK_ALIAS: &str = "alias GradientAtomic = atomic<u32>;";
const FALLBACK_ADD: &str = "fn add_gradient(i: u32, v: f32) {
    var old = atomicLoad(&v_projected[i]);
    loop {
        let swap = atomicCompareExchangeWeak(&v_projected[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if swap.exchanged {
            break;
        }
        old = swap.old_value;
    }
}";
const NOCS_GRADIENTS: &str = "const NOCS_GRADIENTS: bool = true;";
const NO_NOCS_GRADIENTS: &str = "const NOCS_GRADIENTS: bool = false;";
const SUBGROUP_SUM: &str =
    "fn group_sum(v: vec4<f32>) -> vec4<f32> { var s = v; for (var m = 1u; m < sum_lanes; m <<= 1u) { s += subgroupShuffleXor(s, m); } return s; }";
const SUBGROUP_LEADER: &str = "fn leads_group(thread: u32) -> bool { return subgroupBroadcastFirst(thread) == thread; }";
const SUBGROUP_ANY: &str = "fn group_any(v: bool) -> bool { return subgroupAny(v); }";
const THREAD_SUM: &str = "fn group_sum(v: vec4<f32>) -> vec4<f32> { return v; }";
const THREAD_LEADER: &str = "fn leads_group(thread: u32) -> bool { return true; }";
const THREAD_ANY: &str = "fn group_any(v: bool) -> bool { return v; }";

/// How the rasterizer's backward is compiled for a device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BackwardVariant {
    pub atomics: FloatAtomics,
    /// Each Gaussian's gradient is summed over a subgroup (shuffles,
    /// needs `SUBGROUP`) and added once per subgroup; without, every thread
    /// walks the list alone (each entry loaded by every thread) and adds its
    /// own sums: correct, but with 8–64 times the loads and atomic adds.
    pub subgroups: bool,
    /// The tiles of the frames it takes (their renderer's).
    pub tile_size: TileSize,
}

impl BackwardVariant {
    /// The fastest variant the device supports, for 16-pixel tiles ([`crate::Renderer::new`]'s).
    pub fn for_features(features: GpuFeatures) -> Self {
        let atomics = if features.float32_atomics { FloatAtomics::Native } else { FloatAtomics::CompareExchange };
        Self { atomics, subgroups: features.subgroups, tile_size: TileSize::Px16 }
    }

    /// The rasterizer kernel in this variant; without `nocs_gradients`,
    /// dL/dnocs is taken as zero and the NOCS blend skipped.
    fn rasterize_kernel(self, nocs_gradients: bool) -> Kernel {
        let mut source = shaders::backward_rasterize(self.tile_size).source;
        if !nocs_gradients {
            source = source.replace(NOCS_GRADIENTS, NO_NOCS_GRADIENTS);
        }
        if self.atomics == FloatAtomics::CompareExchange {
            source = source.replace(NATIVE_ALIAS, FALLBACK_ALIAS).replace(NATIVE_ADD, FALLBACK_ADD);
        }
        if !self.subgroups {
            source = source
                .replace(SUBGROUP_SUM, THREAD_SUM)
                .replace(SUBGROUP_LEADER, THREAD_LEADER)
                .replace(SUBGROUP_ANY, THREAD_ANY)
                .replace(SUBGROUP_MAX, THREAD_MAX)
                .replace(SUBGROUP_MIN, THREAD_MIN)
                .replace(SUBGROUP_BALLOT, THREAD_BALLOT)
                .replace(SUBGROUP_SHUFFLE, THREAD_SHUFFLE)
                .replace(SUBGROUP_BUILTINS, "");
        }
        let name = match (self.atomics, self.subgroups) {
            (FloatAtomics::Native, true) => "backward_rasterize",
            (FloatAtomics::CompareExchange, true) => "backward_rasterize (compare-exchange)",
            (FloatAtomics::Native, false) => "backward_rasterize (per-thread sums)",
            (FloatAtomics::CompareExchange, false) => "backward_rasterize (compare-exchange, per-thread sums)",
        };
        let name = if nocs_gradients { name } else { "backward_rasterize without NOCS" };
        Kernel { name, source }
    }
}

/// Every backward kernel as the device compiles it in `variant`, for
/// validation tests (naga needs `SHADER_FLOAT32_ATOMIC` for native atomics,
/// `SUBGROUP` for subgroups).
pub fn kernels(variant: BackwardVariant) -> Vec<Kernel> {
    vec![
        variant.rasterize_kernel(true),
        variant.rasterize_kernel(false),
        shaders::backward_project_2d(),
        shaders::backward_project_3d(),
        shaders::backward_reduce_pose(),
    ]
}

/// Which gradients to compute; the others read back as zero, and the work
/// only they need is skipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BackwardOptions {
    /// The left and right twists.
    pub pose: bool,
    /// Means, log-scales, rotations and opacity logits.
    pub geometry: bool,
    /// SH coefficients.
    pub sh: bool,
    /// Whether the image gradients' NOCS part is read. Set it `false` for a
    /// loss without a NOCS term (the refiner's and reconstruction's): the
    /// backward then takes dL/dnocs as zero and skips the NOCS blend, a fifth
    /// of its rasterizer's work, with the same results.
    pub nocs_image: bool,
}

impl BackwardOptions {
    pub const ALL: Self = Self { pose: true, geometry: true, sh: true, nocs_image: true };

    /// Only the twists (the pose refiner).
    pub fn pose_only() -> Self {
        Self { pose: true, geometry: false, sh: false, nocs_image: true }
    }

    /// Only the SH coefficients (GS-light).
    pub fn sh_only() -> Self {
        Self { pose: false, geometry: false, sh: true, nocs_image: true }
    }

    /// Bit c: component c of the per-Gaussian 2D gradient is needed.
    fn components(self) -> u32 {
        let all = (1u32 << V_STRIDE) - 1;
        let rgb = 0b111 << V_RGB;
        let mut mask = 0;
        if self.geometry {
            mask |= all;
        }
        // The pose moves every projected quantity but the opacity and the
        // NOCS colour (a function of the object-frame mean alone).
        if self.pose {
            mask |= all & !(1 << V_OPACITY) & !(0b111 << V_NOCS);
        }
        if self.sh {
            mask |= rgb;
        }
        mask
    }
}

impl Default for BackwardOptions {
    fn default() -> Self {
        Self::ALL
    }
}

/// What the backward pass refuses.
#[derive(Debug, thiserror::Error)]
pub enum BackwardError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("the frame holds no finished render")]
    NoFrame,
    #[error("the frame holds {views} views: their backward computes the twists only (BackwardOptions::pose_only, nocs_image as wanted)")]
    BatchNeedsPoseOnly { views: u32 },
    #[error("the frame was rendered with {frame}-pixel tiles, the backward compiled for {backward}")]
    TileSizeMismatch { frame: u32, backward: u32 },
    #[error("the frame was rendered from {frame} Gaussians, the model has {model}")]
    ModelMismatch { frame: u32, model: u32 },
    #[error("image gradients are {width}x{height}, the frame is {frame_width}x{frame_height}")]
    FrameSize { width: u32, height: u32, frame_width: u32, frame_height: u32 },
    #[error("image gradient `{field}` has {len} pixels, expected {expected}")]
    ImageShape { field: &'static str, len: usize, expected: usize },
    #[error("image gradient `{field}` is not finite at pixel {pixel}")]
    NonFinite { field: &'static str, pixel: usize },
    #[error("adapter `{0}` has no f32 atomics (SHADER_FLOAT32_ATOMIC): use FloatAtomics::CompareExchange")]
    NoFloatAtomics(String),
    #[error("adapter `{0}` has no subgroup operations (SUBGROUP): use a variant without subgroups")]
    NoSubgroups(String),
}

pub type Result<T, E = BackwardError> = std::result::Result<T, E>;

/// dL/d(one pixel's outputs) as the GPU reads it (`PixelGradient` in
/// `shaders/backward_rasterize.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PixelGradient {
    pub rgb: [f32; 3],
    pub depth: f32,
    pub alpha: f32,
    pub nocs: [f32; 3],
}

/// The image gradients of one frame on the GPU: one [`PixelGradient`] per
/// pixel, row-major. A GPU loss writes [`GpuImageGradients::buffer`] directly;
/// non-finite values written there propagate into the gradients of the
/// Gaussians that cover those pixels and into the twists.
#[derive(Debug)]
pub struct GpuImageGradients {
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
}

impl GpuImageGradients {
    /// All-zero gradients for a `width × height` frame.
    pub fn zeros(ctx: &GpuContext, width: u32, height: u32) -> Result<Self> {
        let bytes = pixel_count(width, height)? as u64 * std::mem::size_of::<PixelGradient>() as u64;
        ctx.check_binding_size("image gradients", bytes)?;
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("image gradients"),
            size: bytes.max(256),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Ok(Self { buffer, width, height })
    }

    /// Uploads host gradients (checked for size and finiteness).
    pub fn upload(ctx: &GpuContext, v_images: &ImageGradients, width: u32, height: u32) -> Result<Self> {
        let mut out = Self::zeros(ctx, width, height)?;
        out.write(ctx, v_images)?;
        Ok(out)
    }

    /// Replaces the contents with `v_images`, which must have this size.
    pub fn write(&mut self, ctx: &GpuContext, v_images: &ImageGradients) -> Result<()> {
        let pixels = pack(v_images, pixel_count(self.width, self.height)?)?;
        ctx.queue.write_buffer(&self.buffer, 0, bytemuck::cast_slice(&pixels));
        Ok(())
    }

    /// [`PixelGradient`] per pixel, row-major.
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }
}

fn pixel_count(width: u32, height: u32) -> Result<usize> {
    if width == 0 || height == 0 {
        return Err(RenderError::EmptyCamera { width, height }.into());
    }
    Ok(width as usize * height as usize)
}

/// Interleaves the four images, refusing wrong sizes and non-finite values.
fn pack(v: &ImageGradients, expected: usize) -> Result<Vec<PixelGradient>> {
    for (field, len) in [("rgb", v.rgb.len()), ("depth", v.depth.len()), ("alpha", v.alpha.len()), ("nocs", v.nocs.len())] {
        if len != expected {
            return Err(BackwardError::ImageShape { field, len, expected });
        }
    }
    (0..expected)
        .map(|i| {
            let finite = |field: &'static str, values: &[f64]| {
                if values.iter().all(|x| x.is_finite()) {
                    Ok(())
                } else {
                    Err(BackwardError::NonFinite { field, pixel: i })
                }
            };
            finite("rgb", &v.rgb[i])?;
            finite("depth", &[v.depth[i]])?;
            finite("alpha", &[v.alpha[i]])?;
            finite("nocs", &v.nocs[i])?;
            Ok(PixelGradient {
                rgb: v.rgb[i].map(|x| x as f32),
                depth: v.depth[i] as f32,
                alpha: v.alpha[i] as f32,
                nocs: v.nocs[i].map(|x| x as f32),
            })
        })
        .collect()
}

/// What the last backward run into a [`GpuGradients`] computed.
#[derive(Clone, Copy, Debug)]
struct Computed {
    num_gaussians: u32,
    sh_coeffs: u32,
    views: u32,
}

/// The results of one backward run, left on the GPU. The parameter gradients
/// have [`GpuModel`]'s layout; [`GpuGradients::twists`] holds 12 f32 per
/// view (left twist, then right twist). Read back with [`GpuGradients::read`]
/// or, for the refiner, [`GpuGradients::read_twists`] (of a batch of views,
/// [`GpuGradients::read_view_twists`]).
pub struct GpuGradients {
    computed: Option<Computed>,
    v_projected: GrowBuffer,
    v_camera: GrowBuffer,
    carry: GrowBuffer,
    means: GrowBuffer,
    log_scales: GrowBuffer,
    rotations: GrowBuffer,
    opacity_logits: GrowBuffer,
    sh: GrowBuffer,
    pose_partials: GrowBuffer,
    twists: GrowBuffer,
}

impl GpuGradients {
    /// Empty buffers that grow at the first run.
    pub fn new(ctx: &GpuContext) -> Self {
        use wgpu::BufferUsages as U;
        let buffer = |label| GrowBuffer::new(ctx, label, U::STORAGE | U::COPY_SRC | U::COPY_DST);
        Self {
            computed: None,
            v_projected: buffer("v_projected"),
            v_camera: buffer("v_camera"),
            carry: buffer("backward carry"),
            means: buffer("v_means"),
            log_scales: buffer("v_log_scales"),
            rotations: buffer("v_rotations"),
            opacity_logits: buffer("v_opacity_logits"),
            sh: buffer("v_sh"),
            pose_partials: buffer("pose partials"),
            twists: buffer("twists"),
        }
    }

    pub fn means(&self) -> &wgpu::Buffer {
        self.means.buffer()
    }

    pub fn log_scales(&self) -> &wgpu::Buffer {
        self.log_scales.buffer()
    }

    /// Of the raw (unnormalised) quaternions.
    pub fn rotations(&self) -> &wgpu::Buffer {
        self.rotations.buffer()
    }

    pub fn opacity_logits(&self) -> &wgpu::Buffer {
        self.opacity_logits.buffer()
    }

    /// Zero above the evaluated SH degree.
    pub fn sh(&self) -> &wgpu::Buffer {
        self.sh.buffer()
    }

    /// Per view: dL/dτ_left (6 f32, [ρ, φ]) then dL/dτ_right (6 f32).
    pub fn twists(&self) -> &wgpu::Buffer {
        self.twists.buffer()
    }

    /// Copies the twists to the host: (left, right) of the first view.
    pub fn read_twists(&self, ctx: &GpuContext) -> Result<(Vector6, Vector6)> {
        self.computed()?;
        let twists: Vec<f32> = read_back(ctx, &[Span { buffer: self.twists.buffer(), first: 0, count: 12 }])?;
        Ok(split_twists(&twists))
    }

    /// Copies every view's twists to the host, in the order of the poses.
    pub fn read_view_twists(&self, ctx: &GpuContext) -> Result<Vec<(Vector6, Vector6)>> {
        let c = self.computed()?;
        let twists: Vec<f32> = read_back(ctx, &[Span { buffer: self.twists.buffer(), first: 0, count: 12 * u64::from(c.views) }])?;
        Ok(twists.chunks_exact(12).map(split_twists).collect())
    }

    /// Copies everything to the host in the types the CPU reference returns
    /// too ([`splat::gradients`]). Gradients that the options left out are zero.
    pub fn read(&self, ctx: &GpuContext) -> Result<Gradients> {
        let c = self.computed()?;
        let n = u64::from(c.num_gaussians);
        let k = u64::from(c.sh_coeffs);
        let values: Vec<f32> = read_back(
            ctx,
            &[
                span(&self.twists, 12),
                span(&self.v_projected, V_STRIDE as u64 * n),
                span(&self.means, 3 * n),
                span(&self.log_scales, 3 * n),
                span(&self.rotations, 4 * n),
                span(&self.opacity_logits, n),
                span(&self.sh, 3 * k * n),
            ],
        )?;
        let (twists, rest) = values.split_at(12);
        let (v_2d, rest) = rest.split_at(V_STRIDE * n as usize);
        let (means, rest) = rest.split_at(3 * n as usize);
        let (log_scales, rest) = rest.split_at(3 * n as usize);
        let (rotations, rest) = rest.split_at(4 * n as usize);
        let (opacity_logits, sh) = rest.split_at(n as usize);
        let (left_twist, right_twist) = split_twists(twists);
        Ok(Gradients {
            model: ModelGradients {
                means: arrays(means),
                log_scales: arrays(log_scales),
                rotations: arrays(rotations),
                opacity_logits: opacity_logits.iter().map(|&v| f64::from(v)).collect(),
                sh: arrays(sh),
            },
            left_twist,
            right_twist,
            per_gaussian_2d: v_2d.chunks_exact(V_STRIDE).map(gradients_2d).collect(),
        })
    }

    /// Overwrites every buffer with NaN bit patterns, so that tests catch
    /// kernels that rely on freshly allocated (zeroed) memory.
    pub fn fill_with_garbage(&self, ctx: &GpuContext) {
        for buffer in [
            &self.v_projected,
            &self.v_camera,
            &self.carry,
            &self.means,
            &self.log_scales,
            &self.rotations,
            &self.opacity_logits,
            &self.sh,
            &self.pose_partials,
            &self.twists,
        ] {
            let b = buffer.buffer();
            ctx.queue.write_buffer(b, 0, &vec![0xff; b.size() as usize]);
        }
    }

    fn computed(&self) -> Result<Computed> {
        self.computed.ok_or(BackwardError::NoFrame)
    }
}

fn span(buffer: &GrowBuffer, count: u64) -> Span<'_> {
    Span { buffer: buffer.buffer(), first: 0, count }
}

fn split_twists(twists: &[f32]) -> (Vector6, Vector6) {
    let six = |from: usize| Vector6::from_fn(|i, _| f64::from(twists[from + i]));
    (six(0), six(6))
}

fn arrays<const N: usize>(values: &[f32]) -> Vec<[f64; N]> {
    values.chunks_exact(N).map(|c| std::array::from_fn(|i| f64::from(c[i]))).collect()
}

fn gradients_2d(v: &[f32]) -> Gradients2d {
    let f = |i: usize| f64::from(v[i]);
    Gradients2d {
        mean2d: [f(0), f(1)],
        conic: [f(2), f(3), f(4)],
        opacity: f(5),
        rgb: [f(6), f(7), f(8)],
        depth: f(9),
        nocs: [f(10), f(11), f(12)],
    }
}

/// `Wanted` in backward_common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct WantedUniforms {
    pose: u32,
    geometry: u32,
    sh: u32,
    _pad: u32,
}

/// `BackwardChunk` in backward_rasterize.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ChunkUniforms {
    index: u32,
    components: u32,
    _pad: [u32; 2],
}

/// `Count` in backward_reduce_pose.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CountUniforms {
    num_partials: u32,
    _pad: [u32; 3],
}

/// The compiled backward kernels. One per device.
pub struct Backward {
    variant: BackwardVariant,
    rasterize: wgpu::ComputePipeline,
    /// `rasterize` without the NOCS blend (`BackwardOptions::nocs_image` false).
    rasterize_without_nocs: wgpu::ComputePipeline,
    project_2d: wgpu::ComputePipeline,
    project_3d: wgpu::ComputePipeline,
    reduce_pose: wgpu::ComputePipeline,
    grid: DispatchGrid,
}

impl Backward {
    /// Compiles the kernels in the fastest variant the device supports.
    pub fn new(ctx: &GpuContext) -> Self {
        Self::build(ctx, BackwardVariant::for_features(ctx.features()))
    }

    /// Compiles the kernels in `variant` (tests force the fallbacks with
    /// this); native atomics and subgroups need the device features.
    pub fn with_variant(ctx: &GpuContext, variant: BackwardVariant) -> Result<Self> {
        let features = ctx.features();
        if variant.atomics == FloatAtomics::Native && !features.float32_atomics {
            return Err(BackwardError::NoFloatAtomics(ctx.adapter_info().name.clone()));
        }
        if variant.subgroups && !features.subgroups {
            return Err(BackwardError::NoSubgroups(ctx.adapter_info().name.clone()));
        }
        Ok(Self::build(ctx, variant))
    }

    fn build(ctx: &GpuContext, variant: BackwardVariant) -> Self {
        let device = &ctx.device;
        let pipeline = |kernel: Kernel| compute_pipeline(device, kernel.name, &kernel.source);
        Self {
            variant,
            rasterize: pipeline(variant.rasterize_kernel(true)),
            rasterize_without_nocs: pipeline(variant.rasterize_kernel(false)),
            project_2d: pipeline(shaders::backward_project_2d()),
            project_3d: pipeline(shaders::backward_project_3d()),
            reduce_pose: pipeline(shaders::backward_reduce_pose()),
            grid: DispatchGrid::new(device),
        }
    }

    pub fn variant(&self) -> BackwardVariant {
        self.variant
    }

    /// The backward pass of `frame` (rendered from `model`) for the image
    /// gradients `v_images`, into new buffers.
    pub fn run(
        &self,
        ctx: &GpuContext,
        model: &GpuModel,
        frame: &GpuFrame,
        v_images: &GpuImageGradients,
        options: &BackwardOptions,
    ) -> Result<GpuGradients> {
        let mut grads = GpuGradients::new(ctx);
        self.run_into(ctx, &mut grads, model, frame, v_images, options)?;
        Ok(grads)
    }

    /// [`Self::run`] into `grads`, reusing its buffers where they are large
    /// enough; nothing of their previous contents is read. Returns once the
    /// work is submitted.
    pub fn run_into(
        &self,
        ctx: &GpuContext,
        grads: &mut GpuGradients,
        model: &GpuModel,
        frame: &GpuFrame,
        v_images: &GpuImageGradients,
        options: &BackwardOptions,
    ) -> Result<()> {
        let [width, height] = frame.image_size().ok_or(BackwardError::NoFrame)?;
        if frame.tile_size() != self.variant.tile_size {
            return Err(BackwardError::TileSizeMismatch { frame: frame.tile_size().pixels(), backward: self.variant.tile_size.pixels() });
        }
        if (v_images.width, v_images.height) != (width, height) {
            return Err(BackwardError::FrameSize { width: v_images.width, height: v_images.height, frame_width: width, frame_height: height });
        }
        let n = model.len();
        if frame.num_gaussians() != n {
            return Err(BackwardError::ModelMismatch { frame: frame.num_gaussians(), model: n });
        }
        // The views share the model: each parameter's gradient would be a sum
        // over poses, which nothing asks for, while every pose has its own twist.
        let views = frame.views();
        if views > 1 && (options.geometry || options.sh) {
            return Err(BackwardError::BatchNeedsPoseOnly { views });
        }
        grads.computed = None;
        let k = sh_coeffs_for_degree(model.sh_degree()) as u32;
        let f32s = |count: u64| count * 4;
        let n64 = u64::from(n);
        // Projected entries: every Gaussian once per view.
        let entries = n64 * u64::from(views);
        let num_partials = n.div_ceil(GAUSSIANS_PER_WORKGROUP);
        let pixels = u64::from(width) * u64::from(height);
        let twist_f32s = f32s(12 * u64::from(views));
        let sizes = [
            (&mut grads.v_projected, f32s(V_STRIDE as u64 * entries)),
            (&mut grads.v_camera, CAMERA_GRADIENT_BYTES * entries),
            (&mut grads.carry, CARRY_BYTES * pixels),
            (&mut grads.means, f32s(3 * n64)),
            (&mut grads.log_scales, f32s(3 * n64)),
            (&mut grads.rotations, f32s(4 * n64)),
            (&mut grads.opacity_logits, f32s(n64)),
            (&mut grads.sh, f32s(3 * u64::from(k) * n64)),
            (&mut grads.pose_partials, f32s(POSE_PARTIAL_LEN * u64::from(num_partials) * u64::from(views))),
            (&mut grads.twists, twist_f32s),
        ];
        for (buffer, bytes) in sizes {
            buffer.ensure(ctx, bytes)?;
        }

        let wanted =
            WantedUniforms { pose: u32::from(options.pose), geometry: u32::from(options.geometry), sh: u32::from(options.sh), _pad: 0 };
        ctx.scoped("backward", || {
            let device = &ctx.device;
            let mut encoder = device.create_command_encoder(&Default::default());
            for (buffer, bytes) in [
                (&grads.v_projected, f32s(V_STRIDE as u64 * entries)),
                (&grads.means, f32s(3 * n64)),
                (&grads.log_scales, f32s(3 * n64)),
                (&grads.rotations, f32s(4 * n64)),
                (&grads.opacity_logits, f32s(n64)),
                (&grads.sh, f32s(3 * u64::from(k) * n64)),
                (&grads.twists, twist_f32s),
            ] {
                encoder.clear_buffer(buffer.buffer(), 0, Some(bytes));
            }
            // Without intersections every gradient is zero.
            if n > 0 && frame.num_intersections() > 0 {
                self.record_rasterize(device, &mut encoder, grads, frame, v_images, options);
                let wanted = params_buffer(device, "backward wanted", &wanted);
                let project_2d = bind_group(
                    device,
                    &self.project_2d,
                    [
                        frame.uniforms().as_entire_binding(),
                        wanted.as_entire_binding(),
                        frame.projected().as_entire_binding(),
                        model.means.as_entire_binding(),
                        model.sh.as_entire_binding(),
                        grads.v_projected.buffer().as_entire_binding(),
                        grads.sh.buffer().as_entire_binding(),
                        grads.opacity_logits.buffer().as_entire_binding(),
                        grads.v_camera.buffer().as_entire_binding(),
                        frame.view_poses().as_entire_binding(),
                    ],
                );
                self.dispatch_per_gaussian(&mut encoder, "project backward 2D", &self.project_2d, &project_2d, n * views, 1);
                if options.pose || options.geometry {
                    let project_3d = bind_group(
                        device,
                        &self.project_3d,
                        [
                            frame.uniforms().as_entire_binding(),
                            wanted.as_entire_binding(),
                            model.means.as_entire_binding(),
                            model.log_scales.as_entire_binding(),
                            model.rotations.as_entire_binding(),
                            grads.v_camera.buffer().as_entire_binding(),
                            grads.means.buffer().as_entire_binding(),
                            grads.log_scales.buffer().as_entire_binding(),
                            grads.rotations.buffer().as_entire_binding(),
                            grads.pose_partials.buffer().as_entire_binding(),
                            frame.view_poses().as_entire_binding(),
                        ],
                    );
                    // One layer of workgroups per view, so that each sums one view's partials.
                    self.dispatch_per_gaussian(&mut encoder, "project backward 3D", &self.project_3d, &project_3d, n, views);
                }
                if options.pose {
                    let count = params_buffer(device, "pose partial count", &CountUniforms { num_partials, _pad: [0; 3] });
                    let reduce = bind_group(
                        device,
                        &self.reduce_pose,
                        [
                            frame.uniforms().as_entire_binding(),
                            count.as_entire_binding(),
                            grads.pose_partials.buffer().as_entire_binding(),
                            grads.twists.buffer().as_entire_binding(),
                            frame.view_poses().as_entire_binding(),
                        ],
                    );
                    let mut pass =
                        encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("reduce pose"), timestamp_writes: crate::profile::pass("reduce pose") });
                    pass.set_pipeline(&self.reduce_pose);
                    pass.set_bind_group(0, &reduce, &[]);
                    pass.dispatch_workgroups(views, 1, 1);
                }
            }
            ctx.queue.submit([encoder.finish()]);
            Ok(())
        })?;
        grads.computed = Some(Computed { num_gaussians: n, sh_coeffs: k, views });
        Ok(())
    }

    /// The rasterizer's backward, one dispatch per chunk of the tile lists.
    fn record_rasterize(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        grads: &GpuGradients,
        frame: &GpuFrame,
        v_images: &GpuImageGradients,
        options: &BackwardOptions,
    ) {
        let pipeline = if options.nocs_image { &self.rasterize } else { &self.rasterize_without_nocs };
        let components = options.components();
        let group = bind_group(
            device,
            pipeline,
            [
                frame.uniforms().as_entire_binding(),
                frame.projected().as_entire_binding(),
                frame.intersection_ids().as_entire_binding(),
                frame.tile_ranges().as_entire_binding(),
                frame.pixels().as_entire_binding(),
                v_images.buffer.as_entire_binding(),
                grads.carry.buffer().as_entire_binding(),
                grads.v_projected.buffer().as_entire_binding(),
            ],
        );
        // As many chunks as the forward recorded arguments for (the chunks
        // no tile list reaches get zero workgroups there).
        let (args, first_args, chunks) = frame.backward_chunk_args();
        let chunk_groups: Vec<wgpu::BindGroup> = (0..chunks)
            .map(|index| {
                let params = ChunkUniforms { index, components, _pad: [0; 2] };
                let buffer = params_buffer(device, "backward chunk", &params);
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("backward chunk"),
                    layout: &pipeline.get_bind_group_layout(1),
                    entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() }],
                })
            })
            .collect();
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("rasterize backward"), timestamp_writes: crate::profile::pass("rasterize backward") });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &group, &[]);
        for (c, chunk) in chunk_groups.iter().enumerate() {
            pass.set_bind_group(1, chunk, &[]);
            pass.dispatch_workgroups_indirect(args, first_args + 12 * c as u64);
        }
    }

    fn dispatch_per_gaussian(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &'static str,
        pipeline: &wgpu::ComputePipeline,
        group: &wgpu::BindGroup,
        n: u32,
        layers: u32,
    ) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: crate::profile::pass(label) });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        self.grid.dispatch_layers(&mut pass, n.div_ceil(GAUSSIANS_PER_WORKGROUP), layers);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fallbacks_rewrite_their_lines() {
        let fast = shaders::backward_rasterize(TileSize::Px16).source;
        for line in [NOCS_GRADIENTS, NATIVE_ALIAS, NATIVE_ADD, SUBGROUP_SUM, SUBGROUP_LEADER, SUBGROUP_ANY, SUBGROUP_MAX, SUBGROUP_MIN, SUBGROUP_BALLOT, SUBGROUP_SHUFFLE, SUBGROUP_BUILTINS] {
            assert_eq!(fast.matches(line).count(), 1, "{line}");
        }
        let fallback =
            BackwardVariant { atomics: FloatAtomics::CompareExchange, subgroups: false, tile_size: TileSize::Px8 }.rasterize_kernel(true).source;
        assert!(fallback.contains("const TILE_SIZE: u32 = 8u;"));
        assert!(!fallback.contains("atomic<f32>") && fallback.contains(FALLBACK_ADD));
        for call in ["subgroupShuffleXor(", "subgroupAny(", "subgroupMax(", "subgroupMin(", "subgroupBallot(", "subgroupShuffle(", "subgroupBroadcastFirst(", "@builtin(subgroup"] {
            assert!(!fallback.contains(call), "{call}");
        }
        for line in [THREAD_SUM, THREAD_LEADER, THREAD_ANY, THREAD_MAX, THREAD_MIN, THREAD_BALLOT, THREAD_SHUFFLE] {
            assert!(fallback.contains(line), "{line}");
        }
    }

    #[test]
    fn constants_match_the_shaders() {
        let source = shaders::backward_rasterize(TileSize::Px16).source;
        assert!(source.contains(&format!("const BACKWARD_CHUNK_LEN: u32 = {BACKWARD_CHUNK_LEN}u;")));
        assert!(source.contains(&format!("const V_STRIDE: u32 = {V_STRIDE}u;")));
        assert!(source.contains(&format!("const V_OPACITY: u32 = {V_OPACITY}u;")));
        assert!(source.contains(&format!("const V_RGB: u32 = {V_RGB}u;")));
        assert!(source.contains(&format!("const V_NOCS: u32 = {V_NOCS}u;")));
    }

    #[test]
    fn options_select_the_components_they_need() {
        assert_eq!(BackwardOptions::ALL.components(), 0x1fff);
        assert_eq!(BackwardOptions::sh_only().components(), 0b111 << 6);
        assert_eq!(BackwardOptions::pose_only().components(), 0x1fff & !(1 << 5) & !(0b111 << 10));
    }
}
