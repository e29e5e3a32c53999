// loss_blur: one axis of the SSIM window, an 11-tap Gaussian (σ = 1.5),
// 'same' size with zeros outside the image, on each of a stack of planes.
// The 2D window is a horizontal pass followed by a vertical one. Its matrix
// is symmetric (the taps are symmetric and the zero padding cuts both
// directions alike), so the same passes are also its adjoint.
// Inputs:   blur (taps, image size, axis); src: planes of n values.
// Outputs:  dst: the same planes blurred along the axis (dst ≠ src).
// Dispatch: (ceil(n / 256) folded into the 2D grid of `linear_index`, planes)
//           workgroups of 256 threads; thread = pixel, workgroup z = plane.

struct Blur {
    // Normalised taps w[k], k = 0..10, for offsets k − 5, four per vec4.
    taps: array<vec4<f32>, 3>,
    width: u32,
    height: u32,
    // 0: along x (rows), 1: along y (columns).
    axis: u32,
    _pad: u32,
}

@group(0) @binding(0) var<storage, read> blur: Blur;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

// src at position j along the axis (0 outside 0..len) of the line whose
// position 0 is at index `origin`.
fn tap(origin: i32, j: i32, len: i32, step: i32) -> f32 {
    if j < 0 || j >= len {
        return 0.0;
    }
    return src[u32(origin + j * step)];
}

@compute @workgroup_size(256)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) grid: vec3<u32>,
    @builtin(workgroup_id) workgroup: vec3<u32>,
) {
    let n = blur.width * blur.height;
    let p = linear_index(gid, grid);
    if p >= n {
        return;
    }
    let base = workgroup.z * n;
    let x = i32(p % blur.width);
    let y = i32(p / blur.width);
    // Position along the axis, its length, and the index step between neighbours.
    var at = x;
    var len = i32(blur.width);
    var step = 1;
    if blur.axis != 0u {
        at = y;
        len = i32(blur.height);
        step = i32(blur.width);
    }
    // Taps read once, and the window unrolled: a loop that indexed the
    // parameters or skipped the taps past the border per thread would be
    // gathers and masks on CPU back-ends (lavapipe).
    let w0 = blur.taps[0];
    let w1 = blur.taps[1];
    let w2 = blur.taps[2];
    let origin = i32(base) + i32(p) - at * step;
    var sum = w0.x * tap(origin, at - 5, len, step) + w0.y * tap(origin, at - 4, len, step);
    sum += w0.z * tap(origin, at - 3, len, step) + w0.w * tap(origin, at - 2, len, step);
    sum += w1.x * tap(origin, at - 1, len, step) + w1.y * src[base + p];
    sum += w1.z * tap(origin, at + 1, len, step) + w1.w * tap(origin, at + 2, len, step);
    sum += w2.x * tap(origin, at + 3, len, step) + w2.y * tap(origin, at + 4, len, step);
    sum += w2.z * tap(origin, at + 5, len, step);
    dst[base + p] = sum;
}
