//! The forward pass: project → depth sort → count tiles → scan → emit tile
//! intersections → sort by tile → tile ranges → rasterize in chunks.
//!
//! All intermediate results stay in the [`GpuFrame`], for the backward pass
//! and for reuse: rendering into the same frame again allocates nothing when
//! the sizes fit. The only read-back inside a render is one u32, the number of
//! tile intersections, which sizes the second half of the pipeline.

use lie::{Camera, Se3};
use splat::{RenderOutput, RenderSettings};

use crate::buffers::{read_back, GrowBuffer, Span};
use crate::backward::BACKWARD_CHUNK_LEN;
use crate::context::GpuContext;
use crate::error::{RenderError, Result};
use crate::model::GpuModel;
use crate::scan::{bind_group, compute_pipeline, params_buffer, DispatchGrid, ExclusiveScan};
use crate::shaders::{self, Kernel};
use crate::sort::RadixSorter;

/// Pixels per side of the rasterizers' tiles (`TILE_SIZE` in
/// `shaders/render_common.wgsl`, set when the kernels are built). A
/// rasterizer workgroup is one tile, each thread four pixel rows of a column,
/// and each subgroup walks the tile's whole list: smaller tiles walk shorter
/// lists but put each splat into more of them, so the tile sort grows.
/// Measured on lavapipe (docs/benchmarks.md): 8-pixel tiles make the
/// pipeline's fit-window renders (≤ 160 px) and a 128² refiner iteration
/// faster, and the refiner's native-resolution windows (≈ 230 px, the
/// default) slower, their sort 2.5 times longer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TileSize {
    /// 16-thread workgroups: two of lavapipe's 8-lane subgroups, half a
    /// GPU warp.
    Px8,
    /// 64-thread workgroups: [`Renderer::new`]'s.
    Px16,
}

impl TileSize {
    pub const fn pixels(self) -> u32 {
        match self {
            Self::Px8 => 8,
            Self::Px16 => 16,
        }
    }

    /// For renders of at most about 160² pixels: 8 on CPU adapters
    /// (lavapipe), 16 on GPUs.
    pub fn for_small_renders(ctx: &GpuContext) -> Self {
        if ctx.adapter_info().device_type == wgpu::DeviceType::Cpu { Self::Px8 } else { Self::Px16 }
    }

    /// Tiles across and down a `width` × `height` image.
    pub fn tiles(self, width: u32, height: u32) -> [u32; 2] {
        [width.div_ceil(self.pixels()), height.div_ceil(self.pixels())]
    }
}

/// Tile-list entries one rasterizer dispatch walks; `CHUNK_LEN` there.
pub const CHUNK_LEN: u32 = 8192;
const THREADS_PER_WORKGROUP: u32 = 256;

/// One Gaussian after projection, as the GPU stores it (`Projected` in
/// `shaders/render_common.wgsl`). Culled Gaussians have `radius == 0` and an
/// empty tile rectangle.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Projected {
    /// Pixel coordinates of the projected mean.
    pub mean2d: [f32; 2],
    /// Inverse of the dilated 2D covariance: (xx, xy, yy).
    pub conic: [f32; 3],
    pub opacity: f32,
    /// Camera z (model units).
    pub depth: f32,
    pub rgb: [f32; 3],
    pub nocs: [f32; 3],
    /// Pixels.
    pub radius: u32,
    /// Tiles [x_min, x_max) × [y_min, y_max), ordered x_min, y_min, x_max, y_max.
    pub tile_rect: [u32; 4],
}

/// One pixel's result (`Pixel` in `shaders/render_common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Pixel {
    rgb: [f32; 3],
    depth: f32,
    alpha: f32,
    nocs: [f32; 3],
    transmittance: f32,
    last_contributor: u32,
    done: u32,
}

/// `Frame` in `shaders/render_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameUniforms {
    rot_rows: [[f32; 4]; 3],
    translation: [f32; 4],
    cam_center_obj: [f32; 4],
    nocs_min: [f32; 4],
    nocs_max: [f32; 4],
    background: [f32; 4],
    focal: [f32; 2],
    principal: [f32; 2],
    image_size: [u32; 2],
    tile_count: [u32; 2],
    num_gaussians: u32,
    sh_coeffs: u32,
    sh_degree: u32,
    near: f32,
    low_pass_native: [f32; 2],
    low_pass_total: [f32; 2],
    depth_key_base: u32,
    depth_key_max: u32,
    views: u32,
    view_height: u32,
}

/// `ViewPose` in `shaders/render_project.wgsl`: one pose of a batch.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct ViewPose {
    rot_rows: [[f32; 4]; 3],
    translation: [f32; 4],
    cam_center_obj: [f32; 4],
    depth_key_base: u32,
    depth_key_max: u32,
    view_key: u32,
    _pad: u32,
}

/// `Chunk` in `shaders/render_rasterize.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ChunkUniforms {
    start: u32,
    _pad: [u32; 3],
}

/// `Chunks` in `shaders/render_chunk_args.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ChunkCounts {
    forward: u32,
    forward_len: u32,
    backward: u32,
    backward_len: u32,
}

