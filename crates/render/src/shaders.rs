//! The WGSL sources of the forward kernels, each with the shared declarations
//! of `shaders/render_common.wgsl` prepended.

use crate::forward::TileSize;

/// One compute kernel: a name for labels and errors, and its full WGSL source.
#[derive(Clone, Debug)]
pub struct Kernel {
    pub name: &'static str,
    pub source: String,
}

macro_rules! shader_file {
    ($file:literal) => {
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/", $file))
    };
}

const COMMON: &str = shader_file!("render_common.wgsl");
/// The line of render_common.wgsl that [`Kernel::with_tile_size`] sets.
const TILE_SIZE_LINE: &str = "const TILE_SIZE: u32 = 16u;";

impl Kernel {
    /// The kernel for `tile`-pixel tiles (the source says 16).
    fn with_tile_size(mut self, tile: TileSize) -> Self {
        debug_assert!(self.source.contains(TILE_SIZE_LINE), "{} has no TILE_SIZE line", self.name);
        self.source = self.source.replace(TILE_SIZE_LINE, &format!("const TILE_SIZE: u32 = {}u;", tile.pixels()));
        self
    }
}

fn with_common(name: &'static str, body: &str) -> Kernel {
    Kernel { name, source: format!("{COMMON}\n{body}") }
}

pub(crate) fn project(tile: TileSize) -> Kernel {
    with_common("render_project", shader_file!("render_project.wgsl")).with_tile_size(tile)
}

pub(crate) fn tile_count(tile: TileSize) -> Kernel {
    with_common("render_tile_count", shader_file!("render_tile_count.wgsl")).with_tile_size(tile)
}

pub(crate) fn emit_intersections(tile: TileSize) -> Kernel {
    with_common("render_emit_intersections", shader_file!("render_emit_intersections.wgsl")).with_tile_size(tile)
}

pub(crate) fn tile_ranges() -> Kernel {
    with_common("render_tile_ranges", shader_file!("render_tile_ranges.wgsl"))
}

pub(crate) fn chunk_args() -> Kernel {
    with_common("render_chunk_args", shader_file!("render_chunk_args.wgsl"))
}

/// The lines of render_rasterize.wgsl that a device without subgroups
/// compiles differently: each thread walks its tile's list alone, one entry
/// per batch (see the shader's note).
pub(crate) const SUBGROUP_BUILTINS: &str =
    "    @builtin(subgroup_size) subgroup_size: u32,\n    @builtin(subgroup_invocation_id) lane: u32,\n";
pub(crate) const SUBGROUP_SHUFFLE: &str = "fn from_lane(v: vec4<f32>, j: u32) -> vec4<f32> { return subgroupShuffle(v, j); }";
const SUBGROUP_ALL: &str = "fn all_in_group(v: bool) -> bool { return subgroupAll(v); }";
const SUBGROUP_ANY: &str = "fn any_in_group(v: bool) -> bool { return subgroupAny(v); }";
pub(crate) const SUBGROUP_MIN: &str = "fn group_min(v: u32) -> u32 { return subgroupMin(v); }";
pub(crate) const SUBGROUP_MAX: &str = "fn group_max(v: u32) -> u32 { return subgroupMax(v); }";
pub(crate) const SUBGROUP_BALLOT: &str = "fn lanes_where(v: bool) -> vec4<u32> { return subgroupBallot(v); }";
pub(crate) const THREAD_SHUFFLE: &str = "fn from_lane(v: vec4<f32>, j: u32) -> vec4<f32> { return v; }
const subgroup_size = 1u;
const lane = 0u;";
const THREAD_ALL: &str = "fn all_in_group(v: bool) -> bool { return v; }";
const THREAD_ANY: &str = "fn any_in_group(v: bool) -> bool { return v; }";
pub(crate) const THREAD_MIN: &str = "fn group_min(v: u32) -> u32 { return v; }";
pub(crate) const THREAD_MAX: &str = "fn group_max(v: u32) -> u32 { return v; }";
pub(crate) const THREAD_BALLOT: &str = "fn lanes_where(v: bool) -> vec4<u32> { return vec4<u32>(u32(v), 0u, 0u, 0u); }";

/// The forward rasterizer, with subgroups or (`subgroups == false`) without.
pub(crate) fn rasterize(subgroups: bool, tile: TileSize) -> Kernel {
    let source = shader_file!("render_rasterize.wgsl");
    if subgroups {
        return with_common("render_rasterize", source).with_tile_size(tile);
    }
    let fallback = source
        .replace(SUBGROUP_BUILTINS, "")
        .replace(SUBGROUP_SHUFFLE, THREAD_SHUFFLE)
        .replace(SUBGROUP_ALL, THREAD_ALL)
        .replace(SUBGROUP_ANY, THREAD_ANY)
        .replace(SUBGROUP_MIN, THREAD_MIN)
        .replace(SUBGROUP_MAX, THREAD_MAX)
        .replace(SUBGROUP_BALLOT, THREAD_BALLOT);
    with_common("render_rasterize (per-thread batches)", &fallback).with_tile_size(tile)
}

