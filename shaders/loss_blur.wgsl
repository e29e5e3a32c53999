// loss_blur: one axis of the SSIM window, an 11-tap Gaussian (σ = 1.5),
// 'same' size with zeros outside the image, on each of a stack of planes.
// The 2D window is a horizontal pass followed by a vertical one. Its matrix
// is symmetric (the taps are symmetric and the zero padding cuts both
// directions alike), so the same passes are also its adjoint.
// Inputs:   blur (taps, image size, axis); src: planes of n values.
// Outputs:  dst: the same planes blurred along the axis (dst ≠ src).
// Dispatch: (ceil(runs / 256) folded into the 2D grid of `linear_index`,
//           planes) workgroups of 256 threads, workgroup z = plane; a thread
//           blurs a run of RUN consecutive pixels along the axis, and there
//           are ceil(len / RUN) runs per line (len = the axis' length).

struct Blur {
    // Normalised taps w[k], k = 0..10, for offsets k − 5, four per vec4.
    taps: array<vec4<f32>, 3>,
    width: u32,
    height: u32,
    // 0: along x (rows), 1: along y (columns).
    axis: u32,
    _pad: u32,
}

// Pixels per thread: the run's 4 outputs share 14 of their 44 loads (CPU
// back-ends such as lavapipe pay a gather for every load).
const RUN: u32 = 4u;

@group(0) @binding(0) var<storage, read> blur: Blur;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

// src at position j along the line whose position 0 is at index `origin`
// (0 outside 0..len).
fn tap(origin: u32, j: i32, len: i32, step: u32) -> f32 {
    if j < 0 || j >= len {
        return 0.0;
    }
    return src[origin + u32(j) * step];
}

@compute @workgroup_size(256)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) grid: vec3<u32>,
    @builtin(workgroup_id) workgroup: vec3<u32>,
) {
    let n = blur.width * blur.height;
    let index = linear_index(gid, grid);
    // The line (row or column), the run's first position along it, the
    // line's length and the index step between neighbours. Neighbouring
    // threads take neighbouring runs of a row, or the same run of
    // neighbouring columns.
    var line: u32;
    var at: u32;
    var len = blur.width;
    var step = 1u;
    var line_step = blur.width;
    if blur.axis == 0u {
        let runs = (blur.width + RUN - 1u) / RUN;
        line = index / runs;
        at = RUN * (index % runs);
        if line >= blur.height {
            return;
        }
    } else {
        line = index % blur.width;
        at = RUN * (index / blur.width);
        len = blur.height;
        step = blur.width;
        line_step = 1u;
        if at >= len {
            return;
        }
    }
    let origin = workgroup.z * n + line * line_step;
    let a = i32(at);
    let l = i32(len);
    // Positions at − 5 .. at + 8: the windows of the run's four pixels.
    let s0 = vec4<f32>(tap(origin, a - 5, l, step), tap(origin, a - 4, l, step), tap(origin, a - 3, l, step), tap(origin, a - 2, l, step));
    let s1 = vec4<f32>(tap(origin, a - 1, l, step), tap(origin, a, l, step), tap(origin, a + 1, l, step), tap(origin, a + 2, l, step));
    let s2 = vec4<f32>(tap(origin, a + 3, l, step), tap(origin, a + 4, l, step), tap(origin, a + 5, l, step), tap(origin, a + 6, l, step));
    let s3 = vec2<f32>(tap(origin, a + 7, l, step), tap(origin, a + 8, l, step));
    let w0 = blur.taps[0];
    let w1 = blur.taps[1];
    let w2 = blur.taps[2];
    // Lane q is the pixel at + q: Σ_k w[k]·s[k + q].
    var sum = w0.x * s0;
    sum += w0.y * vec4<f32>(s0.yzw, s1.x);
    sum += w0.z * vec4<f32>(s0.zw, s1.xy);
    sum += w0.w * vec4<f32>(s0.w, s1.xyz);
    sum += w1.x * s1;
    sum += w1.y * vec4<f32>(s1.yzw, s2.x);
    sum += w1.z * vec4<f32>(s1.zw, s2.xy);
    sum += w1.w * vec4<f32>(s1.w, s2.xyz);
    sum += w2.x * s2;
    sum += w2.y * vec4<f32>(s2.yzw, s3.x);
    sum += w2.z * vec4<f32>(s2.zw, s3);
    for (var q = 0u; q < RUN; q++) {
        if at + q < len {
            dst[origin + (at + q) * step] = sum[q];
        }
    }
}
