// loss_pointwise: the per-pixel half of the loss forward.
// Inputs:   params; pixels[render_first ..][n] (the render, `Pixel` layout);
//           observed[n].
// Outputs:  moments: the 9 planes x, x², x·y per channel, x the exposed
//           rendered colour and y the observed one (blurred next);
//           partials planes SUM_L1, SUM_L1_PIXELS, SUM_DEPTH, SUM_DEPTH_PIXELS,
//           SUM_SILHOUETTE: the pixel's |x − y| summed over channels and 1
//           where the colour L1 counts it, |depth − observed depth| and 1
//           where the depth L1 counts it, (s(alpha) − coverage)² where the
//           silhouette counts it.
// Dispatch: ceil(n / 256) workgroups of 256 threads (one per pixel), folded
//           into the 2D grid that `linear_index` unfolds.

@group(0) @binding(0) var<storage, read> params: LossParams;
@group(0) @binding(1) var<storage, read> pixels: array<Pixel>;
@group(0) @binding(2) var<storage, read> observed: array<Observed>;
@group(0) @binding(3) var<storage, read_write> moments: array<f32>;
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) grid: vec3<u32>) {
    let n = pixel_count(params);
    let p = linear_index(gid, grid);
    if p >= n {
        return;
    }
    let px = pixels[params.render_first + p];
    let o = observed[p];
    let x = exposed(params, rendered_rgb(px));
    let y = observed_rgb(o);
    for (var c = 0u; c < 3u; c++) {
        moments[(MOMENT_X + c) * n + p] = x[c];
        moments[(MOMENT_XX + c) * n + p] = x[c] * x[c];
        moments[(MOMENT_XY + c) * n + p] = x[c] * y[c];
    }

    let colour = colour_counted(params, px, o);
    let diff = abs(x - y);
    partials[SUM_L1 * n + p] = select(0.0, diff.x + diff.y + diff.z, colour);
    partials[SUM_L1_PIXELS * n + p] = select(0.0, 1.0, colour);
    let depth = depth_counted(o);
    partials[SUM_DEPTH * n + p] = select(0.0, abs(px.depth - o.depth), depth);
    partials[SUM_DEPTH_PIXELS * n + p] = select(0.0, 1.0, depth);
    let residual = sharpened_alpha(px.alpha) - o.coverage;
    partials[SUM_SILHOUETTE * n + p] = select(0.0, residual * residual, silhouette_counted(o));
}
