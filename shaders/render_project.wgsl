// Projection: docs/renderer.md steps 1–12 for every Gaussian in every view.
// Inputs:  frame (parameters), poses[b] (view b's pose), the model's
//          parameter arrays (flat f32).
// Outputs: for entry e = b·num_gaussians + i (Gaussian i in view b, see
//          Frame.views): projected[e], its mean in view b's own pixels, its
//          tile rectangle within view b's band of tile rows; depth_keys[e]
//          = poses[b].view_key | the bits of the camera depth (positive f32
//          bits sort like the floats) relative to view b's depth_key_base, or
//          CULLED_KEY; depth_ids[e] = e, the values that the stable depth
//          sort carries.
// Dispatch: linear over the entries, 256 threads per workgroup (see linear_index).

@group(0) @binding(0) var<storage, read> frame_in: Frame;
@group(0) @binding(1) var<storage, read> means: array<f32>;
@group(0) @binding(2) var<storage, read> log_scales: array<f32>;
@group(0) @binding(3) var<storage, read> rotations: array<f32>;
@group(0) @binding(4) var<storage, read> opacity_logits: array<f32>;
@group(0) @binding(5) var<storage, read> sh: array<f32>;
@group(0) @binding(6) var<storage, read_write> projected: array<Projected>;
@group(0) @binding(7) var<storage, read_write> depth_keys: array<u32>;
@group(0) @binding(8) var<storage, read_write> depth_ids: array<u32>;
@group(0) @binding(9) var<storage, read> poses: array<ViewPose>;

const SH_C0: f32 = 0.28209479177387814;
const SH_C1: f32 = 0.4886025119029199;
const SH_C2 = array<f32, 5>(1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396);
const SH_C3 = array<f32, 7>(-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658, 1.445305721320277, -0.5900435899266435);

fn sh_coeff(i: u32, k: u32) -> vec3<f32> {
    let base = (i * frame.sh_coeffs + k) * 3u;
    return vec3<f32>(sh[base], sh[base + 1u], sh[base + 2u]);
}

// INRIA's real SH basis (utils/sh_utils.py), signs included.
fn sh_colour(i: u32, dir: vec3<f32>) -> vec3<f32> {
    var c = SH_C0 * sh_coeff(i, 0u);
    if frame.sh_degree > 0u {
        let x = dir.x;
        let y = dir.y;
        let z = dir.z;
        c += -SH_C1 * y * sh_coeff(i, 1u) + SH_C1 * z * sh_coeff(i, 2u) - SH_C1 * x * sh_coeff(i, 3u);
        if frame.sh_degree > 1u {
            let xx = x * x;
            let yy = y * y;
            let zz = z * z;
            let xy = x * y;
            let yz = y * z;
            let xz = x * z;
            c += SH_C2[0] * xy * sh_coeff(i, 4u)
                + SH_C2[1] * yz * sh_coeff(i, 5u)
                + SH_C2[2] * (2.0 * zz - xx - yy) * sh_coeff(i, 6u)
                + SH_C2[3] * xz * sh_coeff(i, 7u)
                + SH_C2[4] * (xx - yy) * sh_coeff(i, 8u);
            if frame.sh_degree > 2u {
                c += SH_C3[0] * y * (3.0 * xx - yy) * sh_coeff(i, 9u)
                    + SH_C3[1] * xy * z * sh_coeff(i, 10u)
                    + SH_C3[2] * y * (4.0 * zz - xx - yy) * sh_coeff(i, 11u)
                    + SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * sh_coeff(i, 12u)
                    + SH_C3[4] * x * (4.0 * zz - xx - yy) * sh_coeff(i, 13u)
                    + SH_C3[5] * z * (xx - yy) * sh_coeff(i, 14u)
                    + SH_C3[6] * x * (xx - 3.0 * yy) * sh_coeff(i, 15u);
            }
        }
    }
    return max(c + 0.5, vec3<f32>(0.0));
}

fn culled() -> Projected {
    return Projected(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0u, 0u, 0u, 0u, 0u);
}

// Tile range [floor(lo/T), floor(hi/T)) clamped to [0, count], as u32.
fn tile_bound(v: f32, count: u32) -> u32 {
    return u32(clamp(floor(v / f32(TILE_SIZE)), 0.0, f32(count)));
}

