// bin_gradients: the transpose of bin_pixels.wgsl on image gradients: each
// fine pixel gets its coarse pixel's ∂L/∂ divided by the bin's pixel count,
// the input the backward rasterizer reads for a render made at the fine
// resolution.
// Inputs:   binning (fine and coarse sizes); coarse[coarse pixels]
//           (`PixelGradient` of backward_rasterize.wgsl: 8 f32).
// Outputs:  fine[fine pixels] (`PixelGradient`).
// Dispatch: ceil(fine pixels / 256) workgroups of 256 threads (one per fine
//           pixel), folded into the 2D grid that `linear_index` unfolds.

const GRADIENT_STRIDE: u32 = 8u;

@group(0) @binding(1) var<storage, read> coarse: array<f32>;
@group(0) @binding(2) var<storage, read_write> fine: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) grid: vec3<u32>) {
    let b = binning;
    let p = linear_index(gid, grid);
    if p >= b.fine_width * b.fine_height {
        return;
    }
    let cx = coarse_of(p % b.fine_width, b.fine_width, b.coarse_width);
    let cy = coarse_of(p / b.fine_width, b.fine_height, b.coarse_height);
    let columns = first_fine(cx + 1u, b.fine_width, b.coarse_width) - first_fine(cx, b.fine_width, b.coarse_width);
    let rows = first_fine(cy + 1u, b.fine_height, b.coarse_height) - first_fine(cy, b.fine_height, b.coarse_height);
    let share = 1.0 / f32(columns * rows);
    let c = cy * b.coarse_width + cx;
    for (var k = 0u; k < GRADIENT_STRIDE; k++) {
        fine[p * GRADIENT_STRIDE + k] = coarse[c * GRADIENT_STRIDE + k] * share;
    }
}
