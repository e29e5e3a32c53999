//! naga validation of every WGSL kernel of the crate, as the device compiles
//! it (shared declarations prepended), with no optional capability: kernels
//! must not need float atomics or subgroups to run, nor read uniforms. The
//! rasterizer is also validated as a device with subgroups compiles it, and
//! the tiled kernels at both tile sizes.

use render::TileSize;

const TILE_SIZES: [TileSize; 2] = [TileSize::Px8, TileSize::Px16];

fn validate(name: &str, source: &str) {
    let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name} does not parse:\n{}", e.emit_to_string(source)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name} does not validate:\n{}", e.emit_to_string(source)));
    // Parameters are read-only storage: lavapipe recompiles a kernel whose
    // uniform values reach a branch, with every new value (see
    // `render::params_buffer`).
    for (_, global) in module.global_variables.iter() {
        assert!(global.space != naga::AddressSpace::Uniform, "{name}: `{:?}` is a uniform", global.name);
    }
}

#[test]
fn forward_kernels_validate() {
    for tile in TILE_SIZES {
        let kernels = render::shaders::forward_kernels(false, tile);
        assert_eq!(kernels.len(), 6);
        for kernel in &kernels {
            validate(kernel.name, &kernel.source);
        }
    }
}

/// The rasterizers' workgroup is the tile: 64 threads of four pixels at 16 × 16, 16 at 8 × 8.
#[test]
fn rasterizer_workgroups_cover_their_tile() {
    for tile in TILE_SIZES {
        let kernels = render::shaders::forward_kernels(false, tile);
        let variant = render::BackwardVariant { atomics: render::FloatAtomics::CompareExchange, subgroups: false, tile_size: tile };
        let backward = render::backward::kernels(variant);
        for kernel in kernels.iter().chain(&backward).filter(|k| k.name.contains("rasterize")) {
            let module = naga::front::wgsl::parse_str(&kernel.source).expect("parses");
            let entry = module.entry_points.iter().find(|e| e.name == "main").expect("main");
            let pixels = tile.pixels();
            assert_eq!(entry.workgroup_size, [pixels * pixels / 4, 1, 1], "{} at {pixels} px", kernel.name);
        }
    }
}

/// The rasterizer as a device with subgroups compiles it.
#[test]
fn forward_kernels_validate_with_subgroups() {
    use naga::valid::{Capabilities, ShaderStages, SubgroupOperationSet, ValidationFlags, Validator};
    for kernel in TILE_SIZES.into_iter().flat_map(|tile| render::shaders::forward_kernels(true, tile)) {
        let module = naga::front::wgsl::parse_str(&kernel.source)
            .unwrap_or_else(|e| panic!("{} does not parse:\n{}", kernel.name, e.emit_to_string(&kernel.source)));
        Validator::new(ValidationFlags::all(), Capabilities::SUBGROUP)
            .subgroup_stages(ShaderStages::COMPUTE)
            .subgroup_operations(SubgroupOperationSet::all())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{} does not validate:\n{}", kernel.name, e.emit_to_string(&kernel.source)));
    }
}

#[test]
fn sort_and_scan_kernels_validate() {
    let kernels: Vec<_> = render::sort::shader_sources().iter().chain(render::scan::shader_sources()).collect();
    assert!(kernels.len() >= 4);
    for (name, source) in kernels {
        validate(name, source);
    }
}

#[test]
fn loss_kernels_validate() {
    let kernels = render::shaders::loss_kernels();
    assert_eq!(kernels.len(), 5);
    for kernel in &kernels {
        validate(kernel.name, &kernel.source);
    }
}

/// The variant without optional features; the others are validated in
/// tests/backward.rs.
#[test]
fn backward_kernels_validate() {
    for tile_size in TILE_SIZES {
        let variant = render::BackwardVariant { atomics: render::FloatAtomics::CompareExchange, subgroups: false, tile_size };
        let kernels = render::backward::kernels(variant);
        assert_eq!(kernels.len(), 5);
        for kernel in &kernels {
            validate(kernel.name, &kernel.source);
        }
    }
}

#[test]
fn binning_kernels_validate() {
    let kernels = render::shaders::binning_kernels();
    assert_eq!(kernels.len(), 2);
    for kernel in &kernels {
        validate(kernel.name, &kernel.source);
    }
}
