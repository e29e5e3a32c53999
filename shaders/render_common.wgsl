// Shared declarations of the forward splatting kernels (docs/renderer.md).
// Prepended from Rust (src/shaders.rs) to every render kernel; never pasted.

// Pixels per tile side: src/shaders.rs sets it per adapter (render::TileSize,
// 8 on CPU adapters, 16 on GPUs); every kernel of one render shares it.
const TILE_SIZE: u32 = 16u;
// Pixel rows per rasterizer thread: thread (x, y) owns rows ROWS·y .. ROWS·y +
// ROWS − 1 of column x of its tile, so that a subgroup covers a compact block
// (8 × 4 pixels for 8 lanes); a rasterizer workgroup is one tile.
const ROWS: u32 = 4u;
const TILE_THREADS: u32 = TILE_SIZE * TILE_SIZE / ROWS;
// Entries of one tile's list that a rasterizer dispatch walks at most: lavapipe
// stops any shader loop after 65,535 iterations, so long lists take several
// dispatches that carry the per-pixel state in `Pixel`.
const CHUNK_LEN: u32 = 8192u;
// Sort key of a culled Gaussian: above every positive finite f32 bit pattern.
const CULLED_KEY: u32 = 0xffffffffu;

// Per-frame constants (std140-compatible: vec4 first, then vec2, then scalars).
struct Frame {
    // Rows of R in cam_from_obj (w unused).
    rot_row0: vec4<f32>,
    rot_row1: vec4<f32>,
    rot_row2: vec4<f32>,
    // t of cam_from_obj (w unused).
    translation: vec4<f32>,
    // Camera centre in the object frame, −Rᵀ·t (w unused).
    cam_center_obj: vec4<f32>,
    nocs_min: vec4<f32>,
    nocs_max: vec4<f32>,
    // rgb, a unused.
    background: vec4<f32>,
    focal: vec2<f32>,
    principal: vec2<f32>,
    image_size: vec2<u32>,
    tile_count: vec2<u32>,
    num_gaussians: u32,
    // SH coefficients stored per Gaussian, (model degree + 1)².
    sh_coeffs: u32,
    // Degree evaluated (≤ the model's).
    sh_degree: u32,
    // Gaussians with camera z ≤ near are culled (model units).
    near: f32,
    // Added to the 2D covariance's diagonal (render px², docs/renderer.md
    // step 5): 0.3 native px² in render pixels, and the total with the box
    // filter of a downscaled render. Equal at native resolution; where they
    // differ, opacity is scaled by sqrt(det(Σ2 + native)/det(Σ2 + total)).
    low_pass_native: vec2<f32>,
    low_pass_total: vec2<f32>,
    // A visible Gaussian's depth key is min(bits(z) − depth_key_base,
    // depth_key_max) (src/forward.rs, `depth_key_range`).
    depth_key_base: u32,
    depth_key_max: u32,
}

// One Gaussian after projection (all scalars: stride 72 bytes, no padding).
// A culled Gaussian has radius 0 and an empty tile rectangle.
struct Projected {
    mean_x: f32,
    mean_y: f32,
    conic_x: f32,
    conic_y: f32,
    conic_z: f32,
    opacity: f32,
    depth: f32,
    r: f32,
    g: f32,
    b: f32,
    nocs_x: f32,
    nocs_y: f32,
    nocs_z: f32,
    radius: u32,
    // Tile rectangle [x_min, x_max) × [y_min, y_max) in tile units.
    tile_x_min: u32,
    tile_y_min: u32,
    tile_x_max: u32,
    tile_y_max: u32,
}

// One pixel's result. While a tile is walked in chunks, `r, g, b` hold the
// colour sum C without background and `done` says whether the pixel stopped;
// the last chunk adds T·background and writes `alpha`.
struct Pixel {
    r: f32,
    g: f32,
    b: f32,
    depth: f32,
    alpha: f32,
    nocs_x: f32,
    nocs_y: f32,
    nocs_z: f32,
    transmittance: f32,
    last_contributor: u32,
    done: u32,
}

fn tile_area(p: Projected) -> u32 {
    if p.tile_x_max <= p.tile_x_min || p.tile_y_max <= p.tile_y_min {
        return 0u;
    }
    return (p.tile_x_max - p.tile_x_min) * (p.tile_y_max - p.tile_y_min);
}

// 1D index of a dispatch laid out as (x, y) workgroups of 256 threads, for
// arrays longer than 65,535 workgroups allow in one dimension.
fn linear_index(gid: vec3<u32>, num_workgroups: vec3<u32>) -> u32 {
    return gid.x + gid.y * num_workgroups.x * 256u;
}

// Whether a splat can reach the pixel centres [lo, hi] (a subgroup's block in
// the rasterizers): its alpha ≥ 1/255 box is within `radius` of its mean, and
// a pixel more covers rounding. Entries that cannot are skipped unread.
fn reaches_block(p: Projected, lo: vec2<f32>, hi: vec2<f32>) -> bool {
    let mean = vec2<f32>(p.mean_x, p.mean_y);
    let reach = vec2<f32>(f32(p.radius) + 1.0);
    return all(mean + reach >= lo) && all(mean - reach <= hi);
}