/// Bytes of one indirect dispatch's arguments (x, y, z workgroups).
const DISPATCH_ARGS_BYTES: u64 = 12;

/// The workgroups (x, y, z) of `chunks` rasterizer chunks of `chunk_len`
/// entries, as `shaders/render_chunk_args.wgsl` computes them on the GPU: the
/// whole tile grid for chunk 0 and for each chunk that the longest tile list
/// reaches into, none for the others.
pub fn chunk_workgroups(longest_list: u32, chunks: u32, chunk_len: u32, tile_count: [u32; 2]) -> Vec<[u32; 3]> {
    (0..chunks)
        .map(|c| if c == 0 || c * chunk_len < longest_list { [tile_count[0], tile_count[1], 1] } else { [0, 0, 1] })
        .collect()
}

/// `Count` in `shaders/render_tile_ranges.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CountUniforms {
    num_intersections: u32,
    view_shift: u32,
    tiles_per_view: u32,
    _pad: u32,
}

/// The compiled forward kernels plus the sort and scan they share. One per
/// device; `&mut` because the sort and scan keep scratch buffers.
pub struct Renderer {
    project: wgpu::ComputePipeline,
    tile_count: wgpu::ComputePipeline,
    emit_intersections: wgpu::ComputePipeline,
    tile_ranges: wgpu::ComputePipeline,
    chunk_args: wgpu::ComputePipeline,
    rasterize: wgpu::ComputePipeline,
    tile_size: TileSize,
    sort: RadixSorter,
    scan: ExclusiveScan,
    grid: DispatchGrid,
}

/// The results of one render, left on the GPU: the images, and what the
/// backward pass reads (projected Gaussians, the sorted intersection list,
/// tile ranges). Read back with [`GpuFrame::read`].
pub struct GpuFrame {
    /// One view's camera.
    camera: Option<Camera>,
    /// Poses of the last render (see [`Renderer::render_views_into`]).
    views: u32,
    /// The tiles of the last render (the backward's kernels must share them).
    tile_size: TileSize,
    num_gaussians: u32,
    num_intersections: u32,
    background: [f32; 3],
    frame_uniforms: wgpu::Buffer,
    view_poses: GrowBuffer,
    projected: GrowBuffer,
    depth_keys: GrowBuffer,
    depth_ids: GrowBuffer,
    tile_counts: GrowBuffer,
    tile_offsets: GrowBuffer,
    isect_tiles: GrowBuffer,
    isect_ids: GrowBuffer,
    tile_ranges: GrowBuffer,
    /// Indirect arguments of the rasterizer chunks, the forward's then the backward's.
    chunk_args: GrowBuffer,
    /// Forward chunks recorded by the last render (the backward's arguments follow theirs).
    forward_chunks: u32,
    /// Backward chunks the last render recorded arguments for.
    backward_chunks: u32,
    pixels: GrowBuffer,
}

impl Renderer {
    /// Compiles the pipelines (lavapipe finishes compiling at the first
    /// dispatch), with subgroups where the device has them, for 16-pixel tiles.
    pub fn new(ctx: &GpuContext) -> Self {
        Self::with_tile_size(ctx, TileSize::Px16)
    }

    /// With tiles of `tile_size` (see [`TileSize`]; frames it renders need
    /// a [`crate::Backward`] of the same size).
    pub fn with_tile_size(ctx: &GpuContext, tile_size: TileSize) -> Self {
        Self::compile(ctx, ctx.features().subgroups, tile_size)
    }

    pub fn tile_size(&self) -> TileSize {
        self.tile_size
    }

    /// With `subgroups == false`, the rasterizer that every device runs
    /// (for tests on devices that have subgroups).
    pub fn with_subgroups(ctx: &GpuContext, subgroups: bool) -> Result<Self> {
        if subgroups && !ctx.features().subgroups {
            return Err(RenderError::NoSubgroups(ctx.adapter_info().name.clone()));
        }
        Ok(Self::compile(ctx, subgroups, TileSize::Px16))
    }

    fn compile(ctx: &GpuContext, subgroups: bool, tile_size: TileSize) -> Self {
        let device = &ctx.device;
        let pipeline = |kernel: Kernel| compute_pipeline(device, kernel.name, &kernel.source);
        Self {
            project: pipeline(shaders::project(tile_size)),
            tile_count: pipeline(shaders::tile_count(tile_size)),
            emit_intersections: pipeline(shaders::emit_intersections(tile_size)),
            tile_ranges: pipeline(shaders::tile_ranges()),
            chunk_args: pipeline(shaders::chunk_args()),
            rasterize: pipeline(shaders::rasterize(subgroups, tile_size)),
            tile_size,
            sort: RadixSorter::new(device),
            scan: ExclusiveScan::new(device),
            grid: DispatchGrid::new(device),
        }
    }

    /// Renders `model` at `cam_from_obj` into a new frame.
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        model: &GpuModel,
        cam_from_obj: &Se3,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<GpuFrame> {
        let mut frame = GpuFrame::new(ctx);
        self.render_into(ctx, &mut frame, model, cam_from_obj, camera, settings)?;
        Ok(frame)
    }

