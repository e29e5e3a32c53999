// The rasterizers' indirect dispatch arguments. A tile list is walked in
// chunks, one dispatch each (a loop must stay below lavapipe's limit), and the
// host, which knows only the total intersection count, records as many
// chunks as that count could need; most tile lists are far shorter. This
// gives chunk c the whole tile grid where the longest list reaches into it
// (chunk 0 always: it writes the background) and zero workgroups elsewhere,
// so that the chunks no tile needs cost nothing.
// Inputs:  frame (tile_count), chunks (per rasterizer: chunks recorded and
//          entries per chunk), tile_ranges[] (start, end per tile).
// Outputs: args[3c .. 3c + 2] = workgroups (x, y, z) of forward chunk c for
//          c < chunks.forward, then those of the backward's chunks.
// Dispatch: one workgroup.

struct Chunks {
    forward: u32,
    forward_len: u32,
    backward: u32,
    backward_len: u32,
}

@group(0) @binding(0) var<storage, read> frame: Frame;
@group(0) @binding(1) var<storage, read> chunks: Chunks;
@group(0) @binding(2) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(3) var<storage, read_write> args: array<u32>;

var<workgroup> longest: atomic<u32>;

@compute @workgroup_size(256)
fn main(@builtin(local_invocation_index) thread: u32) {
    let tiles = frame.tile_count.x * frame.tile_count.y;
    var len = 0u;
    for (var t = thread; t < tiles; t += 256u) {
        len = max(len, tile_ranges[2u * t + 1u] - tile_ranges[2u * t]);
    }
    atomicMax(&longest, len);
    workgroupBarrier();
    let longest_len = atomicLoad(&longest);
    for (var c = thread; c < chunks.forward + chunks.backward; c += 256u) {
        let forward = c < chunks.forward;
        let index = select(c - chunks.forward, c, forward);
        let chunk_len = select(chunks.backward_len, chunks.forward_len, forward);
        let needed = index == 0u || index * chunk_len < longest_len;
        let groups = select(vec2<u32>(0u), frame.tile_count, needed);
        args[3u * c] = groups.x;
        args[3u * c + 1u] = groups.y;
        args[3u * c + 2u] = 1u;
    }
}
