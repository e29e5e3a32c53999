// loss_gradient: the loss's gradient with respect to the rendered images and
// the exposure, per pixel.
// Inputs:   params; pixels[render_first ..][n] (the render); observed[n];
//           v_blurred: the 9 planes of loss_ssim's v_moments after the
//           blur's adjoint (the same blur); sums: the reduced slots
//           SUM_L1_PIXELS and SUM_DEPTH_PIXELS (the L1 terms' pixel counts).
// Outputs:  v_pixels[8q .. 8q + 8], q = gradient_first + p: ∂L/∂(rgb, depth,
//           alpha, nocs) of pixel p,
//           the layout of `PixelGradient` in backward_rasterize.wgsl that the
//           backward pass reads (∂L/∂alpha is the silhouette term's alone:
//           the alpha threshold of the colour L1 is a constant mask;
//           ∂L/∂nocs is 0);
//           partials planes 0..2: ∂L/∂x·rgb, planes 3..5: ∂L/∂x per channel
//           (x the exposed colour), the pixel's shares of ∂L/∂scale, ∂L/∂offset.
// Dispatch: ceil(n / 256) workgroups of 256 threads (one per pixel), folded
//           into the 2D grid that `linear_index` unfolds.

@group(0) @binding(0) var<storage, read> params: LossParams;
@group(0) @binding(1) var<storage, read> pixels: array<Pixel>;
@group(0) @binding(2) var<storage, read> observed: array<Observed>;
@group(0) @binding(3) var<storage, read> v_blurred: array<f32>;
@group(0) @binding(4) var<storage, read> sums: array<f32>;
@group(0) @binding(5) var<storage, read_write> v_pixels: array<f32>;
@group(0) @binding(6) var<storage, read_write> partials: array<f32>;

// Floats per pixel in v_pixels, and where each image starts.
const V_PIXEL_STRIDE: u32 = 8u;
const V_PIXEL_DEPTH: u32 = 3u;
const V_PIXEL_ALPHA: u32 = 4u;
const V_PIXEL_NOCS: u32 = 5u;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) grid: vec3<u32>) {
    let n = pixel_count(params);
    let p = linear_index(gid, grid);
    if p >= n {
        return;
    }
    let px = pixels[params.render_first + p];
    let o = observed[p];
    let rgb = rendered_rgb(px);
    let x = exposed(params, rgb);
    let y = observed_rgb(o);

    // Mean over counted pixels × 3 channels; sign(0) = 0 as torch's abs.
    var v_x = vec3<f32>(0.0);
    if colour_counted(params, px, o) {
        v_x = params.l1_weight * sign(x - y) / (3.0 * sums[SUM_L1_PIXELS]);
    }
    for (var c = 0u; c < 3u; c++) {
        let v_ssim = v_blurred[(MOMENT_X + c) * n + p] + 2.0 * x[c] * v_blurred[(MOMENT_XX + c) * n + p]
            + y[c] * v_blurred[(MOMENT_XY + c) * n + p];
        v_x[c] -= params.dssim_weight * v_ssim;
    }
    let scale = params.exposure_scale.xyz;
    let v_at = V_PIXEL_STRIDE * (params.gradient_first + p);
    for (var c = 0u; c < 3u; c++) {
        v_pixels[v_at + c] = scale[c] * v_x[c];
        v_pixels[v_at + V_PIXEL_NOCS + c] = 0.0;
        partials[c * n + p] = v_x[c] * rgb[c];
        partials[(3u + c) * n + p] = v_x[c];
    }

    var v_d = 0.0;
    if depth_counted(o) {
        v_d = params.depth_weight * sign(px.depth - o.depth) / sums[SUM_DEPTH_PIXELS];
    }
    v_pixels[v_at + V_PIXEL_DEPTH] = v_d;
    var v_alpha = 0.0;
    if silhouette_counted(o) {
        let sharp = sharpened_alpha(px.alpha);
        let slope = SILHOUETTE_SHARPNESS * sharp * (1.0 - sharp);
        v_alpha = params.silhouette_weight * 2.0 * (sharp - o.coverage) * slope / f32(params.ssim_pixels);
    }
    v_pixels[v_at + V_PIXEL_ALPHA] = v_alpha;
}
