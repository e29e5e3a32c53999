// Projection backward, first stage, per Gaussian: the colour (SH basis and the
// clamp), opacity (sigmoid and the low-pass's scale), NOCS colour, 2D mean,
// depth and conic, back to camera-frame quantities (docs/renderer.md,
// projection steps 5, 6, 8, 10–12).
// Inputs:  frame, wanted, projected[] (visibility, conic, opacity, the clamped
//          colour), means[], sh[], v_projected[] (the rasterizer's output),
//          poses[] (each view's, Frame.views).
// Outputs: v_sh[] (when wanted.sh; only the evaluated degrees),
//          v_opacity_logits[] (when wanted.geometry; both for one view only),
//          v_camera[e] for the 3D stage, per projected entry e (Gaussian i
//          in view b at e = b·num_gaussians + i). Culled entries write only
//          v_camera (zeros); the host zeroes v_sh and v_opacity_logits first.
// Dispatch: linear over the projected entries, 256 threads per workgroup
//           (see linear_index).

@group(0) @binding(0) var<storage, read> frame_in: Frame;
@group(0) @binding(1) var<storage, read> wanted_in: Wanted;
@group(0) @binding(2) var<storage, read> projected: array<Projected>;
@group(0) @binding(3) var<storage, read> means: array<f32>;
@group(0) @binding(4) var<storage, read> sh: array<f32>;
@group(0) @binding(5) var<storage, read> v_projected: array<f32>;
@group(0) @binding(6) var<storage, read_write> v_sh: array<f32>;
@group(0) @binding(7) var<storage, read_write> v_opacity_logits: array<f32>;
@group(0) @binding(8) var<storage, read_write> v_camera: array<CameraGradient>;
@group(0) @binding(9) var<storage, read> poses: array<ViewPose>;

const C0: f32 = 0.28209479177387814;
const C1: f32 = 0.4886025119029199;
const C2 = array<f32, 5>(1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396);
const C3 = array<f32, 7>(-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658, 1.445305721320277, -0.5900435899266435);

// INRIA's real SH basis Y_k(dir) (the polynomials of splat::sh::basis).
fn sh_basis(d: vec3<f32>) -> array<f32, 16> {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    return array<f32, 16>(
        C0,
        -C1 * y, C1 * z, -C1 * x,
        C2[0] * x * y, C2[1] * y * z, C2[2] * (2.0 * zz - xx - yy), C2[3] * x * z, C2[4] * (xx - yy),
        C3[0] * y * (3.0 * xx - yy), C3[1] * x * y * z, C3[2] * y * (4.0 * zz - xx - yy),
        C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy), C3[4] * x * (4.0 * zz - xx - yy),
        C3[5] * z * (xx - yy), C3[6] * x * (xx - 3.0 * yy),
    );
}

// ∇Y_k at dir as a point of ℝ³ (splat::sh::basis_gradient).
fn sh_basis_gradient(d: vec3<f32>) -> array<vec3<f32>, 16> {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    return array<vec3<f32>, 16>(
        vec3<f32>(0.0),
        vec3<f32>(0.0, -C1, 0.0), vec3<f32>(0.0, 0.0, C1), vec3<f32>(-C1, 0.0, 0.0),
        C2[0] * vec3<f32>(y, x, 0.0),
        C2[1] * vec3<f32>(0.0, z, y),
        C2[2] * vec3<f32>(-2.0 * x, -2.0 * y, 4.0 * z),
        C2[3] * vec3<f32>(z, 0.0, x),
        C2[4] * vec3<f32>(2.0 * x, -2.0 * y, 0.0),
        C3[0] * vec3<f32>(6.0 * x * y, 3.0 * xx - 3.0 * yy, 0.0),
        C3[1] * vec3<f32>(y * z, x * z, x * y),
        C3[2] * vec3<f32>(-2.0 * x * y, 4.0 * zz - xx - 3.0 * yy, 8.0 * y * z),
        C3[3] * vec3<f32>(-6.0 * x * z, -6.0 * y * z, 6.0 * zz - 3.0 * xx - 3.0 * yy),
        C3[4] * vec3<f32>(4.0 * zz - 3.0 * xx - yy, -2.0 * x * y, 8.0 * x * z),
        C3[5] * vec3<f32>(2.0 * x * z, -2.0 * y * z, xx - yy),
        C3[6] * vec3<f32>(3.0 * xx - 3.0 * yy, -6.0 * x * y, 0.0),
    );
}

