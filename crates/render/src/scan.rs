//! GPU exclusive prefix sum over u32.
//!
//! A multi-level block scan: `scan_block` scans blocks of 1024 elements in
//! place and writes each block's total to the level above; the
//! levels shrink by that factor until one block remains, whose total is the
//! total of everything. `scan_add` then walks back down, adding each block's
//! scanned total to its elements. Every kernel invocation loops a fixed number
//! of times whatever `n` is (lavapipe silently cuts loops after 65,535
//! iterations), and workgroups are laid out on a 2D grid so `n` is bounded only
//! by the storage-binding size.
//!
//! This module also holds the small helpers the radix sort shares with it
//! (pipeline creation, the 2D grid, buffer checks).

use wgpu::util::DeviceExt;

/// Must match `SCAN_BLOCK_SIZE` in `shaders/sort_common.wgsl`.
const SCAN_BLOCK_SIZE: u32 = 1024;
/// Bytes per u32 element on the GPU.
const ELEMENT_BYTES: u64 = 4;

const SCAN_BLOCK_WGSL: &str = concat!(
    include_str!("../../../shaders/sort_common.wgsl"),
    include_str!("../../../shaders/scan_block.wgsl")
);
const SCAN_ADD_WGSL: &str = concat!(
    include_str!("../../../shaders/sort_common.wgsl"),
    include_str!("../../../shaders/scan_add.wgsl")
);

/// Every scan kernel: (name, full WGSL source as compiled).
pub(crate) const SHADERS: &[(&str, &str)] =
    &[("scan_block", SCAN_BLOCK_WGSL), ("scan_add", SCAN_ADD_WGSL)];

/// The scan kernels as (name, WGSL source), for validation tests.
pub fn shader_sources() -> &'static [(&'static str, &'static str)] {
    SHADERS
}

/// A caller's buffer that cannot serve a GPU primitive.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BufferError {
    #[error("the {name} buffer holds {size} bytes but needs at least {needed}")]
    TooSmall {
        name: &'static str,
        size: u64,
        needed: u64,
    },
    #[error("the {name} buffer lacks the usages {missing:?}")]
    MissingUsage {
        name: &'static str,
        missing: wgpu::BufferUsages,
    },
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScanError {
    #[error("cannot scan {n} elements: this device binds at most {max} (n + 1 for the total)")]
    TooManyElements { n: u32, max: u32 },
    #[error(transparent)]
    Buffer(#[from] BufferError),
}

/// `ScanLevel` in `shaders/sort_common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ScanLevelParams {
    n: u32,
}

/// Exclusive prefix sum of u32 (wrapping), recorded into a caller's encoder.
///
/// Keeps one scratch buffer per level above the first and reuses it across
/// calls, growing it when `n` grows. Use it with the device it was made on.
pub struct ExclusiveScan {
    block_pipeline: wgpu::ComputePipeline,
    add_pipeline: wgpu::ComputePipeline,
    /// `level_sums[j]` holds the block totals of level j (level 0 is the
    /// caller's data), scanned in place as level j + 1.
    level_sums: Vec<wgpu::Buffer>,
    grid: DispatchGrid,
    max_elements: u32,
}

impl ExclusiveScan {
    pub fn new(device: &wgpu::Device) -> Self {
        let grid = DispatchGrid::new(device);
        Self {
            block_pipeline: compute_pipeline(device, "scan_block", SCAN_BLOCK_WGSL),
            add_pipeline: compute_pipeline(device, "scan_add", SCAN_ADD_WGSL),
            level_sums: Vec::new(),
            grid,
            // The output holds n + 1 elements.
            max_elements: max_bound_elements(device)
                .min(grid.max_elements(SCAN_BLOCK_SIZE))
                .saturating_sub(1),
        }
    }

    /// The largest `n` this device can scan.
    pub fn max_elements(&self) -> u32 {
        self.max_elements
    }

