//! The GPU exclusive scan against the CPU (run with `WGPU_BACKEND=vulkan` on
//! lavapipe).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use render::scan::{BufferError, ExclusiveScan, ScanError};

mod common;
use common::raw_device::{raw_gpu, RawGpu};

/// Records and submits one scan.
fn run_scan(gpu: &RawGpu, scan: &mut ExclusiveScan, input: &wgpu::Buffer, output: &wgpu::Buffer, n: u32) {
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    scan.record(&gpu.device, &mut encoder, input, output, n).expect("record scan");
    gpu.queue.submit([encoder.finish()]);
}

/// `output[i]` = sum of `input[..i]` for i in 0..=n: the exclusive scan and the total.
fn cpu_scan(input: &[u32]) -> Vec<u32> {
    let mut sum = 0u32;
    let mut output = Vec::with_capacity(input.len() + 1);
    for &x in input {
        output.push(sum);
        sum = sum.wrapping_add(x);
    }
    output.push(sum);
    output
}

/// Random counts like per-Gaussian tile counts.
fn counts(rng: &mut ChaCha8Rng, n: usize) -> Vec<u32> {
    (0..n).map(|_| rng.random_range(0..40)).collect()
}

/// Scans into an output filled with random words; the word after the total
/// must survive.
fn assert_scans_like_cpu(gpu: &RawGpu, scan: &mut ExclusiveScan, rng: &mut ChaCha8Rng, input: &[u32]) {
    let n = input.len();
    let garbage: Vec<u32> = (0..n + 2).map(|_| rng.random()).collect();
    let input_buffer = gpu.buffer(input);
    let output = gpu.buffer(&garbage);
    run_scan(gpu, scan, &input_buffer, &output, n as u32);
    let result = gpu.read(&output);
    let expected = cpu_scan(input);
    if let Some(i) = (0..=n).find(|&i| result[i] != expected[i]) {
        panic!(
            "n = {n}: output[{i}] = {}, expected {}",
            result[i], expected[i]
        );
    }
    assert_eq!(
        result[n + 1],
        garbage[n + 1],
        "n = {n}: wrote past the total"
    );
}

#[test]
fn random_counts_scan_at_all_sizes() {
    let gpu = raw_gpu("scan test", None);
    let mut scan = ExclusiveScan::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // Largest first: later scans run on level scratch full of stale sums.
    for n in [3_000_000, 100_000, 257, 256, 255, 1] {
        let input = counts(&mut rng, n);
        assert_scans_like_cpu(&gpu, &mut scan, &mut rng, &input);
    }
}

#[test]
fn sums_wrap_modulo_2_32() {
    let gpu = raw_gpu("scan test", None);
    let mut scan = ExclusiveScan::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let input: Vec<u32> = (0..5_000).map(|_| rng.random()).collect();
    assert_scans_like_cpu(&gpu, &mut scan, &mut rng, &input);
}

#[test]
fn folded_2d_dispatch_scans_correctly() {
    // 98 blocks on a device allowing 10 workgroups per dimension: a 10 x 10
    // grid with two spare workgroups.
    let gpu = raw_gpu("scan test", Some(10));
    let mut scan = ExclusiveScan::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let input = counts(&mut rng, 100_000);
    assert_scans_like_cpu(&gpu, &mut scan, &mut rng, &input);
}

#[test]
fn scans_in_place() {
    let gpu = raw_gpu("scan test", None);
    let mut scan = ExclusiveScan::new(&gpu.device);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut data = counts(&mut rng, 2_500);
    let expected = cpu_scan(&data);
    data.push(rng.random());
    let buffer = gpu.buffer(&data);
    run_scan(&gpu, &mut scan, &buffer, &buffer, 2_500);
    assert_eq!(gpu.read(&buffer), expected);
}

#[test]
fn empty_input_has_total_zero() {
    let gpu = raw_gpu("scan test", None);
    let mut scan = ExclusiveScan::new(&gpu.device);
    let output = gpu.buffer(&[0xdead_beef]);
    run_scan(&gpu, &mut scan, &output, &output, 0);
    assert_eq!(gpu.read(&output), [0]);
}

#[test]
fn bad_requests_are_typed_errors() {
    let gpu = raw_gpu("scan test", None);
    let mut scan = ExclusiveScan::new(&gpu.device);
    let input = gpu.buffer(&[1, 2, 3]);
    let output = gpu.buffer(&[0, 0, 0]);
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    assert_eq!(
        scan.record(&gpu.device, &mut encoder, &input, &output, 3),
        Err(ScanError::Buffer(BufferError::TooSmall {
            name: "output",
            size: 12,
            needed: 16
        }))
    );
    assert!(matches!(
        scan.record(&gpu.device, &mut encoder, &input, &output, u32::MAX),
        Err(ScanError::TooManyElements { n: u32::MAX, .. })
    ));
    let storage_only = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 16,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    assert!(matches!(
        scan.record(&gpu.device, &mut encoder, &input, &storage_only, 3),
        Err(ScanError::Buffer(BufferError::MissingUsage {
            name: "output",
            ..
        }))
    ));
}
