// sort_count: radix-sort pass, step 1 of 3 (count, scan, scatter).
// Inputs:   pass (n, shift, digit_mask); keys[0..n].
// Outputs:  counts[digit * blocks + block] = number of keys in `block` whose digit
//           is `digit`, for every digit < RADIX and block < blocks =
//           ceil(n / SORT_BLOCK_SIZE); every entry is written, none is read.
// Dispatch: one workgroup of WORKGROUP_SIZE per block, 2D grid (workgroup_index).

@group(0) @binding(0) var<storage, read> sort_pass_in: SortPass;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> counts: array<u32>;

var<workgroup> histogram: array<atomic<u32>, RADIX>;

// Read once into a private copy: on CPU back-ends (lavapipe) every storage
// load is a gather, repeated at each use (digit_of runs once per key).
var<private> sort_pass: SortPass;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(
    @builtin(workgroup_id) workgroup: vec3<u32>,
    @builtin(num_workgroups) grid: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    sort_pass = sort_pass_in;
    let block = workgroup_index(workgroup, grid);
    if local < RADIX {
        atomicStore(&histogram[local], 0u);
    }
    workgroupBarrier();

    // Which thread counts which key does not matter here, so reads are strided
    // by WORKGROUP_SIZE (coalesced).
    let first = block * SORT_BLOCK_SIZE + local;
    for (var i = 0u; i < KEYS_PER_THREAD; i++) {
        let index = first + i * WORKGROUP_SIZE;
        if index < sort_pass.n {
            atomicAdd(&histogram[digit_of(keys[index], sort_pass)], 1u);
        }
    }
    workgroupBarrier();

    let blocks = sort_block_count(sort_pass.n);
    if local < RADIX && block < blocks {
        counts[local * blocks + block] = atomicLoad(&histogram[local]);
    }
}
