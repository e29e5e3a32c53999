// Per-tile ranges of the intersection list sorted by tile.
// Inputs:  isect_tiles[k], the tile keys (view << view_shift | tile within the
//          view, render_emit_intersections.wgsl) sorted by the tile within the
//          view, each view's entries in view order: every key's entries are one
//          run; num_intersections, view_shift, tiles_per_view.
// Outputs: tile_ranges[2t], tile_ranges[2t + 1] = start, end in the sorted list,
//          t = view · tiles_per_view + tile (the image's row-major tile id);
//          tiles without intersections keep what the host cleared them to, (0, 0).
// Dispatch: linear over intersections, 256 threads per workgroup (see linear_index).

struct Count {
    num_intersections: u32,
    view_shift: u32,
    tiles_per_view: u32,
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
    let key = isect_tiles[k];
    let tile = (key >> count.view_shift) * count.tiles_per_view + (key & ((1u << count.view_shift) - 1u));
    if k == 0u || isect_tiles[k - 1u] != key {
        tile_ranges[2u * tile] = k;
    }
    if k + 1u == n || isect_tiles[k + 1u] != key {
        tile_ranges[2u * tile + 1u] = k + 1u;
    }
}
