//! The GPU radix sort against `sort_by_key` on the CPU (run with
//! `WGPU_BACKEND=vulkan` on lavapipe), and naga validation of the sort and scan
//! kernels.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use render::sort::{RadixSorter, SortError};

mod common;
use common::raw_device::{raw_gpu, RawGpu};

/// Sorts (keys, original index) on the GPU; returns the whole key and
/// value buffers, tails included.
fn gpu_sort(gpu: &RawGpu, sorter: &mut RadixSorter, keys: &[u32], key_bits: u32, tail: &[u32]) -> (Vec<u32>, Vec<u32>) {
    let indices: Vec<u32> = (0..keys.len() as u32).collect();
    let key_buffer = gpu.buffer(&[keys, tail].concat());
    let value_buffer = gpu.buffer(&[&indices[..], tail].concat());
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    sorter
        .record(&gpu.device, &mut encoder, &key_buffer, &value_buffer, keys.len() as u32, key_bits)
        .expect("record sort");
    gpu.queue.submit([encoder.finish()]);
    (gpu.read(&key_buffer), gpu.read(&value_buffer))
}

/// The stable CPU sort: (keys, original indices) ordered by the low `key_bits`.
fn cpu_sort(keys: &[u32], key_bits: u32) -> (Vec<u32>, Vec<u32>) {
    let mask = u32::MAX.checked_shr(u32::BITS - key_bits).unwrap_or(0);
    let mut pairs: Vec<(u32, u32)> = keys.iter().copied().zip(0..).collect();
    pairs.sort_by_key(|&(key, _)| key & mask);
    pairs.into_iter().unzip()
}

fn assert_sorts_like_cpu(gpu: &RawGpu, sorter: &mut RadixSorter, keys: &[u32], key_bits: u32) {
    let mut rng = ChaCha8Rng::seed_from_u64(u64::from(key_bits) + keys.len() as u64);
    let tail: Vec<u32> = (0..64).map(|_| rng.random()).collect();
    let (gpu_keys, gpu_values) = gpu_sort(gpu, sorter, keys, key_bits, &tail);
    let (cpu_keys, cpu_values) = cpu_sort(keys, key_bits);
    let n = keys.len();
    assert!(
        gpu_keys[..n] == cpu_keys[..],
        "keys differ at n = {n}, key_bits = {key_bits}"
    );
    assert!(
        gpu_values[..n] == cpu_values[..],
        "values (stability) differ at n = {n}, key_bits = {key_bits}"
    );
    assert_eq!(gpu_keys[n..], tail[..], "key tail overwritten at n = {n}");
    assert_eq!(
        gpu_values[n..],
        tail[..],
        "value tail overwritten at n = {n}"
    );
}

/// Random full-width keys drawn from a small pool, so that equal keys are
/// common and stability is tested.
fn pooled_keys(rng: &mut ChaCha8Rng, n: usize) -> Vec<u32> {
    let pool: Vec<u32> = (0..1000).map(|_| rng.random()).collect();
    (0..n)
        .map(|_| pool[rng.random_range(0..pool.len())])
        .collect()
}

#[test]
fn random_keys_sort_stably_at_all_sizes() {
    let gpu = raw_gpu("sort test", None);
    let mut sorter = RadixSorter::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // Largest first: every later sort runs on scratch full of stale data.
    for n in [
        1_000_000, 65_537, 16_385, 16_384, 10_000, 257, 256, 255, 7, 1,
    ] {
        assert_sorts_like_cpu(&gpu, &mut sorter, &pooled_keys(&mut rng, n), 32);
    }
}

#[test]
fn narrow_keys_take_only_their_passes() {
    let gpu = raw_gpu("sort test", None);
    let mut sorter = RadixSorter::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // 13 bits: 4 passes, keys below 2^13 as tile ids are.
    let tile_ids: Vec<u32> = (0..100_000).map(|_| rng.random_range(0..1 << 13)).collect();
    assert_sorts_like_cpu(&gpu, &mut sorter, &tile_ids, 13);
    // 10 and 4 bits: an odd number of passes (the result is copied back), and
    // bits above key_bits that must not affect the order.
    let wide: Vec<u32> = (0..30_000).map(|_| rng.random()).collect();
    assert_sorts_like_cpu(&gpu, &mut sorter, &wide, 10);
    assert_sorts_like_cpu(&gpu, &mut sorter, &wide, 4);
}

#[test]
fn equal_sorted_and_reversed_keys() {
    let gpu = raw_gpu("sort test", None);
    let mut sorter = RadixSorter::new(&gpu.device);
    let n = 65_537u32;
    let equal = vec![0xdead_beef; n as usize];
    let ascending: Vec<u32> = (0..n).map(|i| i * 3).collect();
    let descending: Vec<u32> = ascending.iter().rev().copied().collect();
    for keys in [equal, ascending, descending] {
        assert_sorts_like_cpu(&gpu, &mut sorter, &keys, 32);
    }
}

#[test]
fn sixteen_million_keys_in_one_pass() {
    let gpu = raw_gpu("sort test", None);
    let mut sorter = RadixSorter::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let keys: Vec<u32> = (0..16 << 20).map(|_| rng.random()).collect();
    assert_sorts_like_cpu(&gpu, &mut sorter, &keys, 4);
}

#[test]
fn folded_2d_dispatch_sorts_correctly() {
    // 9 blocks on a device allowing 4 workgroups per dimension: a 4 x 3 grid
    // with three spare workgroups.
    let gpu = raw_gpu("sort test", Some(4));
    let mut sorter = RadixSorter::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    assert_sorts_like_cpu(&gpu, &mut sorter, &pooled_keys(&mut rng, 65_537), 32);
}

#[test]
fn empty_input_and_bad_requests() {
    let gpu = raw_gpu("sort test", None);
    let mut sorter = RadixSorter::new(&gpu.device);
    let keys = gpu.buffer(&[5, 3, 1]);
    let values = gpu.buffer(&[0, 1, 2]);
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    let mut record =
        |n, key_bits| sorter.record(&gpu.device, &mut encoder, &keys, &values, n, key_bits);

    assert_eq!(record(0, 32), Ok(()));
    assert_eq!(record(3, 0), Ok(()));
    assert_eq!(
        record(3, 33),
        Err(SortError::KeyBitsOutOfRange { key_bits: 33 })
    );
    assert!(matches!(
        record(u32::MAX, 32),
        Err(SortError::TooManyKeys { n: u32::MAX, .. })
    ));
    assert!(matches!(record(4, 32), Err(SortError::Buffer(_))));
    gpu.queue.submit([encoder.finish()]);
    assert_eq!(gpu.read(&keys), [5, 3, 1], "a no-op touched the keys");

    let read_only = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 12,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    assert!(matches!(
        sorter.record(&gpu.device, &mut encoder, &read_only, &values, 3, 32),
        Err(SortError::Buffer(render::scan::BufferError::MissingUsage {
            name: "keys",
            ..
        }))
    ));
}

#[test]
fn sort_and_scan_kernels_pass_naga_validation() {
    let kernels = render::sort::shader_sources()
        .iter()
        .chain(render::scan::shader_sources());
    let mut names = Vec::new();
    for (name, source) in kernels {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        names.push(*name);
    }
    assert_eq!(
        names,
        ["sort_count", "sort_scatter", "scan_block", "scan_add"]
    );
}
