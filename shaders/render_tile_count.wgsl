// Tiles touched per Gaussian, in depth order (the input of the exclusive scan
// that places each Gaussian's tile intersections).
// Inputs:  projected[], depth_ids[s] = the Gaussian at depth rank s.
// Outputs: tile_counts[s] = number of tiles of that Gaussian's rectangle that
//          its ellipse reaches (reaches_tile).
// Dispatch: linear over the projected entries (Gaussians × views), 256 threads per workgroup (see linear_index).

@group(0) @binding(0) var<storage, read> frame: Frame;
@group(0) @binding(1) var<storage, read> projected: array<Projected>;
@group(0) @binding(2) var<storage, read> depth_ids: array<u32>;
@group(0) @binding(3) var<storage, read_write> tile_counts: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let s = linear_index(gid, nwg);
    if s >= projected_entries(frame) {
        return;
    }
    let p = projected[depth_ids[s]];
    var count = 0u;
    let first_row = view_first_row(p.tile_y_min, frame.tile_count.y, frame.views);
    for (var ty = p.tile_y_min; ty < p.tile_y_max; ty++) {
        for (var tx = p.tile_x_min; tx < p.tile_x_max; tx++) {
            count += u32(reaches_tile(p, tx, ty - first_row));
        }
    }
    tile_counts[s] = count;
}
