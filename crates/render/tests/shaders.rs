//! naga validation of every WGSL kernel of the crate, as the device compiles
//! it (shared declarations prepended), with no optional capability: kernels
//! must not need float atomics or subgroups to run, nor read uniforms. The
//! rasterizer is also validated as a device with subgroups compiles it.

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
    let kernels = render::shaders::forward_kernels(false);
    assert_eq!(kernels.len(), 6);
    for kernel in &kernels {
        validate(kernel.name, &kernel.source);
    }
}

/// The rasterizer as a device with subgroups compiles it.
#[test]
fn forward_kernels_validate_with_subgroups() {
    use naga::valid::{Capabilities, ShaderStages, SubgroupOperationSet, ValidationFlags, Validator};
    for kernel in render::shaders::forward_kernels(true) {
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
    let variant = render::BackwardVariant { atomics: render::FloatAtomics::CompareExchange, subgroups: false };
    let kernels = render::backward::kernels(variant);
    assert_eq!(kernels.len(), 5);
    for kernel in &kernels {
        validate(kernel.name, &kernel.source);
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
