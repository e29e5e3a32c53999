// loss_ssim: the SSIM map from the blurred moments, and its derivatives.
// Inputs:   params; blurred: the 9 planes blur(x), blur(x²), blur(x·y);
//           observed_moments: the 6 planes blur(y), blur(y²); observed[n]
//           (its mask: the map leaves out MASK_UNKNOWN pixels).
// Outputs:  v_moments: 9 planes, ∂SSIM/∂blur(x), ∂SSIM/∂blur(x²),
//           ∂SSIM/∂blur(x·y) per channel, where SSIM is the mean of the map
//           over the counted pixels and channels (so each carries the factor
//           1/(3·ssim_pixels), and 0 where the pixel is unknown);
//           partials plane SUM_DSSIM: Σ over channels of 1 − ssim (summing
//           1 − s rather than s keeps D-SSIM's precision when it is small).
// Dispatch: ceil(n / 256) workgroups of 256 threads (one per pixel), folded
//           into the 2D grid that `linear_index` unfolds.

@group(0) @binding(0) var<storage, read> params: LossParams;
@group(0) @binding(1) var<storage, read> blurred: array<f32>;
@group(0) @binding(2) var<storage, read> observed_moments: array<f32>;
@group(0) @binding(3) var<storage, read_write> v_moments: array<f32>;
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;
@group(0) @binding(5) var<storage, read> observed: array<Observed>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) grid: vec3<u32>) {
    let n = pixel_count(params);
    let p = linear_index(gid, grid);
    if p >= n {
        return;
    }
    // Zero for an unknown pixel: its map value counts for nothing.
    let norm = select(1.0 / f32(3u * params.ssim_pixels), 0.0, observed[p].mask == MASK_UNKNOWN);
    var dssim = 0.0;
    for (var c = 0u; c < 3u; c++) {
        let mx = blurred[(MOMENT_X + c) * n + p];
        let my = observed_moments[(MOMENT_Y + c) * n + p];
        let var_x = blurred[(MOMENT_XX + c) * n + p] - mx * mx;
        let var_y = observed_moments[(MOMENT_YY + c) * n + p] - my * my;
        let cov = blurred[(MOMENT_XY + c) * n + p] - mx * my;
        let a1 = 2.0 * mx * my + SSIM_C1;
        let a2 = 2.0 * cov + SSIM_C2;
        let b1 = mx * mx + my * my + SSIM_C1;
        let b2 = var_x + var_y + SSIM_C2;
        let s = a1 * a2 / (b1 * b2);
        dssim += select(1.0 - s, 0.0, norm == 0.0);
        v_moments[(MOMENT_X + c) * n + p] =
            norm * ((2.0 * my * a2 - 2.0 * my * a1) / (b1 * b2) - s * (2.0 * mx / b1 - 2.0 * mx / b2));
        v_moments[(MOMENT_XX + c) * n + p] = norm * (-s / b2);
        v_moments[(MOMENT_XY + c) * n + p] = norm * (2.0 * a1 / (b1 * b2));
    }
    partials[SUM_DSSIM * n + p] = dssim;
}