    /// Renders into `frame`, reusing its buffers where they are large enough.
    /// Nothing of the previous contents is read.
    pub fn render_into(
        &mut self,
        ctx: &GpuContext,
        frame: &mut GpuFrame,
        model: &GpuModel,
        cam_from_obj: &Se3,
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<()> {
        self.render_views_into(ctx, frame, model, std::slice::from_ref(cam_from_obj), camera, settings)
    }

    /// Renders `model` at each pose of `poses` through the same camera in
    /// one set of dispatches, as if each were rendered alone (read them with
    /// [`GpuFrame::read_views`]). The views are bands of tile rows of one
    /// image: each Gaussian is projected once per view into its band, and
    /// the sorts, the tile lists and the rasterizer run once over all of
    /// them. A GPU is far from busy with one small render (a 160² fit window
    /// has 200 tiles), and every render pays the same submits and the
    /// blocking read of the intersection count; a batch pays them once. The
    /// loss takes every view of a batch ([`crate::loss::GpuLossBatch`]) and
    /// the backward its twists ([`crate::BackwardOptions::pose_only`]); the
    /// binning takes single renders.
    pub fn render_views_into(
        &mut self,
        ctx: &GpuContext,
        frame: &mut GpuFrame,
        model: &GpuModel,
        poses: &[Se3],
        camera: &Camera,
        settings: &RenderSettings,
    ) -> Result<()> {
        let Some(first) = poses.first() else {
            return Err(RenderError::InvalidSettings("no pose to render".into()));
        };
        let mut uniforms = frame_uniforms(model, first, camera, settings, self.tile_size)?;
        let mut view_poses = poses.iter().map(|pose| view_pose(model, pose, settings)).collect::<Result<Vec<_>>>()?;
        // Invalidate first: a failed render must not leave an old frame readable.
        frame.camera = None;
        frame.tile_size = self.tile_size;
        let views = u32::try_from(poses.len()).map_err(|_| RenderError::InvalidSettings(format!("{} poses in one batch", poses.len())))?;
        let [_, view_rows] = uniforms.tile_count;
        if views > 1 {
            // Whole tile rows per view, so that no view's tile reaches into the next.
            let too_large = || RenderError::InvalidSettings(format!("{views} views of {}x{} are too many pixels", camera.width, camera.height));
            uniforms.tile_count[1] = view_rows.checked_mul(views).ok_or_else(too_large)?;
            uniforms.image_size[1] = uniforms.tile_count[1].checked_mul(self.tile_size.pixels()).ok_or_else(too_large)?;
            if u64::from(uniforms.image_size[0]) * u64::from(uniforms.image_size[1]) > u64::from(u32::MAX) {
                return Err(too_large());
            }
        }
        uniforms.views = views;
        let n = model
            .len()
            .checked_mul(views)
            .ok_or_else(|| RenderError::InvalidSettings(format!("{views} views of {} Gaussians are too many to index", model.len())))?;
        let tiles_x = uniforms.tile_count[0];
        let num_tiles = tiles_x * uniforms.tile_count[1];
        let u32s = |count: u32| u64::from(count) * 4;
        frame.view_poses.ensure(ctx, std::mem::size_of_val(view_poses.as_slice()) as u64)?;
        frame.projected.ensure(ctx, u64::from(n) * std::mem::size_of::<Projected>() as u64)?;
        frame.depth_keys.ensure(ctx, u32s(n))?;
        frame.depth_ids.ensure(ctx, u32s(n))?;
        frame.tile_counts.ensure(ctx, u32s(n))?;
        frame.tile_offsets.ensure(ctx, u32s(n + 1))?;
        frame.tile_ranges.ensure(ctx, u32s(2 * num_tiles))?;
        frame
            .pixels
            .ensure(ctx, u64::from(uniforms.image_size[0] * uniforms.image_size[1]) * std::mem::size_of::<Pixel>() as u64)?;
        // The depth sort orders by view, then depth; the tile sort then by
        // the tile within the view (`view_tile_shift` in render_common.wgsl).
        let depth_bits = bits_below(view_poses.iter().map(|v| v.depth_key_max + 1).max().unwrap_or(0));
        let view_bits = bits_below(views - 1);
        if depth_bits + view_bits > u32::BITS {
            return Err(RenderError::InvalidSettings(format!(
                "{views} views need {view_bits} key bits and the model's depth range {depth_bits}: more than 32"
            )));
        }
        // One view may use all 32 bits for its depth, which no shift may move.
        for (b, view) in (0..views).zip(view_poses.iter_mut()) {
            view.view_key = if view_bits == 0 { 0 } else { b << depth_bits };
        }
        let tiles_per_view = tiles_x * view_rows;
        let view_shift = bits_below(tiles_per_view - 1);
        ctx.queue.write_buffer(&frame.frame_uniforms, 0, bytemuck::bytes_of(&uniforms));
        ctx.queue.write_buffer(frame.view_poses.buffer(), 0, bytemuck::cast_slice(&view_poses));

        ctx.scoped("projection and depth sort", || {
            let device = &ctx.device;
            let mut encoder = device.create_command_encoder(&Default::default());
            if n > 0 {
                let project = bind_group(
                    device,
                    &self.project,
                    [
                        frame.frame_uniforms.as_entire_binding(),
                        model.means.as_entire_binding(),
                        model.log_scales.as_entire_binding(),
                        model.rotations.as_entire_binding(),
                        model.opacity_logits.as_entire_binding(),
                        model.sh.as_entire_binding(),
                        frame.projected.buffer().as_entire_binding(),
                        frame.depth_keys.buffer().as_entire_binding(),
                        frame.depth_ids.buffer().as_entire_binding(),
                        frame.view_poses.buffer().as_entire_binding(),
                    ],
                );
                self.dispatch_linear(&mut encoder, "project", &self.project, &project, n);
                self.sort.record(device, &mut encoder, frame.depth_keys.buffer(), frame.depth_ids.buffer(), n, depth_bits + view_bits)?;
                let count = bind_group(
                    device,
                    &self.tile_count,
                    [
                        frame.frame_uniforms.as_entire_binding(),
                        frame.projected.buffer().as_entire_binding(),
                        frame.depth_ids.buffer().as_entire_binding(),
                        frame.tile_counts.buffer().as_entire_binding(),
                    ],
                );
                self.dispatch_linear(&mut encoder, "tile count", &self.tile_count, &count, n);
            }
            self.scan.record(device, &mut encoder, frame.tile_counts.buffer(), frame.tile_offsets.buffer(), n)?;
            ctx.queue.submit([encoder.finish()]);
            Ok(())
        })?;
        let total: Vec<u32> =
            read_back(ctx, &[Span { buffer: frame.tile_offsets.buffer(), first: u64::from(n), count: 1 }])?;
        let m = total.first().copied().unwrap_or(0);
        frame.isect_tiles.ensure(ctx, u32s(m))?;
        frame.isect_ids.ensure(ctx, u32s(m))?;
        // No tile list is longer than the whole intersection list.
        let counts = ChunkCounts {
            forward: m.div_ceil(CHUNK_LEN).max(1),
            forward_len: CHUNK_LEN,
            backward: m.div_ceil(BACKWARD_CHUNK_LEN).max(1),
            backward_len: BACKWARD_CHUNK_LEN,
        };
        frame.chunk_args.ensure(ctx, DISPATCH_ARGS_BYTES * u64::from(counts.forward + counts.backward))?;

        ctx.scoped("tile intersections and rasterization", || {
            let device = &ctx.device;
            let mut encoder = device.create_command_encoder(&Default::default());
            encoder.clear_buffer(frame.tile_ranges.buffer(), 0, Some(u32s(2 * num_tiles)));
            if m > 0 {
                let emit = bind_group(
                    device,
                    &self.emit_intersections,
                    [
                        frame.frame_uniforms.as_entire_binding(),
                        frame.projected.buffer().as_entire_binding(),
                        frame.depth_ids.buffer().as_entire_binding(),
                        frame.tile_offsets.buffer().as_entire_binding(),
                        frame.isect_tiles.buffer().as_entire_binding(),
                        frame.isect_ids.buffer().as_entire_binding(),
                    ],
                );
                self.dispatch_linear(&mut encoder, "emit intersections", &self.emit_intersections, &emit, n);
                self.sort.record(device, &mut encoder, frame.isect_tiles.buffer(), frame.isect_ids.buffer(), m, view_shift)?;
                let count = params_buffer(
                    device,
                    "intersection count",
                    &CountUniforms { num_intersections: m, view_shift, tiles_per_view, _pad: 0 },
                );
                let ranges = bind_group(
                    device,
                    &self.tile_ranges,
                    [
                        count.as_entire_binding(),
                        frame.isect_tiles.buffer().as_entire_binding(),
                        frame.tile_ranges.buffer().as_entire_binding(),
                    ],
                );
                self.dispatch_linear(&mut encoder, "tile ranges", &self.tile_ranges, &ranges, m);
            }
            let chunk_counts = params_buffer(device, "chunk counts", &counts);
            let args = bind_group(
                device,
                &self.chunk_args,
                [
                    frame.frame_uniforms.as_entire_binding(),
                    chunk_counts.as_entire_binding(),
                    frame.tile_ranges.buffer().as_entire_binding(),
                    frame.chunk_args.buffer().as_entire_binding(),
                ],
            );
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("chunk args"),
                    timestamp_writes: crate::profile::pass("chunk args"),
                });
                pass.set_pipeline(&self.chunk_args);
                pass.set_bind_group(0, &args, &[]);
                pass.dispatch_workgroups(1, 1, 1);
            }
            let raster = bind_group(
                device,
                &self.rasterize,
                [
                    frame.frame_uniforms.as_entire_binding(),
                    frame.projected.buffer().as_entire_binding(),
                    frame.isect_ids.buffer().as_entire_binding(),
                    frame.tile_ranges.buffer().as_entire_binding(),
                    frame.pixels.buffer().as_entire_binding(),
                ],
            );
            let chunk_groups: Vec<wgpu::BindGroup> = (0..counts.forward)
                .map(|c| {
                    let params = ChunkUniforms { start: c * CHUNK_LEN, _pad: [0; 3] };
                    let buffer = params_buffer(device, "raster chunk", &params);
                    device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("raster chunk"),
                        layout: &self.rasterize.get_bind_group_layout(1),
                        entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() }],
                    })
                })
                .collect();
            {
                let mut pass =
                    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("rasterize"), timestamp_writes: crate::profile::pass("rasterize") });
                pass.set_pipeline(&self.rasterize);
                pass.set_bind_group(0, &raster, &[]);
                for (c, group) in chunk_groups.iter().enumerate() {
                    pass.set_bind_group(1, group, &[]);
                    pass.dispatch_workgroups_indirect(frame.chunk_args.buffer(), DISPATCH_ARGS_BYTES * c as u64);
                }
            }
            ctx.queue.submit([encoder.finish()]);
            Ok(())
        })?;

        frame.camera = Some(*camera);
        frame.views = views;
        frame.num_gaussians = model.len();
        frame.num_intersections = m;
        frame.forward_chunks = counts.forward;
        frame.backward_chunks = counts.backward;
        frame.background = settings.background;
        Ok(())
    }

    /// One thread per element, 256 per workgroup, on the 2D grid that
    /// `linear_index` in render_common.wgsl unfolds.
    fn dispatch_linear(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &'static str,
        pipeline: &wgpu::ComputePipeline,
        group: &wgpu::BindGroup,
        elements: u32,
    ) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: crate::profile::pass(label) });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        self.grid.dispatch(&mut pass, elements.div_ceil(THREADS_PER_WORKGROUP));
    }
}

