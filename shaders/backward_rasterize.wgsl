// Reverse-mode rasterization, one chunk of every tile's list: each pixel walks
// its tile's list from its last contributor back to the front, undoing T from
// the saved final transmittance (docs/renderer.md, "Backward pass"). Each
// subgroup walks from the last contributor of its own pixels, in batches of
// one entry per lane (shuffled to every lane, as in render_rasterize.wgsl);
// entries whose ellipse misses the subgroup's pixel block (reaches_rect) are
// skipped; each Gaussian's gradient is summed over the subgroup's pixels
// (a butterfly of subgroupShuffleXor) and one lane adds the sums to v_projected.
// Inputs:  frame, chunk (which part of the lists, which components to add),
//          projected[], isect_ids[], tile_ranges[], pixels[] (the forward's
//          final transmittance and last contributor), v_pixels[] (dL/d images;
//          of a batch, each view's in its band, the padding rows unread).
// Outputs: v_projected[V_STRIDE·e + c] += dL/d(component c of projected entry e)
//          (zeroed by the host first); carry[] holds each pixel's walk state
//          between chunks.
// Dispatch: (tiles_x, tiles_y) workgroups of TILE_THREADS threads (64 for
//          16 × 16 tiles, 16 for 8 × 8), each thread ROWS = 4 pixels of the tile;
//          once per chunk, chunk 0 first, indirect (zero workgroups for
//          the chunks no list reaches: render_chunk_args.wgsl).

struct BackwardChunk {
    // Chunk c covers list positions [L − (c+1)·BACKWARD_CHUNK_LEN, L − c·BACKWARD_CHUNK_LEN)
    // of each tile, L = the largest last contributor of the tile's pixels.
    index: u32,
    // Bit c set: add component c of v_projected (skipping unwanted work).
    components: u32,
}

// dL/d(one pixel's rgb, depth, alpha, nocs) (GpuImageGradients).
struct PixelGradient {
    r: f32,
    g: f32,
    b: f32,
    depth: f32,
    alpha: f32,
    nocs_x: f32,
    nocs_y: f32,
    nocs_z: f32,
}

@group(0) @binding(0) var<storage, read> frame: Frame;
@group(0) @binding(1) var<storage, read> projected: array<Projected>;
@group(0) @binding(2) var<storage, read> isect_ids: array<u32>;
@group(0) @binding(3) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(4) var<storage, read> pixels: array<Pixel>;
@group(0) @binding(5) var<storage, read> v_pixels: array<PixelGradient>;
@group(0) @binding(6) var<storage, read_write> carry: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> v_projected: array<GradientAtomic>;
@group(1) @binding(0) var<storage, read> chunk: BackwardChunk;

// Native float atomics. Without them, src/backward.rs rewrites these two
// lines into atomic<u32> and a compare-exchange loop on the f32 bits.
alias GradientAtomic = atomic<f32>;
fn add_gradient(i: u32, v: f32) { atomicAdd(&v_projected[i], v); }

// Subgroup operations. Without subgroups, src/backward.rs rewrites these
// lines and drops the two subgroup builtins of `main`: every thread then walks
// alone, one entry per batch, and adds its own sums (64 atomics per value, not
// one per subgroup).
// The sum is a butterfly of shuffles rather than subgroupAdd, which lavapipe
// reduces lane by lane: the walk ran ×1.2 faster so (docs/benchmarks.md).
// It spans the lanes below min(subgroup size, TILE_THREADS): a workgroup of
// 16 threads fills only half of a 32-lane subgroup, and a shuffle from a lane
// without an invocation is undefined.
var<private> sum_lanes: u32;
fn group_sum(v: vec4<f32>) -> vec4<f32> { var s = v; for (var m = 1u; m < sum_lanes; m <<= 1u) { s += subgroupShuffleXor(s, m); } return s; }
fn leads_group(thread: u32) -> bool { return subgroupBroadcastFirst(thread) == thread; }
fn group_any(v: bool) -> bool { return subgroupAny(v); }
fn group_max(v: u32) -> u32 { return subgroupMax(v); }
fn from_lane(v: vec4<f32>, j: u32) -> vec4<f32> { return subgroupShuffle(v, j); }
fn group_min(v: u32) -> u32 { return subgroupMin(v); }
fn lanes_where(v: bool) -> vec4<u32> { return subgroupBallot(v); }

