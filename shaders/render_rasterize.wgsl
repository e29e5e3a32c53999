// Tile rasterization, one chunk of every tile's list: the per-pixel loop of
// docs/renderer.md over entries [chunk.start, chunk.start + CHUNK_LEN) of the
// tile's list, front to back, with early termination; entries whose ellipse
// misses a subgroup's pixel block (reaches_rect) are skipped by that subgroup.
// Inputs:  frame, chunk (where in the lists this dispatch starts),
//          projected[], isect_ids[] (sorted by tile, then depth),
//          tile_ranges[2t], tile_ranges[2t + 1] (start, end).
// Outputs: pixels[] (row-major, the views' bands one below the other). A tile's first chunk starts from T = 1;
//          later ones continue from the stored state; the one that reaches
//          the end of its list adds T·background, and those past it return.
// Dispatch: (tiles_x, tiles_y) workgroups of TILE_THREADS threads (64 for
//          16 × 16 tiles, 16 for 8 × 8), each thread ROWS = 4 pixels of the tile;
//          once per chunk, indirect (zero workgroups for the chunks no list
//          reaches: render_chunk_args.wgsl).

struct Chunk {
    // Offset into every tile's list where this dispatch starts, a multiple of CHUNK_LEN.
    start: u32,
}

@group(0) @binding(0) var<storage, read> frame: Frame;
@group(0) @binding(1) var<storage, read> projected: array<Projected>;
@group(0) @binding(2) var<storage, read> isect_ids: array<u32>;
@group(0) @binding(3) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(4) var<storage, read_write> pixels: array<Pixel>;
@group(1) @binding(0) var<storage, read> chunk: Chunk;


// The tile's list is walked in batches of one entry per subgroup lane: each
// lane loads its entry into registers and the walk takes entry j from lane j.
// Register shuffles, unlike workgroup memory, cost CPU back-ends (lavapipe)
// no gathers, and no barrier is needed. Without subgroups, src/forward.rs
// rewrites these three lines and drops the two subgroup builtins of `main`, so
// that each thread walks the list alone in batches of one entry.
fn from_lane(v: vec4<f32>, j: u32) -> vec4<f32> { return subgroupShuffle(v, j); }
fn all_in_group(v: bool) -> bool { return subgroupAll(v); }
fn any_in_group(v: bool) -> bool { return subgroupAny(v); }
fn group_min(v: u32) -> u32 { return subgroupMin(v); }
fn group_max(v: u32) -> u32 { return subgroupMax(v); }
fn lanes_where(v: bool) -> vec4<u32> { return subgroupBallot(v); }