/// Bits that hold every value up to `max`.
fn bits_below(max: u32) -> u32 {
    u32::BITS - max.leading_zeros()
}

/// Copies a `width × height` buffer of `Pixel`s to the host.
pub(crate) fn read_pixels(ctx: &GpuContext, buffer: &wgpu::Buffer, width: u32, height: u32) -> Result<RenderOutput> {
    let count = u64::from(width) * u64::from(height);
    let pixels: Vec<Pixel> = read_back(ctx, &[Span { buffer, first: 0, count }])?;
    Ok(render_output(width, height, &pixels))
}

fn render_output(width: u32, height: u32, pixels: &[Pixel]) -> RenderOutput {
    RenderOutput {
        width,
        height,
        rgb: pixels.iter().map(|p| p.rgb).collect(),
        depth: pixels.iter().map(|p| p.depth).collect(),
        alpha: pixels.iter().map(|p| p.alpha).collect(),
        nocs: pixels.iter().map(|p| p.nocs).collect(),
        final_transmittance: pixels.iter().map(|p| p.transmittance).collect(),
        last_contributor: pixels.iter().map(|p| p.last_contributor).collect(),
    }
}

impl GpuFrame {
    /// An empty frame whose buffers grow at the first render.
    pub fn new(ctx: &GpuContext) -> Self {
        use wgpu::BufferUsages as U;
        let storage = U::STORAGE | U::COPY_SRC | U::COPY_DST;
        let buffer = |label| GrowBuffer::new(ctx, label, storage);
        Self {
            camera: None,
            views: 1,
            tile_size: TileSize::Px16,
            num_gaussians: 0,
            num_intersections: 0,
            background: [0.0; 3],
            frame_uniforms: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("frame parameters"),
                size: std::mem::size_of::<FrameUniforms>() as u64,
                // Storage, not uniform: see `params_buffer`.
                usage: U::STORAGE | U::COPY_DST,
                mapped_at_creation: false,
            }),
            view_poses: buffer("view poses"),
            projected: buffer("projected"),
            depth_keys: buffer("depth keys"),
            depth_ids: buffer("depth ids"),
            tile_counts: buffer("tile counts"),
            tile_offsets: buffer("tile offsets"),
            isect_tiles: buffer("intersection tiles"),
            isect_ids: buffer("intersection ids"),
            tile_ranges: buffer("tile ranges"),
            chunk_args: GrowBuffer::new(ctx, "chunk dispatch arguments", U::STORAGE | U::INDIRECT | U::COPY_SRC),
            forward_chunks: 0,
            backward_chunks: 0,
            pixels: buffer("pixels"),
        }
    }

    /// The camera of the last successful render (`None` before one).
    /// The tiles the frame was rendered with.
    pub fn tile_size(&self) -> TileSize {
        self.tile_size
    }

    /// The camera of the last successful render of one pose (`None` before
    /// one, and after a batch, whose views [`Self::view_camera`] gives).
    pub fn camera(&self) -> Option<&Camera> {
        self.camera.as_ref().filter(|_| self.views == 1)
    }

    /// The camera every view of the last render (of one pose or a batch)
    /// was rendered with.
    pub fn view_camera(&self) -> Option<&Camera> {
        self.camera.as_ref()
    }

    /// Poses of the last render.
    pub fn views(&self) -> u32 {
        self.views
    }

    /// [width, height] of the last render's whole image: one view's camera,
    /// or a batch's views as bands of whole tile rows one below the other
    /// (view b's first row is b · [`Self::view_band_rows`]; the rows below a
    /// view's camera in its band are padding). `None` before a render. Image
    /// gradients for the backward have this size.
    pub fn image_size(&self) -> Option<[u32; 2]> {
        let camera = self.camera.as_ref()?;
        Some([camera.width, self.view_band_rows() * self.views])
    }

    /// Pixel rows from one view's first row to the next one's.
    pub fn view_band_rows(&self) -> u32 {
        match self.camera {
            Some(camera) if self.views > 1 => self.tile_size.tiles(camera.width, camera.height)[1] * self.tile_size.pixels(),
            Some(camera) => camera.height,
            None => 0,
        }
    }

    /// Where view `view`'s pixels start in the whole image (row-major, its
    /// band's first row).
    pub fn view_first_pixel(&self, view: u32) -> u32 {
        view * self.view_band_rows() * self.camera.map_or(0, |camera| camera.width)
    }

    /// Each view's pose, `ViewPose` in `shaders/render_common.wgsl`.
    pub(crate) fn view_poses(&self) -> &wgpu::Buffer {
        self.view_poses.buffer()
    }

    pub fn num_gaussians(&self) -> u32 {
        self.num_gaussians
    }

    /// Length of the sorted (tile, Gaussian) list.
    pub fn num_intersections(&self) -> u32 {
        self.num_intersections
    }

    /// `Projected` per Gaussian, in model order.
    pub fn projected(&self) -> &wgpu::Buffer {
        self.projected.buffer()
    }

    /// Gaussian index of each tile-list entry, sorted by tile, then (depth, index).
    pub fn intersection_ids(&self) -> &wgpu::Buffer {
        self.isect_ids.buffer()
    }

    /// Tile id of each entry of [`Self::intersection_ids`] (ascending; after
    /// a batch, each view's tile key: `view_tile_shift` in render_common.wgsl).
    pub fn intersection_tiles(&self) -> &wgpu::Buffer {
        self.isect_tiles.buffer()
    }

    /// (start, end) per tile (row-major) into the intersection list, as u32 pairs.
    pub fn tile_ranges(&self) -> &wgpu::Buffer {
        self.tile_ranges.buffer()
    }

    /// The per-pixel results, `Pixel` in `shaders/render_common.wgsl`.
    pub fn pixels(&self) -> &wgpu::Buffer {
        self.pixels.buffer()
    }

    /// The indirect arguments of backward chunk 0 (chunk c follows at 12·c
    /// bytes) and how many backward chunks have arguments.
    pub(crate) fn backward_chunk_args(&self) -> (&wgpu::Buffer, u64, u32) {
        (self.chunk_args.buffer(), DISPATCH_ARGS_BYTES * u64::from(self.forward_chunks), self.backward_chunks)
    }

    /// The workgroups each rasterizer chunk of the last render gets, the
    /// forward's and the backward's (see [`chunk_workgroups`]).
    pub fn read_chunk_workgroups(&self, ctx: &GpuContext) -> Result<(Vec<[u32; 3]>, Vec<[u32; 3]>)> {
        let count = u64::from(3 * (self.forward_chunks + self.backward_chunks));
        let args: Vec<u32> = read_back(ctx, &[Span { buffer: self.chunk_args.buffer(), first: 0, count }])?;
        let mut triples: Vec<[u32; 3]> = args.chunks_exact(3).map(|a| [a[0], a[1], a[2]]).collect();
        let backward = triples.split_off(self.forward_chunks as usize);
        Ok((triples, backward))
    }

    /// The `Frame` uniforms of the last render (pose, camera, settings), for
    /// the backward pass.
    pub(crate) fn uniforms(&self) -> &wgpu::Buffer {
        &self.frame_uniforms
    }

    /// Copies the images to the host.
    pub fn read(&self, ctx: &GpuContext) -> Result<RenderOutput> {
        let camera = self.rendered()?;
        read_pixels(ctx, self.pixels.buffer(), camera.width, camera.height)
    }

    /// Copies each view's images to the host, in the order of the poses
    /// (one for a single render).
    pub fn read_views(&self, ctx: &GpuContext) -> Result<Vec<RenderOutput>> {
        let camera = self.finished()?;
        let (width, height) = (camera.width, camera.height);
        let count = u64::from(width * height);
        let spans: Vec<Span> =
            (0..self.views).map(|b| Span { buffer: self.pixels.buffer(), first: u64::from(self.view_first_pixel(b)), count }).collect();
        let pixels: Vec<Pixel> = read_back(ctx, &spans)?;
        Ok(pixels.chunks_exact(count as usize).map(|view| render_output(width, height, view)).collect())
    }

    /// Copies the projected Gaussians to the host, in model order.
    pub fn read_projected(&self, ctx: &GpuContext) -> Result<Vec<Projected>> {
        self.rendered()?;
        read_back(ctx, &[Span { buffer: self.projected.buffer(), first: 0, count: u64::from(self.num_gaussians) }])
    }

    /// Copies each tile's list of Gaussian indices to the host (row-major tiles).
    pub fn read_tile_lists(&self, ctx: &GpuContext) -> Result<Vec<Vec<u32>>> {
        let camera = self.rendered()?;
        let [tiles_x, tiles_y] = self.tile_size.tiles(camera.width, camera.height);
        let num_tiles = u64::from(tiles_x * tiles_y);
        let ranges: Vec<u32> = read_back(ctx, &[Span { buffer: self.tile_ranges.buffer(), first: 0, count: 2 * num_tiles }])?;
        let ids: Vec<u32> =
            read_back(ctx, &[Span { buffer: self.isect_ids.buffer(), first: 0, count: u64::from(self.num_intersections) }])?;
        Ok(ranges.chunks_exact(2).map(|r| ids.get(r[0] as usize..r[1] as usize).unwrap_or_default().to_vec()).collect())
    }

    /// Overwrites every buffer of the frame with NaN bit patterns, so that
    /// tests catch kernels that rely on freshly allocated (zeroed) memory.
    pub fn fill_with_garbage(&self, ctx: &GpuContext) {
        for buffer in [
            &self.projected,
            &self.depth_keys,
            &self.depth_ids,
            &self.tile_counts,
            &self.tile_offsets,
            &self.isect_tiles,
            &self.isect_ids,
            &self.tile_ranges,
            &self.pixels,
        ] {
            let b = buffer.buffer();
            ctx.queue.write_buffer(b, 0, &vec![0xff; b.size() as usize]);
        }
    }

    /// The view camera of a finished render, of one pose or several.
    fn finished(&self) -> Result<&Camera> {
        self.camera.as_ref().ok_or_else(|| RenderError::InvalidSettings("the frame holds no finished render".into()))
    }

    /// The camera of a finished render of one pose.
    fn rendered(&self) -> Result<&Camera> {
        let camera = self.finished()?;
        if self.views != 1 {
            return Err(RenderError::InvalidSettings(format!("the frame holds {} views: read them with read_views", self.views)));
        }
        Ok(camera)
    }
}

