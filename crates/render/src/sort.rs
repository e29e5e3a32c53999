//! GPU radix sort of u32 keys with u32 values.
//!
//! A stable LSD radix sort, 4 key bits per pass. Each pass is three steps:
//! `sort_count` counts the digits of every block of 8192 keys; an exclusive scan over those counts, laid out
//! digit-major (`counts[digit * blocks + block]`), turns them into the first
//! output position of each (digit, block); `sort_scatter` ranks the keys within
//! each block (stable, without subgroup operations) and writes them there.
//! Passes ping-pong between the caller's buffers and the sorter's scratch.
//!
//! Written here rather than taken from crates.io: the wgpu radix-sort crates
//! there target older wgpu releases and sorted wrongly on lavapipe.

use crate::scan::{
    bind_group, check_buffer, compute_pipeline, elements, max_bound_elements, params_buffer,
    BufferError, DispatchGrid, ExclusiveScan,
};

/// Must match `RADIX_BITS` in `shaders/sort_common.wgsl`.
const RADIX_BITS: u32 = 4;
const RADIX: u32 = 1 << RADIX_BITS;
/// Must match `SORT_BLOCK_SIZE` in `shaders/sort_common.wgsl`.
const SORT_BLOCK_SIZE: u32 = 8192;
const ELEMENT_BYTES: u64 = 4;

const SORT_COUNT_WGSL: &str = concat!(
    include_str!("../../../shaders/sort_common.wgsl"),
    include_str!("../../../shaders/sort_count.wgsl")
);
const SORT_SCATTER_WGSL: &str = concat!(
    include_str!("../../../shaders/sort_common.wgsl"),
    include_str!("../../../shaders/sort_scatter.wgsl")
);

/// Every radix-sort kernel: (name, full WGSL source as compiled). The sort
/// also runs the kernels of [`crate::scan::SHADERS`].
pub(crate) const SHADERS: &[(&str, &str)] = &[
    ("sort_count", SORT_COUNT_WGSL),
    ("sort_scatter", SORT_SCATTER_WGSL),
];

/// The radix-sort kernels as (name, WGSL source), for validation tests.
pub fn shader_sources() -> &'static [(&'static str, &'static str)] {
    SHADERS
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SortError {
    #[error("cannot sort {n} keys: this device binds at most {max}")]
    TooManyKeys { n: u32, max: u32 },
    #[error("key_bits is {key_bits}, keys have 32")]
    KeyBitsOutOfRange { key_bits: u32 },
    #[error(transparent)]
    Buffer(#[from] BufferError),
}

/// `SortPass` in `shaders/sort_common.wgsl` (padded to 16 bytes for uniforms).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SortPassParams {
    n: u32,
    shift: u32,
    digit_mask: u32,
    padding: u32,
}

/// The sorter's own ping-pong buffers and digit counts, sized for `capacity` keys.
#[derive(Clone)]
struct Scratch {
    keys: wgpu::Buffer,
    values: wgpu::Buffer,
    counts: wgpu::Buffer,
    capacity: u32,
}

/// Stable radix sort of (key, value) pairs by the low bits of the key,
/// recorded into a caller's encoder on caller-owned buffers.
///
/// Keeps its scratch (two buffers of `n` u32 and the digit counts) across
/// calls, growing it when `n` grows. Use it with the device it was made on.
pub struct RadixSorter {
    count_pipeline: wgpu::ComputePipeline,
    scatter_pipeline: wgpu::ComputePipeline,
    scan: ExclusiveScan,
    scratch: Option<Scratch>,
    grid: DispatchGrid,
    max_keys: u32,
}

impl RadixSorter {
    pub fn new(device: &wgpu::Device) -> Self {
        let grid = DispatchGrid::new(device);
        Self {
            count_pipeline: compute_pipeline(device, "sort_count", SORT_COUNT_WGSL),
            scatter_pipeline: compute_pipeline(device, "sort_scatter", SORT_SCATTER_WGSL),
            scan: ExclusiveScan::new(device),
            scratch: None,
            grid,
            max_keys: max_bound_elements(device).min(grid.max_elements(SORT_BLOCK_SIZE)),
        }
    }

    /// The largest `n` this device can sort.
    pub fn max_keys(&self) -> u32 {
        self.max_keys
    }