/// Every forward kernel as a device with (or without) subgroups compiles
/// it for `tile`-pixel tiles, for validation tests (naga needs `SUBGROUP`
/// for subgroups).
pub fn forward_kernels(subgroups: bool, tile: TileSize) -> Vec<Kernel> {
    vec![project(tile), tile_count(tile), emit_intersections(tile), tile_ranges(), chunk_args(), rasterize(subgroups, tile)]
}

const BACKWARD_COMMON: &str = shader_file!("backward_common.wgsl");

/// A backward kernel: render_common.wgsl, then backward_common.wgsl, then its body.
fn with_backward_common(name: &'static str, body: &str) -> Kernel {
    Kernel { name, source: format!("{COMMON}\n{BACKWARD_COMMON}\n{body}") }
}

/// With native f32 atomics and subgroups; `backward::BackwardVariant` rewrites it for the fallbacks.
pub(crate) fn backward_rasterize(tile: TileSize) -> Kernel {
    with_backward_common("backward_rasterize", shader_file!("backward_rasterize.wgsl")).with_tile_size(tile)
}

pub(crate) fn backward_project_2d() -> Kernel {
    with_backward_common("backward_project_2d", shader_file!("backward_project_2d.wgsl"))
}

pub(crate) fn backward_project_3d() -> Kernel {
    with_backward_common("backward_project_3d", shader_file!("backward_project_3d.wgsl"))
}

pub(crate) fn backward_reduce_pose() -> Kernel {
    with_backward_common("backward_reduce_pose", shader_file!("backward_reduce_pose.wgsl"))
}

const LOSS_COMMON: &str = shader_file!("loss_common.wgsl");

/// A loss kernel: render_common.wgsl (`Pixel`, `linear_index`), then loss_common.wgsl, then its body.
fn with_loss_common(name: &'static str, body: &str) -> Kernel {
    Kernel { name, source: format!("{COMMON}\n{LOSS_COMMON}\n{body}") }
}

pub(crate) fn loss_pointwise() -> Kernel {
    with_loss_common("loss_pointwise", shader_file!("loss_pointwise.wgsl"))
}

pub(crate) fn loss_blur() -> Kernel {
    with_loss_common("loss_blur", shader_file!("loss_blur.wgsl"))
}

pub(crate) fn loss_ssim() -> Kernel {
    with_loss_common("loss_ssim", shader_file!("loss_ssim.wgsl"))
}

pub(crate) fn loss_gradient() -> Kernel {
    with_loss_common("loss_gradient", shader_file!("loss_gradient.wgsl"))
}

pub(crate) fn loss_reduce() -> Kernel {
    with_loss_common("loss_reduce", shader_file!("loss_reduce.wgsl"))
}

/// Every loss kernel, for validation tests.
pub fn loss_kernels() -> Vec<Kernel> {
    vec![loss_pointwise(), loss_blur(), loss_ssim(), loss_gradient(), loss_reduce()]
}

const BIN_COMMON: &str = shader_file!("bin_common.wgsl");

/// A binning kernel: render_common.wgsl (`Pixel`, `linear_index`), then bin_common.wgsl, then its body.
fn with_bin_common(name: &'static str, body: &str) -> Kernel {
    Kernel { name, source: format!("{COMMON}\n{BIN_COMMON}\n{body}") }
}

pub(crate) fn bin_pixels() -> Kernel {
    with_bin_common("bin_pixels", shader_file!("bin_pixels.wgsl"))
}

pub(crate) fn bin_gradients() -> Kernel {
    with_bin_common("bin_gradients", shader_file!("bin_gradients.wgsl"))
}

/// Both binning kernels, for validation tests.
pub fn binning_kernels() -> Vec<Kernel> {
    vec![bin_pixels(), bin_gradients()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rasterizer_fallback_rewrites_its_lines() {
        let source = shader_file!("render_rasterize.wgsl");
        for line in [SUBGROUP_BUILTINS, SUBGROUP_SHUFFLE, SUBGROUP_ALL, SUBGROUP_ANY, SUBGROUP_MIN, SUBGROUP_MAX, SUBGROUP_BALLOT] {
            assert_eq!(source.matches(line).count(), 1, "{line}");
        }
        let fallback = rasterize(false, TileSize::Px8).source;
        assert!(!fallback.contains("subgroup_invocation_id") && !fallback.contains("subgroupShuffle"));
        assert!(!fallback.contains("subgroupAll") && !fallback.contains("subgroupAny"));
        assert!(!fallback.contains("subgroupMin") && !fallback.contains("subgroupMax") && !fallback.contains("subgroupBallot"));
        for line in [THREAD_SHUFFLE, THREAD_ALL, THREAD_ANY] {
            assert!(fallback.contains(line), "{line}");
        }
    }

    #[test]
    fn the_tiled_kernels_get_the_tile_size_and_the_common_source_says_16() {
        assert_eq!(COMMON.matches(TILE_SIZE_LINE).count(), 1);
        for tile in [TileSize::Px8, TileSize::Px16] {
            let line = format!("const TILE_SIZE: u32 = {}u;", tile.pixels());
            let kernels = [
                project(tile),
                tile_count(tile),
                emit_intersections(tile),
                rasterize(true, tile),
                rasterize(false, tile),
                backward_rasterize(tile),
            ];
            for kernel in kernels {
                assert_eq!(kernel.source.matches(&line).count(), 1, "{} at {}", kernel.name, tile.pixels());
            }
        }
    }
}