// Read once into private copies: on CPU back-ends (lavapipe) every storage
// load is a gather, repeated at each use.
var<private> frame: Frame;
var<private> pose: ViewPose;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    frame = frame_in;
    let e = linear_index(gid, nwg);
    if e >= projected_entries(frame) {
        return;
    }
    depth_ids[e] = e;
    depth_keys[e] = CULLED_KEY;
    projected[e] = culled();
    let view = e / frame.num_gaussians;
    let i = e - view * frame.num_gaussians;
    pose = poses[view];

    let mu = vec3<f32>(means[3u * i], means[3u * i + 1u], means[3u * i + 2u]);
    let r_cam = mat3x3<f32>(pose.rot_row0.xyz, pose.rot_row1.xyz, pose.rot_row2.xyz); // columns = rows of R, i.e. Rᵀ
    let rot = transpose(r_cam);
    let p = rot * mu + pose.translation.xyz;
    if p.z <= frame.near {
        return;
    }

    // Step 1: Σ = Rg·diag(s²)·Rgᵀ from the normalised (w, x, y, z) quaternion.
    let q = normalize(vec4<f32>(rotations[4u * i], rotations[4u * i + 1u], rotations[4u * i + 2u], rotations[4u * i + 3u]));
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    let rg = mat3x3<f32>(
        vec3<f32>(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        vec3<f32>(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
        vec3<f32>(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)),
    );
    let s = exp(vec3<f32>(log_scales[3u * i], log_scales[3u * i + 1u], log_scales[3u * i + 2u]));
    let m = rg * mat3x3<f32>(vec3<f32>(s.x, 0.0, 0.0), vec3<f32>(0.0, s.y, 0.0), vec3<f32>(0.0, 0.0, s.z));
    let sigma = m * transpose(m);
    // Step 3.
    let sigma_cam = rot * sigma * transpose(rot);

    // Step 4: the clamped point enters only J.
    let fx = frame.focal.x;
    let fy = frame.focal.y;
    let cx = frame.principal.x;
    let cy = frame.principal.y;
    let width = f32(frame.image_size.x);
    let height = f32(frame.view_height);
    let tan_fovx = 0.5 * width / fx;
    let tan_fovy = 0.5 * height / fy;
    let lim_x_pos = (width - cx) / fx + 0.3 * tan_fovx;
    let lim_x_neg = cx / fx + 0.3 * tan_fovx;
    let lim_y_pos = (height - cy) / fy + 0.3 * tan_fovy;
    let lim_y_neg = cy / fy + 0.3 * tan_fovy;
    let tx = p.z * clamp(p.x / p.z, -lim_x_neg, lim_x_pos);
    let ty = p.z * clamp(p.y / p.z, -lim_y_neg, lim_y_pos);
    let j0 = vec3<f32>(fx / p.z, 0.0, -fx * tx / (p.z * p.z));
    let j1 = vec3<f32>(0.0, fy / p.z, -fy * ty / (p.z * p.z));

    // Step 5: Σ2 = J·Σc·Jᵀ (Σc symmetric) plus the low-pass.
    let sj0 = sigma_cam * j0;
    let sj1 = sigma_cam * j1;
    let a_plain = dot(j0, sj0);
    let b = dot(j0, sj1);
    let c_plain = dot(j1, sj1);
    let a = a_plain + frame.low_pass_total.x;
    let c = c_plain + frame.low_pass_total.y;

    // Step 6.
    let det = a * c - b * b;
    if det <= 0.0 {
        return;
    }
    // Step 11's opacity, which steps 7 and 9 need.
    var opacity = 1.0 / (1.0 + exp(-opacity_logits[i]));
    if any(frame.low_pass_total != frame.low_pass_native) {
        let native = frame.low_pass_native;
        opacity *= sqrt(((a_plain + native.x) * (c_plain + native.y) - b * b) / det);
    }
    // Step 7: alpha ≥ 1/255 exactly where d² ≤ τ; that ellipse's bounding box.
    let tau = 2.0 * log(255.0 * opacity);
    if !(tau > 0.0) {
        return;
    }
    let extent = sqrt(tau * vec2<f32>(a, c));
    // Step 8.
    let view_rows = frame.tile_count.y / frame.views;
    let u = fx * p.x / p.z + cx;
    let v = fy * p.y / p.z + cy;
    // Step 9, within the band.
    let x_min = tile_bound(u - extent.x, frame.tile_count.x);
    let x_max = tile_bound(u + extent.x + f32(TILE_SIZE), frame.tile_count.x);
    let y_min = tile_bound(v - extent.y, view_rows) + view * view_rows;
    let y_max = tile_bound(v + extent.y + f32(TILE_SIZE), view_rows) + view * view_rows;
    if x_max <= x_min || y_max <= y_min {
        return;
    }

    // Steps 10 and 12.
    let rgb = sh_colour(i, normalize(mu - pose.cam_center_obj.xyz));
    // A flat axis of the NOCS box maps to its middle.
    let lo = frame.nocs_min.xyz;
    let hi = frame.nocs_max.xyz;
    let nocs = select(vec3<f32>(0.5), (mu - lo) / (hi - lo), hi > lo);

    projected[e] = Projected(
        u, v,
        c / det, -b / det, a / det,
        opacity, p.z,
        rgb.x, rgb.y, rgb.z,
        nocs.x, nocs.y, nocs.z,
        u32(ceil(max(extent.x, extent.y))),
        x_min, y_min, x_max, y_max,
    );
    let z_bits = max(bitcast<u32>(p.z), pose.depth_key_base);
    depth_keys[e] = pose.view_key | min(z_bits - pose.depth_key_base, pose.depth_key_max);
}