// The inverse of a 2×2 matrix (WGSL has no built-in one).
fn inverse2(m: mat2x2<f32>) -> mat2x2<f32> {
    return mat2x2<f32>(vec2<f32>(m[1][1], -m[0][1]), vec2<f32>(-m[1][0], m[0][0])) * (1.0 / determinant(m));
}

// sh_k of Gaussian i dotted with dL/drgb.
fn sh_weight(i: u32, k: u32, v_rgb: vec3<f32>) -> f32 {
    let at = 3u * (i * frame.sh_coeffs + k);
    return dot(vec3<f32>(sh[at], sh[at + 1u], sh[at + 2u]), v_rgb);
}

// Components first..first + 2 of projected entry e's gradient.
fn v_component3(e: u32, first: u32) -> vec3<f32> {
    let at = V_STRIDE * e + first;
    return vec3<f32>(v_projected[at], v_projected[at + 1u], v_projected[at + 2u]);
}

// Read once into private copies: on CPU back-ends (lavapipe) every storage
// load is a gather, repeated at each use.
var<private> frame: Frame;
var<private> wanted: Wanted;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    frame = frame_in;
    wanted = wanted_in;
    let e = linear_index(gid, nwg);
    if e >= projected_entries(frame) {
        return;
    }
    let view_index = e / frame.num_gaussians;
    let i = e - view_index * frame.num_gaussians;
    frame = view_frame(frame, poses[view_index]);
    let p = projected[e];
    if p.radius == 0u {
        v_camera[e] = CameraGradient(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
        return;
    }
    let mu = vec3<f32>(means[3u * i], means[3u * i + 1u], means[3u * i + 2u]);

    // Colour: rgb = max(Σ_k sh_k·Y_k(dir) + 0.5, 0); a clamped channel is 0.
    let v_rgb = select(v_component3(e, V_RGB), vec3<f32>(0.0), vec3<f32>(p.r, p.g, p.b) <= vec3<f32>(0.0));
    let view = mu - frame.cam_center_obj.xyz;
    let distance = length(view);
    let dir = view / distance;
    if wanted.sh != 0u {
        let basis = sh_basis(dir);
        for (var k = 0u; k < (frame.sh_degree + 1u) * (frame.sh_degree + 1u); k++) {
            let at = 3u * (i * frame.sh_coeffs + k);
            v_sh[at] = basis[k] * v_rgb.x;
            v_sh[at + 1u] = basis[k] * v_rgb.y;
            v_sh[at + 2u] = basis[k] * v_rgb.z;
        }
    }
    // Σ_k (sh_k · v_rgb)·∇Y_k, unrolled: an array indexed by the loop counter
    // would live in memory on CPU back-ends (lavapipe), a gather per read.
    let g = sh_basis_gradient(dir);
    var v_dir = vec3<f32>(0.0);
    if frame.sh_degree > 0u {
        v_dir += sh_weight(i, 1u, v_rgb) * g[1] + sh_weight(i, 2u, v_rgb) * g[2] + sh_weight(i, 3u, v_rgb) * g[3];
        if frame.sh_degree > 1u {
            v_dir += sh_weight(i, 4u, v_rgb) * g[4] + sh_weight(i, 5u, v_rgb) * g[5] + sh_weight(i, 6u, v_rgb) * g[6]
                + sh_weight(i, 7u, v_rgb) * g[7] + sh_weight(i, 8u, v_rgb) * g[8];
            if frame.sh_degree > 2u {
                v_dir += sh_weight(i, 9u, v_rgb) * g[9] + sh_weight(i, 10u, v_rgb) * g[10] + sh_weight(i, 11u, v_rgb) * g[11]
                    + sh_weight(i, 12u, v_rgb) * g[12] + sh_weight(i, 13u, v_rgb) * g[13] + sh_weight(i, 14u, v_rgb) * g[14]
                    + sh_weight(i, 15u, v_rgb) * g[15];
            }
        }
    }
    // Through dir = view/|view|.
    let v_view = (v_dir - dir * dot(dir, v_dir)) / distance;

    // The rasterizer's opacity is sigmoid(logit)·scale; the scale depends on
    // Σ2 only where the low-pass has a box filter (step 5).
    let conic = mat2x2<f32>(vec2<f32>(p.conic_x, p.conic_y), vec2<f32>(p.conic_y, p.conic_z));
    let v_opacity = v_projected[V_STRIDE * e + V_OPACITY];
    var opacity_scale = 1.0;
    var v_cov2_opacity = mat2x2<f32>(vec2<f32>(0.0), vec2<f32>(0.0));
    if any(frame.low_pass_total != frame.low_pass_native) {
        // Σ2 + total = conic⁻¹; scale = sqrt(det(Σ2 + native)/det(Σ2 + total))
        // and d log det(M) = tr(M⁻¹·dM).
        let cov_total = inverse2(conic);
        let extra = frame.low_pass_total - frame.low_pass_native;
        let cov_native = cov_total - mat2x2<f32>(vec2<f32>(extra.x, 0.0), vec2<f32>(0.0, extra.y));
        opacity_scale = sqrt(determinant(cov_native) / determinant(cov_total));
        v_cov2_opacity = (inverse2(cov_native) - conic) * (0.5 * v_opacity * p.opacity);
    }
    if wanted.geometry != 0u {
        let sigmoid = p.opacity / opacity_scale;
        v_opacity_logits[i] = v_opacity * opacity_scale * sigmoid * (1.0 - sigmoid);
    }

    // NOCS = (μ − lo)/(hi − lo), the box a constant; a flat axis maps to 0.5.
    let lo = frame.nocs_min.xyz;
    let hi = frame.nocs_max.xyz;
    let v_nocs = select(vec3<f32>(0.0), v_component3(e, V_NOCS) / (hi - lo), hi > lo);

    // mean2d = (fx·x/z + cx, fy·y/z + cy), depth = z.
    let pc = frame_rotation() * mu + frame.translation.xyz;
    let v_mean2d = vec2<f32>(v_projected[V_STRIDE * e + V_MEAN2D], v_projected[V_STRIDE * e + V_MEAN2D + 1u]);
    let fx = frame.focal.x;
    let fy = frame.focal.y;
    let v_p = vec3<f32>(
        fx / pc.z * v_mean2d.x,
        fy / pc.z * v_mean2d.y,
        -(fx * pc.x * v_mean2d.x + fy * pc.y * v_mean2d.y) / (pc.z * pc.z) + v_projected[V_STRIDE * e + V_DEPTH],
    );

    // conic = Σ2⁻¹: dL/dΣ2 = −conic·(dL/dconic)·conic, the off-diagonal
    // gradient of `power` split over both entries.
    let vc = v_component3(e, V_CONIC);
    let v_conic = mat2x2<f32>(vec2<f32>(vc.x, 0.5 * vc.y), vec2<f32>(0.5 * vc.y, vc.z));
    let v_cov2 = (conic * v_conic * conic) * -1.0 + v_cov2_opacity;

    v_camera[e] = CameraGradient(
        vec4<f32>(v_p, 1.0),
        vec4<f32>(v_cov2[0][0], 2.0 * v_cov2[0][1], v_cov2[1][1], 0.0),
        vec4<f32>(v_view, 0.0),
        vec4<f32>(v_view + v_nocs, 0.0),
    );
}