// Whether dL/dnocs is read at all. src/backward.rs compiles a variant with
// `false` for losses without a NOCS term, whose walk then skips the NOCS
// blend (a fifth of its work); dL/dnocs is taken as zero there.
const NOCS_GRADIENTS: bool = true;

// chunk.components, read once: a storage load between the atomics of the
// walk would be repeated at every use.
var<private> wanted_components: u32;

// Adds component c of Gaussian g where it is wanted and not zero.
fn add_component(g: u32, c: u32, v: f32) {
    if ((wanted_components >> c) & 1u) != 0u && v != 0.0 {
        add_gradient(V_STRIDE * g + c, v);
    }
}

// Adds components first .. first + 3 (those below V_STRIDE) of Gaussian g.
fn add_components(g: u32, first: u32, v: vec4<f32>) {
    add_component(g, first, v.x);
    if first + 1u < V_STRIDE {
        add_component(g, first + 1u, v.y);
        add_component(g, first + 2u, v.z);
        add_component(g, first + 3u, v.w);
    }
}

// A chunk stays far below lavapipe's 65,535 loop iterations (which count
// every loop of a thread): one per entry.
const BACKWARD_CHUNK_LEN: u32 = 4096u;
// Per-pixel walk state saved between chunks, in vec4s.
const CARRY_STRIDE: u32 = 4u;

// The matrices below hold one quantity of the thread's four pixels: column k
// is channel k (r, g, b, depth, or nocs x, y, z and a zero), lane q pixel q.

// Per pixel, a + w·(b − a).
fn toward(a: mat4x4<f32>, b: mat4x4<f32>, w: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * (b[3] - a[3]));
}

// Per pixel, Σ_k (value_k − behind_k)·v_k.
fn weighted_difference(value: vec4<f32>, behind: mat4x4<f32>, v: mat4x4<f32>) -> vec4<f32> {
    return (value.x - behind[0]) * v[0] + (value.y - behind[1]) * v[1] + (value.z - behind[2]) * v[2] + (value.w - behind[3]) * v[3];
}

// Per pixel, `value` where `on`, else `old`.
fn replaced(old: mat4x4<f32>, value: vec4<f32>, on: vec4<bool>) -> mat4x4<f32> {
    return mat4x4<f32>(
        select(old[0], vec4<f32>(value.x), on),
        select(old[1], vec4<f32>(value.y), on),
        select(old[2], vec4<f32>(value.z), on),
        select(old[3], vec4<f32>(value.w), on),
    );
}

