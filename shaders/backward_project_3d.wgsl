// Projection backward, second stage, per Gaussian: through the projection
// Jacobian J (with its clamp), Σc = R·Σ·Rᵀ and Σ = Rg·diag(s²)·Rgᵀ to the 3D
// mean, log-scales and raw quaternion (docs/renderer.md, projection steps
// 1–5), and the Gaussian's share of dL/dR and dL/dt of cam_from_obj, summed
// over the workgroup.
// Inputs:  frame, wanted, means[], log_scales[], rotations[], v_camera[]
//          (the first stage's output, per projected entry), poses[] (each
//          view's, Frame.views).
// Outputs: v_means[], v_log_scales[], v_rotations[] (when wanted.geometry,
//          for one view only; the host zeroes them first, culled Gaussians
//          keep 0); pose_partials[12·(b·W + w) ..] = the sum over workgroup w's
//          Gaussians in view b of dL/dR (9, row-major) and dL/dt (3) of view
//          b's pose, W = ceil(num_gaussians / 256).
// Dispatch: per view b (workgroup z = b), linear over Gaussians, 256 threads
//           per workgroup (see linear_index): no workgroup spans two views.

@group(0) @binding(0) var<storage, read> frame_in: Frame;
@group(0) @binding(1) var<storage, read> wanted_in: Wanted;
@group(0) @binding(2) var<storage, read> means: array<f32>;
@group(0) @binding(3) var<storage, read> log_scales: array<f32>;
@group(0) @binding(4) var<storage, read> rotations: array<f32>;
@group(0) @binding(5) var<storage, read> v_camera: array<CameraGradient>;
@group(0) @binding(6) var<storage, read_write> v_means: array<f32>;
@group(0) @binding(7) var<storage, read_write> v_log_scales: array<f32>;
@group(0) @binding(8) var<storage, read_write> v_rotations: array<f32>;
@group(0) @binding(9) var<storage, read_write> pose_partials: array<f32>;
@group(0) @binding(10) var<storage, read> poses: array<ViewPose>;

const WORKGROUP: u32 = 256u;
var<workgroup> shared_v_rotation: array<mat3x3<f32>, WORKGROUP>;
var<workgroup> shared_v_translation: array<vec3<f32>, WORKGROUP>;

