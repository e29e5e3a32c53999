// scan_add: multi-level exclusive scan, the down-sweep step of one level.
// Inputs:   level (n); data[0..n] scanned within blocks by scan_block;
//           block_sums[0..ceil(n / SCAN_BLOCK_SIZE)] = exclusive scan of the
//           block totals (the level above, already complete).
// Outputs:  data[i] += block_sums[i / SCAN_BLOCK_SIZE]: the exclusive scan of
//           the whole level.
// Dispatch: one workgroup of WORKGROUP_SIZE per block, 2D grid (workgroup_index).

@group(0) @binding(0) var<storage, read> scan_level: ScanLevel;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read> block_sums: array<u32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(
    @builtin(workgroup_id) workgroup: vec3<u32>,
    @builtin(num_workgroups) grid: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let block = workgroup_index(workgroup, grid);
    if block >= scan_block_count(scan_level.n) {
        return;
    }
    let offset = block_sums[block];
    let first = block * SCAN_BLOCK_SIZE + local;
    for (var i = 0u; i < SCAN_ITEMS_PER_THREAD; i++) {
        let index = first + i * WORKGROUP_SIZE;
        if index < scan_level.n {
            data[index] += offset;
        }
    }
}