@compute @workgroup_size(TILE_THREADS)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lindex: u32,
    @builtin(subgroup_size) subgroup_size: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    wanted_components = chunk.components;
    sum_lanes = min(subgroup_size, TILE_THREADS);
    let tile = wid.y * frame.tile_count.x + wid.x;
    let list_start = tile_ranges[2u * tile];
    let px = wid.x * TILE_SIZE + lindex % TILE_SIZE;
    let row0 = wid.y * TILE_SIZE + ROWS * (lindex / TILE_SIZE);
    // Rows within the tile's view (Frame.views), where the means are.
    let view_row0 = row0 - TILE_SIZE * view_first_row(wid.y, frame.tile_count.y, frame.views);
    let fpy = vec4<f32>(f32(view_row0)) + vec4<f32>(0.0, 1.0, 2.0, 3.0);

    // The thread's four pixels are the four lanes of every vec4 below (and of
    // every column of the matrices: rgb + depth, or nocs), so the walk is
    // straight-line vector code without per-pixel indexing, which CPU
    // back-ends (lavapipe) would turn into memory gathers.
    // Per pixel: last contributor, dL/d(rgb, depth) and dL/dnocs, dL/dT_final,
    // T_final, and the walk state: T, the blend of everything behind the
    // current entry (INRIA's accum_rec) and the entry just behind.
    var pix = vec4<u32>(0u);
    var last = vec4<u32>(0u);
    var v_rgbd = mat4x4<f32>();
    var v_nocs = v_rgbd;
    var v_final_t = vec4<f32>(0.0);
    var final_t = vec4<f32>(1.0);
    var t = vec4<f32>(1.0);
    var behind_rgbd = v_rgbd;
    var behind_nocs = v_nocs;
    var next_rgbd = v_rgbd;
    var next_nocs = v_nocs;
    var next_alpha = vec4<f32>(0.0);

    for (var q = 0u; q < ROWS; q++) {
        let py = row0 + q;
        // The rows of a batch's band below its view's camera (Frame.views)
        // are padding: they do not exist in that pose's render alone.
        if px < frame.image_size.x && py < frame.image_size.y && view_row0 + q < frame.view_height {
            let p = py * frame.image_size.x + px;
            pix[q] = p;
            let s = pixels[p];
            last[q] = s.last_contributor;
            final_t[q] = s.transmittance;
            t[q] = s.transmittance;
            let v = v_pixels[p];
            v_rgbd[0][q] = v.r;
            v_rgbd[1][q] = v.g;
            v_rgbd[2][q] = v.b;
            v_rgbd[3][q] = v.depth;
            v_nocs[0][q] = v.nocs_x;
            v_nocs[1][q] = v.nocs_y;
            v_nocs[2][q] = v.nocs_z;
            // Through rgb = C + T·background and alpha = 1 − T.
            v_final_t[q] = dot(frame.background.xyz, vec3<f32>(v.r, v.g, v.b)) - v.alpha;
        }
    }
    // The walk of this subgroup (uniform in it): chunk c covers list positions
    // [L − (c+1)·BACKWARD_CHUNK_LEN, L − c·BACKWARD_CHUNK_LEN), L = the
    // largest last contributor of its pixels.
    let group_last = group_max(max(max(last.x, last.y), max(last.z, last.w)));
    let skipped = chunk.index * BACKWARD_CHUNK_LEN;
    if group_last <= skipped {
        return;
    }
    let hi = group_last - skipped;
    let lo = hi - min(hi, BACKWARD_CHUNK_LEN);

    if chunk.index > 0u {
        for (var q = 0u; q < ROWS; q++) {
            if last[q] > 0u {
                let c = CARRY_STRIDE * pix[q];
                let c0 = carry[c];
                let c1 = carry[c + 1u];
                let c2 = carry[c + 2u];
                let c3 = carry[c + 3u];
                for (var k = 0u; k < 4u; k++) {
                    behind_rgbd[k][q] = c0[k];
                    next_rgbd[k][q] = c2[k];
                }
                for (var k = 0u; k < 3u; k++) {
                    behind_nocs[k][q] = c1[k];
                    next_nocs[k][q] = c3[k];
                }
                t[q] = c1.w;
                next_alpha[q] = c3.w;
            }
        }
    }

    // The group's pixel block (centres), for `reaches_rect`.
    let block_lo = vec2<f32>(f32(group_min(px)), f32(group_min(view_row0)));
    let block_hi = vec2<f32>(f32(group_max(px)), f32(group_max(view_row0) + ROWS - 1u));
    for (var batch_hi = hi; batch_hi > lo; batch_hi -= min(subgroup_size, batch_hi - lo)) {
        let count = min(subgroup_size, batch_hi - lo);
        // Lane i holds the entry at list position batch_hi − 1 − i; nocs.w
        // carries its Gaussian index.
        var entry_mean_opacity = vec4<f32>(0.0);
        var entry_conic = entry_mean_opacity;
        var entry_rgb_depth = entry_mean_opacity;
        var entry_nocs = entry_mean_opacity;
        var near = false;
        if lane < count {
            let g = isect_ids[list_start + batch_hi - 1u - lane];
            let p = projected[g];
            entry_mean_opacity = vec4<f32>(p.mean_x, p.mean_y, p.opacity, 0.0);
            entry_conic = vec4<f32>(p.conic_x, p.conic_y, p.conic_z, 0.0);
            entry_rgb_depth = vec4<f32>(p.r, p.g, p.b, p.depth);
            entry_nocs = vec4<f32>(p.nocs_x, p.nocs_y, p.nocs_z, bitcast<f32>(g));
            near = reaches_rect(p, block_lo, block_hi);
        }
        // Lane j's entry is walked iff bit j is set (ascending j: back to front).
        let lanes = lanes_where(near);
        for (var word = 0u; word * 32u < subgroup_size; word++) {
            var bits = lanes[word];
            while bits != 0u {
                let j = 32u * word + countTrailingZeros(bits);
                bits &= bits - 1u;
                // The entry's list position, walking back to front. Every lane
                // takes part in the shuffles (the branch below is the group's).
                let pos = batch_hi - 1u - j;
                let mo = from_lane(entry_mean_opacity, j);
                let co = from_lane(entry_conic, j).xyz;
                let dx = mo.x - f32(px);
                let dy = vec4<f32>(mo.y) - fpy;
                let power = -0.5 * (co.x * dx * dx + co.z * dy * dy) - co.y * dx * dy;
                // Clamped so that masked-out lanes stay finite.
                let gauss = exp(min(power, vec4<f32>(0.0)));
                let raw_alpha = mo.z * gauss;
                let alpha = min(vec4<f32>(0.99), raw_alpha);
                let hit = (vec4<u32>(pos) < last) & (power <= vec4<f32>(0.0)) & (alpha >= vec4<f32>(1.0 / 255.0));
                // Nothing changes for an entry no pixel of the group uses: most of
                // a tile's list misses most of its pixels. Decided per group, so
                // that the group sums below stay in uniform control flow.
                if !group_any(any(hit)) {
                    continue;
                }
                let rgbd = from_lane(entry_rgb_depth, j);
                let nocs_id = from_lane(entry_nocs, j);
                let nocs = vec4<f32>(nocs_id.xyz, 0.0);
                let step_alpha = select(vec4<f32>(0.0), alpha, hit);

                // One division for both uses (T before the entry, and dT_final/dalpha).
                let transmit_inverse = 1.0 / (1.0 - alpha);
                t = select(t, t * transmit_inverse, hit);
                let na = select(vec4<f32>(0.0), next_alpha, hit);
                behind_rgbd = toward(behind_rgbd, next_rgbd, na);
                var v_blend = weighted_difference(rgbd, behind_rgbd, v_rgbd);
                if NOCS_GRADIENTS {
                    behind_nocs = toward(behind_nocs, next_nocs, na);
                    v_blend += weighted_difference(nocs, behind_nocs, v_nocs);
                    next_nocs = replaced(next_nocs, nocs, hit);
                }
                let v_alpha = v_blend * t - final_t * transmit_inverse * v_final_t;
                next_rgbd = replaced(next_rgbd, rgbd, hit);
                next_alpha = select(next_alpha, alpha, hit);

                // Row vector × matrix: per column, the sum over the four pixels.
                let w = step_alpha * t;
                let g_rgbd = w * v_rgbd;
                var g_nocs = vec3<f32>(0.0);
                if NOCS_GRADIENTS {
                    g_nocs = (w * v_nocs).xyz;
                }
                // A capped alpha does not depend on opacity or shape.
                let v_shape = select(vec4<f32>(0.0), v_alpha, hit & (raw_alpha < vec4<f32>(0.99)));
                let g_opacity = dot(gauss, v_shape);
                let v_power = v_shape * mo.z * gauss;
                let g_mean = vec2<f32>(dot(v_power, -co.x * dx - co.y * dy), dot(v_power, -co.z * dy - co.y * dx));
                let g_conic = vec3<f32>(dot(v_power, vec4<f32>(-0.5 * dx * dx)), dot(v_power, -dx * dy), dot(v_power, -0.5 * dy * dy));

                let g = bitcast<u32>(nocs_id.w);
                let s0 = group_sum(vec4<f32>(g_mean, g_conic.xy));
                let s1 = group_sum(vec4<f32>(g_conic.z, g_opacity, g_rgbd.xy));
                let s2 = group_sum(vec4<f32>(g_rgbd.zw, g_nocs.xy));
                var s3 = vec4<f32>(0.0);
                if NOCS_GRADIENTS {
                    s3 = group_sum(vec4<f32>(g_nocs.z, 0.0, 0.0, 0.0));
                }
                if leads_group(lindex) {
                    // In the order of V_MEAN2D .. V_NOCS.
                    add_components(g, 0u, s0);
                    add_components(g, 4u, s1);
                    add_components(g, 8u, s2);
                    add_components(g, 12u, s3);
                }
            }
        }
    }

    if lo > 0u {
        for (var q = 0u; q < ROWS; q++) {
            if last[q] > 0u {
                let c = CARRY_STRIDE * pix[q];
                carry[c] = vec4<f32>(behind_rgbd[0][q], behind_rgbd[1][q], behind_rgbd[2][q], behind_rgbd[3][q]);
                carry[c + 1u] = vec4<f32>(behind_nocs[0][q], behind_nocs[1][q], behind_nocs[2][q], t[q]);
                carry[c + 2u] = vec4<f32>(next_rgbd[0][q], next_rgbd[1][q], next_rgbd[2][q], next_rgbd[3][q]);
                carry[c + 3u] = vec4<f32>(next_nocs[0][q], next_nocs[1][q], next_nocs[2][q], next_alpha[q]);
            }
        }
    }
}
