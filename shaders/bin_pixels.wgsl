// bin_pixels: a render made at the fine resolution averaged into the coarse
// grid of bin_common.wgsl, as the refiner's crop averages the observed frame.
// Inputs:   binning (fine and coarse sizes); fine[fine_width·fine_height]
//           (`Pixel`, render_common.wgsl).
// Outputs:  coarse[coarse_width·coarse_height] (`Pixel`): rgb, depth, alpha,
//           NOCS and transmittance the means over the bin, last_contributor
//           the largest, done 1.
// Dispatch: ceil(coarse pixels / 256) workgroups of 256 threads (one per
//           coarse pixel), folded into the 2D grid that `linear_index` unfolds.

@group(0) @binding(1) var<storage, read> fine: array<Pixel>;
@group(0) @binding(2) var<storage, read_write> coarse: array<Pixel>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) grid: vec3<u32>) {
    let b = binning;
    let c = linear_index(gid, grid);
    if c >= b.coarse_width * b.coarse_height {
        return;
    }
    let cx = c % b.coarse_width;
    let cy = c / b.coarse_width;
    let x0 = first_fine(cx, b.fine_width, b.coarse_width);
    let x1 = first_fine(cx + 1u, b.fine_width, b.coarse_width);
    let y0 = first_fine(cy, b.fine_height, b.coarse_height);
    let y1 = first_fine(cy + 1u, b.fine_height, b.coarse_height);
    var rgb = vec3<f32>(0.0);
    var nocs = vec3<f32>(0.0);
    var depth_alpha_t = vec3<f32>(0.0);
    var last = 0u;
    for (var y = y0; y < y1; y++) {
        for (var x = x0; x < x1; x++) {
            let p = fine[y * b.fine_width + x];
            rgb += vec3<f32>(p.r, p.g, p.b);
            nocs += vec3<f32>(p.nocs_x, p.nocs_y, p.nocs_z);
            depth_alpha_t += vec3<f32>(p.depth, p.alpha, p.transmittance);
            last = max(last, p.last_contributor);
        }
    }
    let share = 1.0 / f32((x1 - x0) * (y1 - y0));
    rgb *= share;
    nocs *= share;
    depth_alpha_t *= share;
    coarse[c] = Pixel(rgb.x, rgb.y, rgb.z, depth_alpha_t.x, depth_alpha_t.y, nocs.x, nocs.y, nocs.z, depth_alpha_t.z, last, 1u);
}
