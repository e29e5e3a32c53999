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
    // Poses rendered at once (src/forward.rs, `Renderer::render_views_into`):
    // view b's image is the band of tile rows [b·R, b·R + R), R =
    // tile_count.y / views, of one image image_size tall; the projected and
    // sorted entries are num_gaussians · views, entry b·num_gaussians + i
    // being Gaussian i in view b. One view: the plain image.
    views: u32,
    // Pixel rows of one view's camera (≤ R·TILE_SIZE).
    view_height: u32,
}

// One view's pose and depth keys (`ViewPose` in src/forward.rs); the same
// fields of Frame are view 0's (backward_common.wgsl, `view_frame`).
struct ViewPose {
    rot_row0: vec4<f32>,
    rot_row1: vec4<f32>,
    rot_row2: vec4<f32>,
    translation: vec4<f32>,
    cam_center_obj: vec4<f32>,
    depth_key_base: u32,
    depth_key_max: u32,
    // b above every view's depth key bits: the depth sort orders by view, then
    // depth (what the tile sort needs, view_tile_shift).
    view_key: u32,
    pad: u32,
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

// Entries of the projected, depth-sorted list: every Gaussian once per view.
fn projected_entries(f: Frame) -> u32 {
    return f.num_gaussians * f.views;
}

// Bits of a tile's id within its view, below the view in a tile key: the
// tile sort sorts by these bits alone, and since the depth sort put the
// entries in view order, each (view, tile) list comes out as one run, front to
// back, in as many radix passes as one view's tiles need.
fn view_tile_shift(f: Frame) -> u32 {
    return 32u - countLeadingZeros(f.tile_count.x * (f.tile_count.y / f.views) - 1u);
}

// The first tile row of the view that tile row `tile_y` is in, of `views`
// bands in `tile_rows` rows. A projected mean is in its view's own pixels,
// so pixel rows are taken relative to this row's: the same arithmetic as a
// render of that pose alone, to the bit.
fn view_first_row(tile_y: u32, tile_rows: u32, views: u32) -> u32 {
    let rows = tile_rows / views;
    return tile_y / rows * rows;
}

// 1D index of a dispatch laid out as (x, y) workgroups of 256 threads, for
// arrays longer than 65,535 workgroups allow in one dimension.
fn linear_index(gid: vec3<u32>, num_workgroups: vec3<u32>) -> u32 {
    return gid.x + gid.y * num_workgroups.x * 256u;
}

// Slack of `reaches_rect` in d² (relative to 1 + τ): f32 rounding of the
// quadratic form, here and in the rasterizers, is far below it.
const REACH_SLACK: f32 = 1e-3;

// Whether a splat's alpha can reach 1/255 at some point of the rectangle
// [lo, hi] of pixel centres: whether its ellipse d² ≤ τ = 2·ln(255·opacity)
// (d² = Δᵀ·conic·Δ, the rasterizers' −2·power) meets the rectangle. The form
// is convex, so off the mean its least value on the rectangle lies on an edge,
// and on an edge at the clamped 1D minimiser. Tile lists keep only the tiles
// it reaches, and the rasterizers skip the entries that miss a subgroup's
// block: on the LM-O models the axis-aligned box around the ellipse holds
// 1.15–1.5× the tiles and 1.2–1.7× the blocks. Mirrored by
// `splat::reference::ProjectedGaussian::reaches_rect`.
fn reaches_rect(p: Projected, lo: vec2<f32>, hi: vec2<f32>) -> bool {
    let mean = vec2<f32>(p.mean_x, p.mean_y);
    let a = lo - mean;
    let b = hi - mean;
    var d2 = 0.0;
    if any(a > vec2<f32>(0.0)) || any(b < vec2<f32>(0.0)) {
        // Edges x = a.x, b.x (y free in [a.y, b.y]), then y = a.y, b.y.
        let xs = vec2<f32>(a.x, b.x);
        let y_at = clamp(-p.conic_y * xs / p.conic_z, vec2<f32>(a.y), vec2<f32>(b.y));
        let ys = vec2<f32>(a.y, b.y);
        let x_at = clamp(-p.conic_y * ys / p.conic_x, vec2<f32>(a.x), vec2<f32>(b.x));
        let on_x = p.conic_x * xs * xs + 2.0 * p.conic_y * xs * y_at + p.conic_z * y_at * y_at;
        let on_y = p.conic_x * x_at * x_at + 2.0 * p.conic_y * x_at * ys + p.conic_z * ys * ys;
        d2 = min(min(on_x.x, on_x.y), min(on_y.x, on_y.y));
    }
    let tau = 2.0 * log(255.0 * p.opacity);
    return d2 <= tau + REACH_SLACK * (1.0 + tau);
}

// Whether a splat reaches tile (tx, ty) of its view: its pixel centres are
// [T·tx, T·tx + T − 1] × [T·ty, T·ty + T − 1], T = TILE_SIZE. Only the tiles of
// its rectangle are asked.
fn reaches_tile(p: Projected, tx: u32, ty: u32) -> bool {
    let lo = vec2<f32>(f32(tx * TILE_SIZE), f32(ty * TILE_SIZE));
    return reaches_rect(p, lo, lo + vec2<f32>(f32(TILE_SIZE - 1u)));
}
