// Shared declarations of the image-loss kernels (src/loss.rs; conventions in
// docs/renderer.md, "Backward pass"). Prepended from Rust (src/shaders.rs)
// after render_common.wgsl, which declares `Pixel` and `linear_index`.
//
// Images are planes of n = width·height f32 values, row-major; a buffer of k
// planes holds plane j at [j·n, (j + 1)·n). Colour quantities come as three
// consecutive planes r, g, b.

// Per-evaluation constants (`LossUniforms` in src/loss.rs), 80 bytes.
struct LossParams {
    // The exposure affine applied to the rendered colour before the loss:
    // x = exposure_scale·rgb + exposure_offset per channel (w unused).
    exposure_scale: vec4<f32>,
    exposure_offset: vec4<f32>,
    width: u32,
    height: u32,
    // The colour L1 counts only pixels whose rendered alpha > min_alpha,
    // when use_min_alpha ≠ 0.
    use_min_alpha: u32,
    min_alpha: f32,
    // λ (colour L1), 1 − λ (D-SSIM), β (depth L1).
    l1_weight: f32,
    dssim_weight: f32,
    depth_weight: f32,
    // Pixels whose SSIM the mean counts (those not MASK_UNKNOWN); the
    // silhouette mean counts the same.
    ssim_pixels: u32,
    // σ (the silhouette's (s(alpha) − coverage)², `sharpened_alpha`).
    silhouette_weight: f32,
    // The render's first pixel in `pixels`, and the first pixel the
    // gradient writes in `v_pixels` (both 0 but for a batch's views, whose
    // images are bands of one buffer: src/loss.rs, `GpuLossBatch`).
    render_first: u32,
    gradient_first: u32,
    _pad: u32,
}

// One observed pixel (`ObservedPixel` in src/loss.rs), 24 bytes.
struct Observed {
    r: f32,
    g: f32,
    b: f32,
    // Model units; ≤ 0 where the sensor has none (or no depth was given).
    depth: f32,
    // MASK_OUTSIDE, MASK_INSIDE, MASK_UNKNOWN where another object hides
    // what lies there (no term counts the pixel), or MASK_HIDDEN where one
    // may hide the object (outside the mask; the silhouette does not count
    // the pixel, the colour terms count it as outside).
    mask: u32,
    // The share of the pixel inside the object's mask: the silhouette's
    // target for the rendered alpha, sharpened.
    coverage: f32,
}

const MASK_OUTSIDE: u32 = 0u;
const MASK_INSIDE: u32 = 1u;
const MASK_UNKNOWN: u32 = 2u;
const MASK_HIDDEN: u32 = 3u;

// Planes of the rendered colour's moments before and after the blur
// (9 planes), and of the SSIM map's derivatives with respect to them.
const MOMENT_X: u32 = 0u;
const MOMENT_XX: u32 = 3u;
const MOMENT_XY: u32 = 6u;
// Planes of the observation's blurred moments, computed at upload (6 planes).
const MOMENT_Y: u32 = 0u;
const MOMENT_YY: u32 = 3u;

// Slots of the reduced sums (`Sums` in src/loss.rs); before the reduction,
// plane j of `partials` holds pixel p's share of slot j (of slot
// SUM_V_SCALE + j for the exposure gradient).
const SUM_L1: u32 = 0u;
const SUM_L1_PIXELS: u32 = 1u;
const SUM_DEPTH: u32 = 2u;
const SUM_DEPTH_PIXELS: u32 = 3u;
const SUM_DSSIM: u32 = 4u;
const SUM_SILHOUETTE: u32 = 5u;
const SUM_V_SCALE: u32 = 6u;
const SUM_V_OFFSET: u32 = 9u;

const SSIM_C1: f32 = 0.0001;
const SSIM_C2: f32 = 0.0009;

fn pixel_count(params: LossParams) -> u32 {
    return params.width * params.height;
}

fn rendered_rgb(p: Pixel) -> vec3<f32> {
    return vec3<f32>(p.r, p.g, p.b);
}

fn observed_rgb(o: Observed) -> vec3<f32> {
    return vec3<f32>(o.r, o.g, o.b);
}

fn exposed(params: LossParams, rgb: vec3<f32>) -> vec3<f32> {
    return params.exposure_scale.xyz * rgb + params.exposure_offset.xyz;
}

// Whether the colour L1 counts this pixel.
fn colour_counted(params: LossParams, p: Pixel, o: Observed) -> bool {
    return o.mask == MASK_INSIDE && (params.use_min_alpha == 0u || p.alpha > params.min_alpha);
}

// k of `sharpened_alpha` (SILHOUETTE_SHARPNESS in splat::loss, whose
// documentation says why the alpha is sharpened).
const SILHOUETTE_SHARPNESS: f32 = 12.0;

// s(alpha) = 1 / (1 + exp(−k·(alpha − ½))), the alpha the silhouette term
// compares with the coverage.
fn sharpened_alpha(alpha: f32) -> f32 {
    return 1.0 / (1.0 + exp(-SILHOUETTE_SHARPNESS * (alpha - 0.5)));
}

// Whether the silhouette term counts this pixel.
fn silhouette_counted(o: Observed) -> bool {
    return o.mask == MASK_OUTSIDE || o.mask == MASK_INSIDE;
}

// Whether the depth L1 counts this pixel.
fn depth_counted(o: Observed) -> bool {
    return o.mask == MASK_INSIDE && o.depth > 0.0;
}