/// Checks the host-side inputs and packs the per-frame constants.
fn frame_uniforms(
    model: &GpuModel,
    cam_from_obj: &Se3,
    camera: &Camera,
    settings: &RenderSettings,
    tile_size: TileSize,
) -> Result<FrameUniforms> {
    if camera.width == 0 || camera.height == 0 {
        return Err(RenderError::EmptyCamera { width: camera.width, height: camera.height });
    }
    let k = camera.intrinsics;
    if ![k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) || k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(RenderError::InvalidIntrinsics(format!("fx={} fy={} cx={} cy={}", k.fx, k.fy, k.cx, k.cy)));
    }
    if !(settings.near.is_finite() && settings.near > 0.0) {
        return Err(RenderError::InvalidSettings(format!("near must be finite and > 0, got {}", settings.near)));
    }
    if !settings.background.iter().all(|v| v.is_finite()) {
        return Err(RenderError::InvalidSettings(format!("background {:?} must be finite", settings.background)));
    }
    let low_pass = splat::render_settings::low_pass(settings.pixel_scale).map_err(RenderError::InvalidSettings)?;
    // An empty model draws nothing; the unit box keeps the uniforms finite.
    let (nocs_min, nocs_max) = settings.nocs_box.or(model.bounds()).unwrap_or(([0.0; 3], [1.0; 3]));
    if !nocs_min.iter().chain(&nocs_max).all(|v| v.is_finite()) || (0..3).any(|a| nocs_max[a] < nocs_min[a]) {
        return Err(RenderError::InvalidSettings(format!(
            "nocs_box must be finite with max ≥ min, got {nocs_min:?}..{nocs_max:?}"
        )));
    }
    let sh_degree = settings.sh_degree.unwrap_or(model.sh_degree()).min(model.sh_degree());
    let tiles = tile_size.tiles(camera.width, camera.height);
    // Pixel indices are u32 on the GPU.
    if u64::from(camera.width) * u64::from(camera.height) > u64::from(u32::MAX) {
        return Err(RenderError::InvalidSettings(format!("camera {}x{} has too many pixels", camera.width, camera.height)));
    }
    let pose = view_pose(model, cam_from_obj, settings)?;
    let vec4 = |v: [f32; 3]| [v[0], v[1], v[2], 0.0];
    Ok(FrameUniforms {
        rot_rows: pose.rot_rows,
        translation: pose.translation,
        cam_center_obj: pose.cam_center_obj,
        nocs_min: vec4(nocs_min),
        nocs_max: vec4(nocs_max),
        background: vec4(settings.background),
        focal: [k.fx as f32, k.fy as f32],
        principal: [k.cx as f32, k.cy as f32],
        image_size: [camera.width, camera.height],
        tile_count: tiles,
        num_gaussians: model.len(),
        sh_coeffs: splat::model::sh_coeffs_for_degree(model.sh_degree()) as u32,
        sh_degree,
        near: settings.near as f32,
        low_pass_native: low_pass.native.map(|v| v as f32),
        low_pass_total: low_pass.total.map(|v| v as f32),
        depth_key_base: pose.depth_key_base,
        depth_key_max: pose.depth_key_max,
        views: 1,
        view_height: camera.height,
    })
}

