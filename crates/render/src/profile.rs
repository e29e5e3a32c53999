//! GPU time per compute pass, to find where a render's time goes.
//!
//! Off unless `GS2POSE_GPU_PROFILE` is set when the [`GpuContext`] is made
//! and the adapter has timestamp queries: then every compute pass the crate
//! records writes a timestamp at its start and end, and [`take`] returns the
//! totals per pass label since the last call. The state is global because
//! passes are recorded deep inside the sort, the scan and the loss, which see
//! only a device; a profile is a diagnostic of one process, not a result.
//!
//! ```text
//! GS2POSE_GPU_PROFILE=1 WGPU_BACKEND=vulkan cargo run --release -p benches --example profile_refine
//! ```

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, OnceLock};

use crate::buffers::{read_back, Span};
use crate::context::GpuContext;
use crate::error::Result;

/// Timestamps recorded between two [`take`]s at most (two per pass); passes
/// beyond go untimed.
const CAPACITY: u32 = 4096;

/// The environment variable that turns profiling on.
pub const ENV: &str = "GS2POSE_GPU_PROFILE";

struct Profiler {
    queries: wgpu::QuerySet,
    next: AtomicU32,
    labels: Mutex<Vec<&'static str>>,
    nanoseconds_per_tick: f64,
}

static PROFILER: OnceLock<Profiler> = OnceLock::new();

/// Whether profiling was asked for (the context then requests timestamp queries).
pub(crate) fn wanted() -> bool {
    std::env::var_os(ENV).is_some()
}

/// Starts profiling on this device (the first context made with the
/// feature wins).
pub(crate) fn start(device: &wgpu::Device, queue: &wgpu::Queue) {
    if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
        return;
    }
    let queries = device.create_query_set(&wgpu::QuerySetDescriptor {
        label: Some("pass timestamps"),
        ty: wgpu::QueryType::Timestamp,
        count: CAPACITY,
    });
    let _ = PROFILER.set(Profiler {
        queries,
        next: AtomicU32::new(0),
        labels: Mutex::new(Vec::new()),
        nanoseconds_per_tick: f64::from(queue.get_timestamp_period()),
    });
}

/// The timestamp writes of a pass labelled `label` (`None` when not profiling).
pub(crate) fn pass(label: &'static str) -> Option<wgpu::ComputePassTimestampWrites<'static>> {
    let profiler = PROFILER.get()?;
    let first = profiler.next.fetch_add(2, Ordering::Relaxed);
    if first + 2 > CAPACITY {
        return None;
    }
    profiler.labels.lock().ok()?.push(label);
    Some(wgpu::ComputePassTimestampWrites {
        query_set: &profiler.queries,
        beginning_of_pass_write_index: Some(first),
        end_of_pass_write_index: Some(first + 1),
    })
}

/// One pass label's GPU time since the last [`take`].
#[derive(Clone, Debug, PartialEq)]
pub struct PassTime {
    pub label: &'static str,
    pub passes: u32,
    pub milliseconds: f64,
}

/// The GPU time per pass label recorded since the last call (submitted work
/// only; waits for it), longest first; empty when not profiling.
pub fn take(ctx: &GpuContext) -> Result<Vec<PassTime>> {
    let Some(profiler) = PROFILER.get() else {
        return Ok(Vec::new());
    };
    let labels = profiler
        .labels
        .lock()
        .map(|mut labels| std::mem::take(&mut *labels))
        .unwrap_or_default();
    let count = profiler.next.swap(0, Ordering::Relaxed).min(CAPACITY).min(2 * labels.len() as u32);
    if count == 0 {
        return Ok(Vec::new());
    }
    let resolved = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("resolved timestamps"),
        size: 8 * u64::from(count),
        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    ctx.scoped("resolve timestamps", || {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.resolve_query_set(&profiler.queries, 0..count, &resolved, 0);
        ctx.queue.submit([encoder.finish()]);
        Ok(())
    })?;
    let ticks: Vec<u64> = read_back(
        ctx,
        &[Span {
            buffer: &resolved,
            first: 0,
            count: u64::from(count),
        }],
    )?;
    let mut totals: BTreeMap<&'static str, (u32, f64)> = BTreeMap::new();
    for (label, pair) in labels.iter().zip(ticks.chunks_exact(2)) {
        let total = totals.entry(label).or_default();
        total.0 += 1;
        total.1 += pair[1].saturating_sub(pair[0]) as f64 * profiler.nanoseconds_per_tick * 1e-6;
    }
    let mut times: Vec<PassTime> = totals
        .into_iter()
        .map(|(label, (passes, milliseconds))| PassTime {
            label,
            passes,
            milliseconds,
        })
        .collect();
    times.sort_by(|a, b| b.milliseconds.total_cmp(&a.milliseconds));
    Ok(times)
}
