// bin_common: which fine pixels a coarse pixel averages, shared by
// bin_pixels.wgsl and bin_gradients.wgsl (mirrored by `splat::binning::Binning`).
// Fine index i of F falls into coarse index floor((2i + 1)·C / 2F) of C ≤ F:
// the coarse pixel its centre lies in, in integers so that the GPU, the CPU
// mirror and the refiner's crop agree on every boundary.

struct Binning {
    fine_width: u32,
    fine_height: u32,
    coarse_width: u32,
    coarse_height: u32,
}

@group(0) @binding(0) var<storage, read> binning: Binning;

fn coarse_of(i: u32, fine: u32, coarse: u32) -> u32 {
    return (2u * i + 1u) * coarse / (2u * fine);
}

// The first fine index of coarse index c (fine for c = coarse).
fn first_fine(c: u32, fine: u32, coarse: u32) -> u32 {
    let twice = 2u * c * fine;
    if twice <= coarse {
        return 0u;
    }
    return (twice - coarse + 2u * coarse - 1u) / (2u * coarse);
}