    /// Records `output[i] = input[0] + … + input[i - 1]` for `i` in `0..=n`, so
    /// `output[n]` is the total: copy those 4 bytes (offset `4 * n`) to read it.
    /// `input` may be `output` (in place). With `n = 0` it only sets
    /// `output[0] = 0`.
    ///
    /// Needs `input`: `4 * n` bytes, `COPY_SRC` (unless it is `output`);
    /// `output`: `4 * (n + 1)` bytes, `STORAGE | COPY_DST`.
    pub fn record(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        input: &wgpu::Buffer,
        output: &wgpu::Buffer,
        n: u32,
    ) -> Result<(), ScanError> {
        if n > self.max_elements {
            return Err(ScanError::TooManyElements {
                n,
                max: self.max_elements,
            });
        }
        let data_bytes = u64::from(n) * ELEMENT_BYTES;
        check_buffer(
            "output",
            output,
            data_bytes + ELEMENT_BYTES,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        )?;
        if n == 0 {
            encoder.clear_buffer(output, 0, Some(ELEMENT_BYTES));
            return Ok(());
        }
        if input != output {
            check_buffer("input", input, data_bytes, wgpu::BufferUsages::COPY_SRC)?;
            encoder.copy_buffer_to_buffer(input, 0, output, 0, data_bytes);
        }
        let total = {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("exclusive scan"),
                timestamp_writes: crate::profile::pass("exclusive scan"),
            });
            self.encode_in_place(device, &mut pass, output, n)
        };
        encoder.copy_buffer_to_buffer(&total, 0, output, data_bytes, ELEMENT_BYTES);
        Ok(())
    }

    /// Records the scan of `data[0..n]` in place into `pass`, for a caller that
    /// has checked `n` (1 ≤ n ≤ max_elements) and `data`. Returns the scratch
    /// buffer whose first element will hold the total.
    pub(crate) fn encode_in_place(
        &mut self,
        device: &wgpu::Device,
        pass: &mut wgpu::ComputePass<'_>,
        data: &wgpu::Buffer,
        n: u32,
    ) -> wgpu::Buffer {
        // lengths[0] = n, lengths[j + 1] = blocks of level j, down to one total.
        let mut lengths = vec![n];
        let mut len = n;
        while len > 1 || lengths.len() == 1 {
            len = len.div_ceil(SCAN_BLOCK_SIZE);
            lengths.push(len);
        }
        self.reserve_levels(device, &lengths[1..]);

        let levels: Vec<ScanLevelBindings> = (0..lengths.len() - 1)
            .map(|j| {
                let level_data = if j == 0 {
                    data
                } else {
                    &self.level_sums[j - 1]
                };
                ScanLevelBindings::new(
                    device,
                    (&self.block_pipeline, &self.add_pipeline),
                    level_data,
                    &self.level_sums[j],
                    lengths[j],
                )
            })
            .collect();

        pass.set_pipeline(&self.block_pipeline);
        for level in &levels {
            pass.set_bind_group(0, &level.block, &[]);
            self.grid.dispatch(pass, level.blocks);
        }
        // The top level is a single block: it is already complete.
        pass.set_pipeline(&self.add_pipeline);
        for level in levels.iter().rev().skip(1) {
            pass.set_bind_group(0, &level.add, &[]);
            self.grid.dispatch(pass, level.blocks);
        }
        self.level_sums[lengths.len() - 2].clone()
    }

    fn reserve_levels(&mut self, device: &wgpu::Device, lengths: &[u32]) {
        for (j, &len) in lengths.iter().enumerate() {
            let bytes = u64::from(len) * ELEMENT_BYTES;
            if self.level_sums.get(j).is_some_and(|b| b.size() >= bytes) {
                continue;
            }
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("scan level sums"),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            if j < self.level_sums.len() {
                self.level_sums[j] = buffer;
            } else {
                self.level_sums.push(buffer);
            }
        }
    }
}

/// The bind groups of one scan level.
struct ScanLevelBindings {
    block: wgpu::BindGroup,
    add: wgpu::BindGroup,
    blocks: u32,
}

impl ScanLevelBindings {
    fn new(
        device: &wgpu::Device,
        (block_pipeline, add_pipeline): (&wgpu::ComputePipeline, &wgpu::ComputePipeline),
        data: &wgpu::Buffer,
        sums: &wgpu::Buffer,
        n: u32,
    ) -> Self {
        let blocks = n.div_ceil(SCAN_BLOCK_SIZE);
        let params = params_buffer(device, "scan level", &ScanLevelParams { n });
        let bind = |pipeline: &wgpu::ComputePipeline| {
            bind_group(
                device,
                pipeline,
                [
                    params.as_entire_binding(),
                    elements(data, n),
                    elements(sums, blocks),
                ],
            )
        };
        Self {
            block: bind(block_pipeline),
            add: bind(add_pipeline),
            blocks,
        }
    }
}

/// Folds a workgroup count into a 2D grid within the device's per-dimension
/// limit; the kernels unfold it with `workgroup_index` (sort_common.wgsl).
#[derive(Clone, Copy)]
pub(crate) struct DispatchGrid {
    max_per_dimension: u32,
}

