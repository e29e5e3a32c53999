// loss_reduce: one level of a sum over each of a stack of planes, in a fixed
// order (8 consecutive values per thread, then a tree over the workgroup), so
// that the same input always gives the same bits.
// Inputs:   reduce (plane length, strides, output offset); input: planes of
//           `len` values, plane j at [j·in_stride, j·in_stride + len).
// Outputs:  output[out_offset + j·out_stride + b] = the sum of block b
//           (REDUCE_BLOCK consecutive values) of plane j.
// Dispatch: (ceil(len / REDUCE_BLOCK) folded into a 2D grid, planes)
//           workgroups of 256 threads; workgroup z = plane.

struct Reduce {
    len: u32,
    in_stride: u32,
    out_stride: u32,
    out_offset: u32,
}

const REDUCE_THREADS: u32 = 256u;
const REDUCE_ITEMS_PER_THREAD: u32 = 8u;
const REDUCE_BLOCK: u32 = 2048u;

@group(0) @binding(0) var<storage, read> reduce: Reduce;
@group(0) @binding(1) var<storage, read> input: array<f32>;
@group(0) @binding(2) var<storage, read_write> output: array<f32>;

var<workgroup> thread_sums: array<f32, REDUCE_THREADS>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) workgroup: vec3<u32>,
    @builtin(num_workgroups) grid: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let block = workgroup.x + workgroup.y * grid.x;
    // Spare workgroups of the 2D grid (uniform per workgroup, so no thread
    // misses a barrier below).
    if block * REDUCE_BLOCK >= reduce.len {
        return;
    }
    let base = workgroup.z * reduce.in_stride;
    let first = block * REDUCE_BLOCK + local * REDUCE_ITEMS_PER_THREAD;
    var sum = 0.0;
    for (var i = 0u; i < REDUCE_ITEMS_PER_THREAD; i++) {
        if first + i < reduce.len {
            sum += input[base + first + i];
        }
    }
    thread_sums[local] = sum;
    for (var stride = REDUCE_THREADS / 2u; stride > 0u; stride >>= 1u) {
        workgroupBarrier();
        if local < stride {
            thread_sums[local] += thread_sums[local + stride];
        }
    }
    if local == 0u {
        output[reduce.out_offset + workgroup.z * reduce.out_stride + block] = thread_sums[0];
    }
}
