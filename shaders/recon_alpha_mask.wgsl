// recon_alpha_mask: adds the gradient of the silhouette term
//     weight · mean over supervised pixels of |alpha − target|
// to the alpha channel of the image gradients the GPU loss wrote, so that
// reconstruction keeps the background empty (the loss itself leaves ∂L/∂alpha 0).
//
// Inputs:  params (parameters: pixel count, weight / supervised pixel count),
//          rendered: the frame's `Pixel` records (render_common.wgsl, 11 × 4 bytes, alpha at 4),
//          target_alpha: one f32 per pixel, 1 on the object, 0 off it, < 0 where unsupervised.
// Outputs: v_images: `PixelGradient` records (8 f32, alpha at 4), alpha read-modify-written.
// Dispatch: ceil(pixels / 256) workgroups of 256 threads along x, one thread per pixel.

struct Params {
    pixels: u32,
    scale: f32,
    _pad0: u32,
    _pad1: u32,
}

const PIXEL_STRIDE: u32 = 11u;
const PIXEL_ALPHA: u32 = 4u;
const GRADIENT_STRIDE: u32 = 8u;
const GRADIENT_ALPHA: u32 = 4u;

@group(0) @binding(0) var<storage, read> params: Params;
@group(0) @binding(1) var<storage, read> rendered: array<f32>;
@group(0) @binding(2) var<storage, read> target_alpha: array<f32>;
@group(0) @binding(3) var<storage, read_write> v_images: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let p = id.x;
    if p >= params.pixels {
        return;
    }
    let t = target_alpha[p];
    if t < 0.0 {
        return;
    }
    let alpha = rendered[p * PIXEL_STRIDE + PIXEL_ALPHA];
    // sign(0) = 0: a pixel that already matches pulls nowhere.
    let i = p * GRADIENT_STRIDE + GRADIENT_ALPHA;
    v_images[i] = v_images[i] + params.scale * sign(alpha - t);
}
