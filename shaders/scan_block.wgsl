// scan_block: multi-level exclusive scan, the up-sweep step of one level.
// Inputs:   level (n); data[0..n].
// Outputs:  data[i] = sum of data[j] for j < i within the same block of
//           SCAN_BLOCK_SIZE elements (in place); block_sums[block] = the block's
//           total, for every block < ceil(n / SCAN_BLOCK_SIZE).
// Dispatch: one workgroup of WORKGROUP_SIZE per block, 2D grid (workgroup_index).
// Sums wrap modulo 2^32.

@group(0) @binding(0) var<storage, read> scan_level: ScanLevel;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;

var<workgroup> thread_prefix: array<u32, WORKGROUP_SIZE>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(
    @builtin(workgroup_id) workgroup: vec3<u32>,
    @builtin(num_workgroups) grid: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let block = workgroup_index(workgroup, grid);
    // Each thread scans SCAN_ITEMS_PER_THREAD consecutive elements serially;
    // the workgroup then scans the threads' totals.
    let first = block * SCAN_BLOCK_SIZE + local * SCAN_ITEMS_PER_THREAD;
    var items: array<u32, SCAN_ITEMS_PER_THREAD>;
    var total = 0u;
    for (var i = 0u; i < SCAN_ITEMS_PER_THREAD; i++) {
        let index = first + i;
        items[i] = 0u;
        if index < scan_level.n {
            items[i] = data[index];
        }
        total += items[i];
    }

    // Inclusive prefix sum over the threads (Hillis-Steele).
    thread_prefix[local] = total;
    workgroupBarrier();
    for (var stride = 1u; stride < WORKGROUP_SIZE; stride <<= 1u) {
        var sum = thread_prefix[local];
        if local >= stride {
            sum += thread_prefix[local - stride];
        }
        workgroupBarrier();
        thread_prefix[local] = sum;
        workgroupBarrier();
    }

    var running = thread_prefix[local] - total;
    for (var i = 0u; i < SCAN_ITEMS_PER_THREAD; i++) {
        let index = first + i;
        if index < scan_level.n {
            data[index] = running;
        }
        running += items[i];
    }
    if local == WORKGROUP_SIZE - 1u && block < scan_block_count(scan_level.n) {
        block_sums[block] = thread_prefix[local];
    }
}
