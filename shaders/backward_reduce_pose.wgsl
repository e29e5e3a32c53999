// The pose gradient: sums the per-workgroup dL/dR, dL/dt of the projection
// backward in a fixed order and maps them onto the twists τ = [ρ, φ] at τ = 0
// of exp(τ)·T (left) and T·exp(τ) (right), T = cam_from_obj.
// Inputs:  frame, poses[b] (view b's R, t), count (W partials per view),
//          pose_partials[12·(b·W + w) ..] (dL/dR row-major, dL/dt).
// Outputs: twists[12·b .. 12·b + 6] = dL/dτ_left of view b, then dL/dτ_right.
// Dispatch: one workgroup of 256 threads per view (workgroup x = b).

struct Count {
    num_partials: u32,
}

@group(0) @binding(0) var<storage, read> frame_in: Frame;
@group(0) @binding(1) var<storage, read> count: Count;
@group(0) @binding(2) var<storage, read> pose_partials: array<f32>;
@group(0) @binding(3) var<storage, read_write> twists: array<f32>;
@group(0) @binding(4) var<storage, read> poses: array<ViewPose>;

// View b's Frame (`frame_rotation` reads it).
var<private> frame: Frame;

const WORKGROUP: u32 = 256u;
var<workgroup> shared_v_rotation: array<mat3x3<f32>, WORKGROUP>;
var<workgroup> shared_v_translation: array<vec3<f32>, WORKGROUP>;

// (a₂₁ − a₁₂, a₀₂ − a₂₀, a₁₀ − a₀₁) (row, column): the Frobenius products
// ⟨a, hat(e_k)⟩ with the generators of so(3).
fn generator_products(a: mat3x3<f32>) -> vec3<f32> {
    return vec3<f32>(a[1][2] - a[2][1], a[2][0] - a[0][2], a[0][1] - a[1][0]);
}

@compute @workgroup_size(256)
fn main(@builtin(local_invocation_index) lindex: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let view = wid.x;
    frame = view_frame(frame_in, poses[view]);
    var v_r = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    var v_t = vec3<f32>(0.0);
    for (var w = lindex; w < count.num_partials; w += WORKGROUP) {
        let at = 12u * (view * count.num_partials + w);
        // Row-major in the buffer, columns in WGSL.
        v_r += transpose(mat3x3<f32>(
            vec3<f32>(pose_partials[at], pose_partials[at + 1u], pose_partials[at + 2u]),
            vec3<f32>(pose_partials[at + 3u], pose_partials[at + 4u], pose_partials[at + 5u]),
            vec3<f32>(pose_partials[at + 6u], pose_partials[at + 7u], pose_partials[at + 8u]),
        ));
        v_t += vec3<f32>(pose_partials[at + 9u], pose_partials[at + 10u], pose_partials[at + 11u]);
    }
    shared_v_rotation[lindex] = v_r;
    shared_v_translation[lindex] = v_t;
    for (var stride = WORKGROUP / 2u; stride > 0u; stride /= 2u) {
        workgroupBarrier();
        if lindex < stride {
            shared_v_rotation[lindex] += shared_v_rotation[lindex + stride];
            shared_v_translation[lindex] += shared_v_translation[lindex + stride];
        }
    }
    if lindex != 0u {
        return;
    }
    let g_r = shared_v_rotation[0];
    let g_t = shared_v_translation[0];
    let r = frame_rotation();
    let t = frame.translation.xyz;
    // Left: d(exp(τ)·T) moves t by ρ + φ × t and R by hat(φ)·R, so
    // dL/dρ = dL/dt, dL/dφ = t × dL/dt + ⟨dL/dR·Rᵀ, hat(e_k)⟩.
    let left_rho = g_t;
    let left_phi = cross(t, g_t) + generator_products(g_r * transpose(r));
    // Right: d(T·exp(τ)) moves t by R·ρ and R by R·hat(φ).
    let right_rho = transpose(r) * g_t;
    let right_phi = generator_products(transpose(r) * g_r);
    let out = 12u * view;
    for (var a = 0u; a < 3u; a++) {
        twists[out + a] = left_rho[a];
        twists[out + 3u + a] = left_phi[a];
        twists[out + 6u + a] = right_rho[a];
        twists[out + 9u + a] = right_phi[a];
    }
}