/// One view's pose as the projection reads it (`settings.near` checked).
fn view_pose(model: &GpuModel, cam_from_obj: &Se3, settings: &RenderSettings) -> Result<ViewPose> {
    let r = cam_from_obj.rotation.matrix();
    let t = cam_from_obj.translation;
    if !r.iter().chain(t.iter()).all(|v| v.is_finite()) {
        return Err(RenderError::NonFinitePose);
    }
    let (depth_key_base, depth_key_max) = depth_key_range(model.bounds(), cam_from_obj, settings.near);
    let cam_center_obj = -(r.transpose() * t);
    let row = |i: usize| [r[(i, 0)] as f32, r[(i, 1)] as f32, r[(i, 2)] as f32, 0.0];
    Ok(ViewPose {
        rot_rows: [row(0), row(1), row(2)],
        translation: [t.x as f32, t.y as f32, t.z as f32, 0.0],
        cam_center_obj: [cam_center_obj.x as f32, cam_center_obj.y as f32, cam_center_obj.z as f32, 0.0],
        depth_key_base,
        depth_key_max,
        view_key: 0,
        _pad: 0,
    })
}

/// The depth sort's keys are the f32 bits of a visible Gaussian's camera z
/// (positive floats order like their bits) minus `base`, the bits of a
/// lower bound of every mean's depth, clamped to `max`: the same order in
/// fewer bits, so fewer radix passes (6 instead of 8 for an object 20 cm
/// across at 60 cm). `max + 1` is below the culled key's low bits.
fn depth_key_range(bounds: Option<([f32; 3], [f32; 3])>, cam_from_obj: &Se3, near: f64) -> (u32, u32) {
    let Some((lo, hi)) = bounds else {
        return (0, u32::MAX - 1);
    };
    let r = cam_from_obj.rotation.matrix();
    let row = r.row(2);
    let (mut z_min, mut z_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for corner in 0..8 {
        let c = [0, 1, 2].map(|a| f64::from(if corner >> a & 1 == 0 { lo[a] } else { hi[a] }));
        let z = row[0] * c[0] + row[1] * c[1] + row[2] * c[2] + cam_from_obj.translation.z;
        z_min = z_min.min(z);
        z_max = z_max.max(z);
    }
    // The GPU's f32 transform is off by a few ulps of the model's extent and distance.
    let margin = 1e-5 * (z_max.abs() + z_min.abs() + hi.iter().chain(&lo).map(|v| f64::from(v.abs())).sum::<f64>());
    let z_lo = (z_min - margin).max(near);
    let z_hi = z_max + margin;
    if !z_hi.is_finite() {
        return (0, u32::MAX - 1);
    }
    if z_hi <= z_lo {
        // Every mean is culled (behind the near plane): one bit will do.
        return (0, 0);
    }
    let base = (z_lo as f32).to_bits();
    let span = (z_hi as f32).to_bits().saturating_sub(base);
    // All-ones in the sorted bits is the culled key.
    let bits = (u32::BITS - (span + 1).leading_zeros()).min(32);
    let max = if bits == 32 { u32::MAX - 1 } else { (1u32 << bits) - 2 };
    (base, max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lie::{So3, Vector3};

    /// The key the projection kernel computes, on the host.
    fn key(z: f32, (base, max): (u32, u32)) -> u32 {
        (z.to_bits().max(base) - base).min(max)
    }

    #[test]
    fn depth_keys_keep_the_order_of_every_depth_in_the_box() {
        let bounds = ([-0.1f32, -0.08, -0.05], [0.1f32, 0.08, 0.05]);
        for (k, distance) in [0.3, 0.6, 2.0].into_iter().enumerate() {
            let rotation = So3::from_quaternion(0.9, 0.2 * k as f64, -0.3, 0.1).expect("rotation");
            let pose = Se3::new(rotation, Vector3::new(0.02, -0.01, distance));
            let range = depth_key_range(Some(bounds), &pose, 0.01);
            let bits = u32::BITS - (range.1 + 1).leading_zeros();
            assert!(bits <= 24, "{bits} key bits at {distance} m");
            // Depths of points in the box, sorted: their keys must be strictly
            // increasing and below the culled key's low bits.
            let mut depths: Vec<f32> = (0..2000)
                .map(|i| {
                    let t = |a: usize, s: f64| f64::from(bounds.0[a]) + (f64::from(bounds.1[a] - bounds.0[a])) * ((i as f64 * s).fract());
                    let p = pose.transform(&Vector3::new(t(0, 0.618), t(1, 0.414), t(2, 0.732)));
                    p.z as f32
                })
                .collect();
            depths.sort_by(f32::total_cmp);
            depths.dedup();
            let keys: Vec<u32> = depths.iter().map(|&z| key(z, range)).collect();
            assert!(keys.windows(2).all(|w| w[0] < w[1]), "order lost at {distance} m");
            assert!(keys.last().is_some_and(|&k| k < (1 << bits) - 1), "a key reaches the culled key");
        }
        assert_eq!(depth_key_range(None, &Se3::identity(), 0.01), (0, u32::MAX - 1));
        // Wholly behind the near plane, nothing is visible: one bit, so that a
        // batch of views keeps the bits for the others.
        let behind = Se3::new(So3::identity(), Vector3::new(0.0, 0.0, -1.0));
        assert_eq!(depth_key_range(Some(bounds), &behind, 0.01), (0, 0));
    }
}
