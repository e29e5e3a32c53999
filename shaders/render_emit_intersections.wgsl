// Tile intersections: one (tile id, Gaussian) pair per tile of each Gaussian's
// rectangle that its ellipse reaches (reaches_tile, as render_tile_count
// counted), written in depth order so that a stable sort by tile id leaves
// every tile's list front to back.
// Inputs:  projected[], depth_ids[s], tile_offsets[s] (exclusive scan of the
//          tile counts in depth order).
// Outputs: isect_tiles[k] = the tile's key, view << view_tile_shift(frame) |
//          the tile's row-major id within its view (the tile id of the image
//          for one view); isect_ids[k] = the entry (Gaussian) index.
// Dispatch: linear over the projected entries (Gaussians × views), 256 threads per workgroup (see linear_index).

@group(0) @binding(0) var<storage, read> frame: Frame;
@group(0) @binding(1) var<storage, read> projected: array<Projected>;
@group(0) @binding(2) var<storage, read> depth_ids: array<u32>;
@group(0) @binding(3) var<storage, read> tile_offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> isect_tiles: array<u32>;
@group(0) @binding(5) var<storage, read_write> isect_ids: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let s = linear_index(gid, nwg);
    if s >= projected_entries(frame) {
        return;
    }
    let g = depth_ids[s];
    let p = projected[g];
    var k = tile_offsets[s];
    let first_row = view_first_row(p.tile_y_min, frame.tile_count.y, frame.views);
    let view_key = (g / frame.num_gaussians) << view_tile_shift(frame);
    for (var ty = p.tile_y_min; ty < p.tile_y_max; ty++) {
        for (var tx = p.tile_x_min; tx < p.tile_x_max; tx++) {
            if reaches_tile(p, tx, ty - first_row) {
                isect_tiles[k] = view_key | ((ty - first_row) * frame.tile_count.x + tx);
                isect_ids[k] = g;
                k++;
            }
        }
    }
}
