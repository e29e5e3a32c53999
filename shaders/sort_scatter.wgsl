// sort_scatter: radix-sort pass, step 3 of 3 (count, scan, scatter).
// Inputs:   pass (n, shift, digit_mask); keys_in[0..n], values_in[0..n];
//           offsets = exclusive prefix sum of sort_count's `counts`, so
//           offsets[digit * blocks + block] is where the first key of `block`
//           with `digit` goes.
// Outputs:  keys_out[0..n], values_out[0..n]: the pairs ordered by digit, equal
//           digits in input order (stable).
// Dispatch: one workgroup of WORKGROUP_SIZE per block of SORT_BLOCK_SIZE keys,
//           2D grid (workgroup_index).
//
// Ranking within a block uses no subgroup operations (devices may lack them):
// thread t owns the KEYS_PER_THREAD consecutive keys starting at t *
// KEYS_PER_THREAD, counts its digits, and a workgroup prefix sum of those counts
// over threads gives each thread where its keys of each digit start. Keys are
// then placed in thread order and, within a thread, in input order: stable.

@group(0) @binding(0) var<storage, read> sort_pass_in: SortPass;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> values_out: array<u32>;

// Counts of the RADIX = 16 digits packed two per u32 as 16-bit fields: digit d
// is in word d / 2 (words 0-3 in `low`, 4-7 in `high`) at bit 16 * (d % 2). A
// block holds at most SORT_BLOCK_SIZE = 8192 keys, so no field carries into its
// neighbour, and packed counts add as plain vectors.
struct DigitCounts {
    low: vec4<u32>,
    high: vec4<u32>,
}

fn add_counts(a: DigitCounts, b: DigitCounts) -> DigitCounts {
    return DigitCounts(a.low + b.low, a.high + b.high);
}

fn sub_counts(a: DigitCounts, b: DigitCounts) -> DigitCounts {
    return DigitCounts(a.low - b.low, a.high - b.high);
}

// A count of one for `digit`, zero for the others.
fn unit_count(digit: u32) -> DigitCounts {
    let word = digit >> 1u;
    let field = 1u << ((digit & 1u) * 16u);
    let lane = select(vec4<u32>(0u), vec4<u32>(field), vec4<u32>(0u, 1u, 2u, 3u) == vec4<u32>(word & 3u));
    if word < 4u {
        return DigitCounts(lane, vec4<u32>(0u));
    }
    return DigitCounts(vec4<u32>(0u), lane);
}

fn count_of(counts: DigitCounts, digit: u32) -> u32 {
    let word = digit >> 1u;
    let words = select(counts.high, counts.low, word < 4u);
    return (words[word & 3u] >> ((digit & 1u) * 16u)) & 0xffffu;
}

var<workgroup> prefix_low: array<vec4<u32>, WORKGROUP_SIZE>;
var<workgroup> prefix_high: array<vec4<u32>, WORKGROUP_SIZE>;
var<workgroup> block_offsets: array<u32, RADIX>;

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
    let blocks = sort_block_count(sort_pass.n);
    if local < RADIX && block < blocks {
        block_offsets[local] = offsets[local * blocks + block];
    }

    let first = block * SORT_BLOCK_SIZE + local * KEYS_PER_THREAD;
    var own = DigitCounts(vec4<u32>(0u), vec4<u32>(0u));
    for (var i = 0u; i < KEYS_PER_THREAD; i++) {
        let index = first + i;
        if index < sort_pass.n {
            own = add_counts(own, unit_count(digit_of(keys_in[index], sort_pass)));
        }
    }

    // Inclusive prefix sum over the threads (Hillis-Steele).
    prefix_low[local] = own.low;
    prefix_high[local] = own.high;
    workgroupBarrier();
    for (var stride = 1u; stride < WORKGROUP_SIZE; stride <<= 1u) {
        var sum = DigitCounts(prefix_low[local], prefix_high[local]);
        if local >= stride {
            sum = add_counts(sum, DigitCounts(prefix_low[local - stride], prefix_high[local - stride]));
        }
        workgroupBarrier();
        prefix_low[local] = sum.low;
        prefix_high[local] = sum.high;
        workgroupBarrier();
    }

    // Rank within the block of this thread's next key of each digit.
    var rank = sub_counts(DigitCounts(prefix_low[local], prefix_high[local]), own);
    for (var i = 0u; i < KEYS_PER_THREAD; i++) {
        let index = first + i;
        if index < sort_pass.n {
            let key = keys_in[index];
            let digit = digit_of(key, sort_pass);
            let destination = block_offsets[digit] + count_of(rank, digit);
            keys_out[destination] = key;
            values_out[destination] = values_in[index];
            rank = add_counts(rank, unit_count(digit));
        }
    }
}