// Rotation matrix of the unit quaternion q = (w, x, y, z).
fn quaternion_matrix(q: vec4<f32>) -> mat3x3<f32> {
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    return mat3x3<f32>(
        vec3<f32>(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        vec3<f32>(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
        vec3<f32>(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)),
    );
}

// dL/d(w, x, y, z) from dL/dRg of `quaternion_matrix`; e(r, c) = v[c][r].
fn quaternion_matrix_vjp(q: vec4<f32>, v: mat3x3<f32>) -> vec4<f32> {
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    return 2.0 * vec4<f32>(
        -z * v[1][0] + y * v[2][0] + z * v[0][1] - x * v[2][1] - y * v[0][2] + x * v[1][2],
        y * v[1][0] + z * v[2][0] + y * v[0][1] - 2.0 * x * v[1][1] - w * v[2][1] + z * v[0][2] + w * v[1][2] - 2.0 * x * v[2][2],
        -2.0 * y * v[0][0] + x * v[1][0] + w * v[2][0] + x * v[0][1] + z * v[2][1] - w * v[0][2] + z * v[1][2] - 2.0 * y * v[2][2],
        -2.0 * z * v[0][0] - w * v[1][0] + x * v[2][0] + w * v[0][1] - 2.0 * z * v[1][1] + y * v[2][1] + x * v[0][2] + y * v[1][2],
    );
}

// Gaussian i's dL/dR and dL/dt as projected entry e, writing its parameter
// gradients on the way.
fn gaussian_backward(i: u32, e: u32) -> mat4x3<f32> {
    let vc = v_camera[e];
    // Culled: no gradient (the host zeroed the parameter gradients).
    if vc.v_p_visible.w == 0.0 {
        return mat4x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    }
    let r = frame_rotation();
    let t = frame.translation.xyz;
    let mu = vec3<f32>(means[3u * i], means[3u * i + 1u], means[3u * i + 2u]);
    let p = r * mu + t;

    let raw_q = vec4<f32>(rotations[4u * i], rotations[4u * i + 1u], rotations[4u * i + 2u], rotations[4u * i + 3u]);
    let q = normalize(raw_q);
    let rg = quaternion_matrix(q);
    let s = exp(vec3<f32>(log_scales[3u * i], log_scales[3u * i + 1u], log_scales[3u * i + 2u]));
    let m = rg * mat3x3<f32>(vec3<f32>(s.x, 0.0, 0.0), vec3<f32>(0.0, s.y, 0.0), vec3<f32>(0.0, 0.0, s.z));
    let sigma = m * transpose(m);
    let sigma_cam = r * sigma * transpose(r);

    // J with the clamp of projection step 4 (the same expressions as the forward).
    let fx = frame.focal.x;
    let fy = frame.focal.y;
    let width = f32(frame.image_size.x);
    let height = f32(frame.image_size.y);
    let tan_fovx = 0.5 * width / fx;
    let tan_fovy = 0.5 * height / fy;
    let lim_x_pos = (width - frame.principal.x) / fx + 0.3 * tan_fovx;
    let lim_x_neg = frame.principal.x / fx + 0.3 * tan_fovx;
    let lim_y_pos = (height - frame.principal.y) / fy + 0.3 * tan_fovy;
    let lim_y_neg = frame.principal.y / fy + 0.3 * tan_fovy;
    let ratio = vec2<f32>(p.x / p.z, p.y / p.z);
    let clamped_ratio = clamp(ratio, vec2<f32>(-lim_x_neg, -lim_y_neg), vec2<f32>(lim_x_pos, lim_y_pos));
    let clamped = clamped_ratio != ratio;
    let tx = p.z * clamped_ratio.x;
    let ty = p.z * clamped_ratio.y;
    let z2 = p.z * p.z;
    // J as a 2×3 matrix: three columns of (row 0, row 1).
    let jac = mat3x2<f32>(
        vec2<f32>(fx / p.z, 0.0),
        vec2<f32>(0.0, fy / p.z),
        vec2<f32>(-fx * tx / z2, -fy * ty / z2),
    );

    // Σ2 = J·Σc·Jᵀ.
    let v_cov2 = mat2x2<f32>(
        vec2<f32>(vc.v_cov2d.x, 0.5 * vc.v_cov2d.y),
        vec2<f32>(0.5 * vc.v_cov2d.y, vc.v_cov2d.z),
    );
    let v_cov_cam = transpose(jac) * v_cov2 * jac;
    let v_jac = 2.0 * v_cov2 * jac * sigma_cam;

    var v_p = vc.v_p_visible.xyz;
    v_p.z += v_jac[0][0] * (-fx / z2) + v_jac[1][1] * (-fy / z2);
    // A clamped tx is z·limit, so J[0][2] = −fx·limit/z.
    if clamped.x {
        v_p.z += v_jac[2][0] * (-jac[2][0] / p.z);
    } else {
        v_p.x += v_jac[2][0] * (-fx / z2);
        v_p.z += v_jac[2][0] * (-2.0 * jac[2][0] / p.z);
    }
    if clamped.y {
        v_p.z += v_jac[2][1] * (-jac[2][1] / p.z);
    } else {
        v_p.y += v_jac[2][1] * (-fy / z2);
        v_p.z += v_jac[2][1] * (-2.0 * jac[2][1] / p.z);
    }

    if wanted.geometry != 0u {
        let v_mean = vc.v_mean_direct.xyz + transpose(r) * v_p;
        let v_cov_obj = transpose(r) * v_cov_cam * r;
        // Σ = M·Mᵀ with M = Rg·diag(s).
        let v_m = 2.0 * v_cov_obj * m;
        let v_scale = vec3<f32>(dot(v_m[0], rg[0]), dot(v_m[1], rg[1]), dot(v_m[2], rg[2]));
        let v_rg = mat3x3<f32>(v_m[0] * s.x, v_m[1] * s.y, v_m[2] * s.z);
        let v_unit_q = quaternion_matrix_vjp(q, v_rg);
        let v_raw_q = (v_unit_q - q * dot(q, v_unit_q)) / length(raw_q);
        for (var a = 0u; a < 3u; a++) {
            v_means[3u * i + a] = v_mean[a];
            v_log_scales[3u * i + a] = v_scale[a] * s[a];
        }
        for (var a = 0u; a < 4u; a++) {
            v_rotations[4u * i + a] = v_raw_q[a];
        }
    }

    // p = R·μ + t, Σc = R·Σ·Rᵀ, c_obj = −Rᵀ·t with dL/dc_obj = −v_view.
    let v_centre = -vc.v_view.xyz;
    let v_rotation = outer(v_p, mu) + 2.0 * v_cov_cam * r * sigma - outer(t, v_centre);
    let v_translation = v_p - r * v_centre;
    return mat4x3<f32>(v_rotation[0], v_rotation[1], v_rotation[2], v_translation);
}

// a·bᵀ.
fn outer(a: vec3<f32>, b: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(a * b.x, a * b.y, a * b.z);
}

// Read once into private copies: on CPU back-ends (lavapipe) every storage
// load is a gather, repeated at each use.
var<private> frame: Frame;
var<private> wanted: Wanted;

@compute @workgroup_size(256)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lindex: u32,
) {
    frame = frame_in;
    wanted = wanted_in;
    let view = wid.z;
    frame = view_frame(frame, poses[view]);
    let i = linear_index(gid, nwg);
    var pose = mat4x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    if i < frame.num_gaussians {
        pose = gaussian_backward(i, view * frame.num_gaussians + i);
    }
    if wanted.pose == 0u {
        return;
    }
    shared_v_rotation[lindex] = mat3x3<f32>(pose[0], pose[1], pose[2]);
    shared_v_translation[lindex] = pose[3];
    // Tree reduction in a fixed order: the same sum on every run.
    for (var stride = WORKGROUP / 2u; stride > 0u; stride /= 2u) {
        workgroupBarrier();
        if lindex < stride {
            shared_v_rotation[lindex] += shared_v_rotation[lindex + stride];
            shared_v_translation[lindex] += shared_v_translation[lindex + stride];
        }
    }
    let group = wid.x + wid.y * nwg.x;
    let num_groups = (frame.num_gaussians + WORKGROUP - 1u) / WORKGROUP;
    if lindex == 0u && group < num_groups {
        let v_r = shared_v_rotation[0];
        let at = 12u * (view * num_groups + group);
        for (var row = 0u; row < 3u; row++) {
            for (var col = 0u; col < 3u; col++) {
                pose_partials[at + 3u * row + col] = v_r[col][row];
            }
            pose_partials[at + 9u + row] = shared_v_translation[0][row];
        }
    }
}