impl DispatchGrid {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        Self {
            max_per_dimension: device.limits().max_compute_workgroups_per_dimension,
        }
    }

    /// The most elements a dispatch of one workgroup per `block_size`
    /// elements can cover.
    pub(crate) fn max_elements(self, block_size: u32) -> u32 {
        let workgroups = u64::from(self.max_per_dimension).pow(2);
        u32::try_from(workgroups * u64::from(block_size)).unwrap_or(u32::MAX)
    }

    /// The (x, y) grid with x · y ≥ `workgroups` and as few spare workgroups
    /// as the limit allows; `workgroups` must be within
    /// [`Self::max_elements`]' bound.
    pub(crate) fn shape(self, workgroups: u32) -> (u32, u32) {
        let x = workgroups.min(self.max_per_dimension);
        (x, workgroups.div_ceil(x.max(1)))
    }

    pub(crate) fn dispatch(self, pass: &mut wgpu::ComputePass<'_>, workgroups: u32) {
        self.dispatch_layers(pass, workgroups, 1);
    }

    /// [`Self::dispatch`] `layers` times over, layer z = workgroup id z.
    pub(crate) fn dispatch_layers(self, pass: &mut wgpu::ComputePass<'_>, workgroups: u32, layers: u32) {
        let (x, y) = self.shape(workgroups);
        pass.dispatch_workgroups(x, y, layers);
    }
}

/// The most u32 elements one storage binding (and buffer) of this device holds.
pub(crate) fn max_bound_elements(device: &wgpu::Device) -> u32 {
    let limits = device.limits();
    let bytes = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size);
    u32::try_from(bytes / ELEMENT_BYTES).unwrap_or(u32::MAX)
}

pub(crate) fn check_buffer(
    name: &'static str,
    buffer: &wgpu::Buffer,
    needed: u64,
    usage: wgpu::BufferUsages,
) -> Result<(), BufferError> {
    if buffer.size() < needed {
        return Err(BufferError::TooSmall {
            name,
            size: buffer.size(),
            needed,
        });
    }
    let missing = usage - buffer.usage();
    if !missing.is_empty() {
        return Err(BufferError::MissingUsage { name, missing });
    }
    Ok(())
}

/// The binding of `buffer`'s first `len` (≥ 1) u32 elements, so buffers larger
/// than the binding limit still work when `len` fits it.
pub(crate) fn elements(buffer: &wgpu::Buffer, len: u32) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer,
        offset: 0,
        size: wgpu::BufferSize::new(u64::from(len) * ELEMENT_BYTES),
    })
}

/// A fresh parameter buffer per dispatch: `queue.write_buffer` would land
/// before the whole submission, so two recordings in one encoder would share
/// it.
///
/// Kernel parameters are read-only storage, not uniform buffers: Mesa's
/// lavapipe (22.x) inlines uniform values that reach an `if` or a loop bound
/// into the shader and recompiles it with LLVM at every dispatch, which took
/// more than half of a refiner iteration's time there. Storage loads are
/// never inlined; on hardware GPUs the difference is a few cached loads.
pub fn params_buffer<T: bytemuck::Pod>(device: &wgpu::Device, label: &str, params: &T) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::bytes_of(params),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

/// A bind group for group 0 of `pipeline`, binding `resources` in order.
pub(crate) fn bind_group<'a>(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    resources: impl IntoIterator<Item = wgpu::BindingResource<'a>>,
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'a>> = resources
        .into_iter()
        .zip(0..)
        .map(|(resource, binding)| wgpu::BindGroupEntry { binding, resource })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_size_matches_the_shaders() {
        assert!(
            SCAN_BLOCK_WGSL.contains(&format!("const SCAN_BLOCK_SIZE: u32 = {SCAN_BLOCK_SIZE}u;"))
        );
    }

    #[test]
    fn grid_folds_into_the_limit() {
        let grid = DispatchGrid {
            max_per_dimension: 65_535,
        };
        assert_eq!(grid.shape(1), (1, 1));
        assert_eq!(grid.shape(65_535), (65_535, 1));
        assert_eq!(grid.shape(65_536), (65_535, 2));
        let small = DispatchGrid {
            max_per_dimension: 10,
        };
        assert_eq!(small.shape(98), (10, 10));
        assert_eq!(small.max_elements(1024), 102_400);
    }
}