    /// Records the sort of `keys[0..n]`, `values[0..n]` in place by
    /// `key & (2^key_bits - 1)`, ascending; pairs with equal sort keys keep
    /// their order. Keys keep all their bits; elements past `n` are not
    /// touched. Runs ceil(key_bits / 4) passes, so a narrow key is cheaper.
    /// `n = 0` or `key_bits = 0` records nothing.
    ///
    /// Needs `keys` and `values`: `4 * n` bytes, `STORAGE | COPY_DST`.
    pub fn record(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        keys: &wgpu::Buffer,
        values: &wgpu::Buffer,
        n: u32,
        key_bits: u32,
    ) -> Result<(), SortError> {
        if key_bits > u32::BITS {
            return Err(SortError::KeyBitsOutOfRange { key_bits });
        }
        if n > self.max_keys {
            return Err(SortError::TooManyKeys {
                n,
                max: self.max_keys,
            });
        }
        let bytes = u64::from(n) * ELEMENT_BYTES;
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        check_buffer("keys", keys, bytes, usage)?;
        check_buffer("values", values, bytes, usage)?;
        if n == 0 || key_bits == 0 {
            return Ok(());
        }

        let blocks = n.div_ceil(SORT_BLOCK_SIZE);
        let digit_counts = digit_count_len(n);
        let scratch = self.reserve(device, n);
        let passes = key_bits.div_ceil(RADIX_BITS);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("radix sort"),
            timestamp_writes: crate::profile::pass("radix sort"),
        });
        for index in 0..passes {
            let shift = index * RADIX_BITS;
            let digit_bits = (key_bits - shift).min(RADIX_BITS);
            let params = params_buffer(
                device,
                "radix sort pass",
                &SortPassParams {
                    n,
                    shift,
                    digit_mask: (1 << digit_bits) - 1,
                    padding: 0,
                },
            );
            let (source, destination) = if index % 2 == 0 {
                ((keys, values), (&scratch.keys, &scratch.values))
            } else {
                ((&scratch.keys, &scratch.values), (keys, values))
            };

            pass.set_pipeline(&self.count_pipeline);
            pass.set_bind_group(
                0,
                &bind_group(
                    device,
                    &self.count_pipeline,
                    [
                        params.as_entire_binding(),
                        elements(source.0, n),
                        elements(&scratch.counts, digit_counts),
                    ],
                ),
                &[],
            );
            self.grid.dispatch(&mut pass, blocks);

            self.scan
                .encode_in_place(device, &mut pass, &scratch.counts, digit_counts);

            pass.set_pipeline(&self.scatter_pipeline);
            pass.set_bind_group(
                0,
                &bind_group(
                    device,
                    &self.scatter_pipeline,
                    [
                        params.as_entire_binding(),
                        elements(source.0, n),
                        elements(source.1, n),
                        elements(&scratch.counts, digit_counts),
                        elements(destination.0, n),
                        elements(destination.1, n),
                    ],
                ),
                &[],
            );
            self.grid.dispatch(&mut pass, blocks);
        }
        drop(pass);
        if passes % 2 == 1 {
            encoder.copy_buffer_to_buffer(&scratch.keys, 0, keys, 0, bytes);
            encoder.copy_buffer_to_buffer(&scratch.values, 0, values, 0, bytes);
        }
        Ok(())
    }

    /// Scratch for at least `n` keys, as a clone of the handles (wgpu buffers
    /// are reference-counted) so that `self.scan` stays borrowable.
    fn reserve(&mut self, device: &wgpu::Device, n: u32) -> Scratch {
        match &self.scratch {
            Some(scratch) if scratch.capacity >= n => scratch.clone(),
            _ => {
                let scratch = Scratch::new(device, n);
                self.scratch = Some(scratch.clone());
                scratch
            }
        }
    }
}

impl Scratch {
    fn new(device: &wgpu::Device, capacity: u32) -> Self {
        let buffer = |label, len: u32| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: u64::from(len) * ELEMENT_BYTES,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        Self {
            keys: buffer("radix sort keys", capacity),
            values: buffer("radix sort values", capacity),
            counts: buffer("radix sort digit counts", digit_count_len(capacity)),
            capacity,
        }
    }
}

/// Entries of the digit-count table for `n` keys: one per (digit, block).
fn digit_count_len(n: u32) -> u32 {
    RADIX * n.div_ceil(SORT_BLOCK_SIZE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_the_shaders() {
        for line in [
            format!("const RADIX_BITS: u32 = {RADIX_BITS}u;"),
            format!("const RADIX: u32 = {RADIX}u;"),
            format!("const SORT_BLOCK_SIZE: u32 = {SORT_BLOCK_SIZE}u;"),
        ] {
            assert!(SORT_SCATTER_WGSL.contains(&line), "{line} missing");
        }
    }
}