@compute @workgroup_size(TILE_THREADS)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lindex: u32,
    @builtin(subgroup_size) subgroup_size: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let tile = wid.y * frame.tile_count.x + wid.x;
    let list_start = tile_ranges[2u * tile];
    let list_end = tile_ranges[2u * tile + 1u];
    let list_len = list_end - list_start;
    let is_first = chunk.start == 0u;
    // Most tiles' lists end before the later chunks: their state stays as stored.
    if !is_first && chunk.start >= list_len {
        return;
    }
    let is_last = chunk.start + CHUNK_LEN >= list_len;
    let begin = list_start + chunk.start;
    let end = min(begin + CHUNK_LEN, list_end);
    let px = wid.x * TILE_SIZE + lindex % TILE_SIZE;
    let row0 = wid.y * TILE_SIZE + ROWS * (lindex / TILE_SIZE);
    // Rows within the tile's view (Frame.views), where the means are.
    let view_row0 = row0 - TILE_SIZE * view_first_row(wid.y, frame.tile_count.y, frame.views);
    let fpy = vec4<f32>(f32(view_row0)) + vec4<f32>(0.0, 1.0, 2.0, 3.0);

    // The thread's four pixels are the four lanes of every vec4 below, so
    // that each entry serves four pixels in straight-line vector code.
    var t = vec4<f32>(1.0);
    var r = vec4<f32>(0.0);
    var g = r;
    var b = r;
    var d = r;
    var nx = r;
    var ny = r;
    var nz = r;
    var last = vec4<u32>(0u);
    var done = vec4<bool>(true);
    for (var q = 0u; q < ROWS; q++) {
        let py = row0 + q;
        if px < frame.image_size.x && py < frame.image_size.y {
            done[q] = false;
            if !is_first {
                let s = pixels[py * frame.image_size.x + px];
                t[q] = s.transmittance;
                r[q] = s.r;
                g[q] = s.g;
                b[q] = s.b;
                d[q] = s.depth;
                nx[q] = s.nocs_x;
                ny[q] = s.nocs_y;
                nz[q] = s.nocs_z;
                last[q] = s.last_contributor;
                done[q] = s.done != 0u;
            }
        }
    }

    let fpx = f32(px);
    // The group's pixel block (centres), for `reaches_rect`.
    let block_lo = vec2<f32>(f32(group_min(px)), f32(group_min(view_row0)));
    let block_hi = vec2<f32>(f32(group_max(px)), f32(group_max(view_row0) + ROWS - 1u));
    for (var batch_begin = begin; batch_begin < end; batch_begin += subgroup_size) {
        if all_in_group(all(done)) {
            break;
        }
        var mean_opacity = vec4<f32>(0.0);
        var conic = mean_opacity;
        var rgb_depth = mean_opacity;
        var nocs = mean_opacity;
        var near = false;
        let k = batch_begin + lane;
        if k < end {
            let p = projected[isect_ids[k]];
            mean_opacity = vec4<f32>(p.mean_x, p.mean_y, p.opacity, 0.0);
            conic = vec4<f32>(p.conic_x, p.conic_y, p.conic_z, 0.0);
            rgb_depth = vec4<f32>(p.r, p.g, p.b, p.depth);
            nocs = vec4<f32>(p.nocs_x, p.nocs_y, p.nocs_z, 0.0);
            near = reaches_rect(p, block_lo, block_hi);
        }
        // Lane j's entry is walked iff bit j is set; bits ascend with j, so
        // the walk keeps the list order.
        let lanes = lanes_where(near);
        for (var word = 0u; word * 32u < subgroup_size; word++) {
            var bits = lanes[word];
            while bits != 0u {
                let j = 32u * word + countTrailingZeros(bits);
                bits &= bits - 1u;
                // Every lane takes part in the shuffles: the branch below is
                // taken by the whole group, the others only mask.
                let mo = from_lane(mean_opacity, j);
                let co = from_lane(conic, j);
                let dx = mo.x - fpx;
                let dy = vec4<f32>(mo.y) - fpy;
                let power = -0.5 * (co.x * dx * dx + co.z * dy * dy) - co.y * dx * dy;
                // Clamped so that lanes that miss stay finite.
                let alpha = min(vec4<f32>(0.99), mo.z * exp(min(power, vec4<f32>(0.0))));
                let hit = !done & (power <= vec4<f32>(0.0)) & (alpha >= vec4<f32>(1.0 / 255.0));
                // Most of a tile's list misses most of its pixels.
                if !any_in_group(any(hit)) {
                    continue;
                }
                let rd = from_lane(rgb_depth, j);
                let nc = from_lane(nocs, j);
                let test_t = t * (1.0 - alpha);
                let stops = hit & (test_t < vec4<f32>(1e-4));
                done = done | stops;
                let adds = hit & !stops;
                let weight = select(vec4<f32>(0.0), alpha * t, adds);
                r += weight * rd.x;
                g += weight * rd.y;
                b += weight * rd.z;
                d += weight * rd.w;
                nx += weight * nc.x;
                ny += weight * nc.y;
                nz += weight * nc.z;
                t = select(t, test_t, adds);
                // Position in the whole tile list, one past this entry.
                last = select(last, vec4<u32>(batch_begin + j + 1u - list_start), adds);
            }
        }
    }

    for (var q = 0u; q < ROWS; q++) {
        let py = row0 + q;
        if px < frame.image_size.x && py < frame.image_size.y {
            var out = Pixel(r[q], g[q], b[q], d[q], 0.0, nx[q], ny[q], nz[q], t[q], last[q], u32(done[q]));
            if is_last {
                let rgb = vec3<f32>(r[q], g[q], b[q]) + t[q] * frame.background.xyz;
                out.r = rgb.x;
                out.g = rgb.y;
                out.b = rgb.z;
                out.alpha = 1.0 - t[q];
            }
            pixels[py * frame.image_size.x + px] = out;
        }
    }
}
