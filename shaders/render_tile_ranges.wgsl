// Per-tile ranges of the intersection list sorted by tile id.
// Inputs:  isect_tiles[k] sorted ascending, num_intersections.
// Outputs: tile_ranges[2t], tile_ranges[2t + 1] = start, end in the sorted list; tiles without
//          intersections keep what the host cleared them to, (0, 0).
// Dispatch: linear over intersections, 256 threads per workgroup (see linear_index).

struct Count {
    num_intersections: u32,
}

@group(0) @binding(0) var<storage, read> count: Count;
@group(0) @binding(1) var<storage, read> isect_tiles: array<u32>;
@group(0) @binding(2) var<storage, read_write> tile_ranges: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let k = linear_index(gid, nwg);
    let n = count.num_intersections;
    if k >= n {
        return;
    }
    let tile = isect_tiles[k];
    if k == 0u || isect_tiles[k - 1u] != tile {
        tile_ranges[2u * tile] = k;
    }
    if k + 1u == n || isect_tiles[k + 1u] != tile {
        tile_ranges[2u * tile + 1u] = k + 1u;
    }
}
