// Tile rasterization, one chunk of every tile's list: the per-pixel loop of
// docs/renderer.md over entries [chunk.start, chunk.start + CHUNK_LEN) of the
// tile's list, front to back, with early termination.
// Inputs:  frame, chunk (which part of the lists, first/last flags),
//          projected[], isect_ids[] (sorted by tile, then depth),
//          tile_ranges[2t], tile_ranges[2t + 1] (start, end).
// Outputs: pixels[] (row-major). The first chunk starts from T = 1; later ones
//          continue from the stored state; the last one adds T·background.
// Dispatch: (tiles_x, tiles_y) workgroups of 16 × 16 threads, one per pixel;
//          once per chunk.

struct Chunk {
    // Offset into every tile's list where this dispatch starts.
    start: u32,
    is_first: u32,
    is_last: u32,
}

@group(0) @binding(0) var<storage, read> frame: Frame;
@group(0) @binding(1) var<storage, read> projected: array<Projected>;
@group(0) @binding(2) var<storage, read> isect_ids: array<u32>;
@group(0) @binding(3) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(4) var<storage, read_write> pixels: array<Pixel>;
@group(1) @binding(0) var<storage, read> chunk: Chunk;

const BATCH: u32 = 256u;

// One batch of the tile's list, loaded cooperatively by the workgroup.
var<workgroup> batch_mean: array<vec2<f32>, BATCH>;
var<workgroup> batch_conic_opacity: array<vec4<f32>, BATCH>;
var<workgroup> batch_rgb_depth: array<vec4<f32>, BATCH>;
var<workgroup> batch_nocs: array<vec4<f32>, BATCH>;
// Threads of this workgroup whose pixel has stopped (or lies outside the image).
var<workgroup> done_count: atomic<u32>;
var<workgroup> done_snapshot: u32;

@compute @workgroup_size(16, 16)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(local_invocation_index) lindex: u32,
) {
    let px = wid.x * TILE_SIZE + lid.x;
    let py = wid.y * TILE_SIZE + lid.y;
    let inside = px < frame.image_size.x && py < frame.image_size.y;
    let pix = py * frame.image_size.x + px;
    let tile = wid.y * frame.tile_count.x + wid.x;

    let list_start = tile_ranges[2u * tile];
    let list_end = tile_ranges[2u * tile + 1u];
    let begin = min(list_start + chunk.start, list_end);
    let end = min(begin + CHUNK_LEN, list_end);
    // Most tiles' lists end before the later chunks: their state stays as stored.
    if begin == end && chunk.is_first == 0u && chunk.is_last == 0u {
        return;
    }

    var t = 1.0;
    var c = vec3<f32>(0.0);
    var d = 0.0;
    var n = vec3<f32>(0.0);
    var last = 0u;
    var done = !inside;
    if inside && chunk.is_first == 0u {
        let s = pixels[pix];
        t = s.transmittance;
        c = vec3<f32>(s.r, s.g, s.b);
        d = s.depth;
        n = vec3<f32>(s.nocs_x, s.nocs_y, s.nocs_z);
        last = s.last_contributor;
        done = s.done != 0u;
    }

    if lindex == 0u {
        atomicStore(&done_count, 0u);
    }
    workgroupBarrier();
    if done {
        atomicAdd(&done_count, 1u);
    }

    let num_batches = (end - begin + BATCH - 1u) / BATCH;
    let fpix = vec2<f32>(f32(px), f32(py));

    for (var batch = 0u; batch < num_batches; batch++) {
        // Also keeps the loads below from overwriting a batch still being read.
        workgroupBarrier();
        if lindex == 0u {
            done_snapshot = atomicLoad(&done_count);
        }
        if workgroupUniformLoad(&done_snapshot) == BATCH {
            break;
        }
        let batch_begin = begin + batch * BATCH;
        let k = batch_begin + lindex;
        if k < end {
            let p = projected[isect_ids[k]];
            batch_mean[lindex] = vec2<f32>(p.mean_x, p.mean_y);
            batch_conic_opacity[lindex] = vec4<f32>(p.conic_x, p.conic_y, p.conic_z, p.opacity);
            batch_rgb_depth[lindex] = vec4<f32>(p.r, p.g, p.b, p.depth);
            batch_nocs[lindex] = vec4<f32>(p.nocs_x, p.nocs_y, p.nocs_z, 0.0);
        }
        workgroupBarrier();
        if !done {
            let count = min(BATCH, end - batch_begin);
            for (var j = 0u; j < count; j++) {
                let delta = batch_mean[j] - fpix;
                let co = batch_conic_opacity[j];
                let power = -0.5 * (co.x * delta.x * delta.x + co.z * delta.y * delta.y) - co.y * delta.x * delta.y;
                if power > 0.0 {
                    continue;
                }
                let alpha = min(0.99, co.w * exp(power));
                if alpha < 1.0 / 255.0 {
                    continue;
                }
                let test_t = t * (1.0 - alpha);
                if test_t < 1e-4 {
                    done = true;
                    break;
                }
                let weight = alpha * t;
                let rd = batch_rgb_depth[j];
                c += weight * rd.xyz;
                d += weight * rd.w;
                n += weight * batch_nocs[j].xyz;
                t = test_t;
                // Position in the whole tile list, one past this entry.
                last = batch_begin - list_start + j + 1u;
            }
            if done {
                atomicAdd(&done_count, 1u);
            }
        }
    }

    if !inside {
        return;
    }
    var out = Pixel(c.x, c.y, c.z, d, 0.0, n.x, n.y, n.z, t, last, u32(done));
    if chunk.is_last != 0u {
        let rgb = c + t * frame.background.xyz;
        out.r = rgb.x;
        out.g = rgb.y;
        out.b = rgb.z;
        out.alpha = 1.0 - t;
    }
    pixels[pix] = out;
}
