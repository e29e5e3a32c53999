// recon_adam: one Adam step (Kingma & Ba, with the PyTorch bias correction
// 3DGS uses) over one parameter group of the model, in place:
//     m ← β1·m + (1 − β1)·g,   v ← β2·v + (1 − β2)·g²,
//     p ← p − lr · (m / c1) / (√(v / c2) + ε),   c1 = 1 − β1^t, c2 = 1 − β2^t.
// The host mirror is `AdamState::step` in crates/recon/src/adam.rs.
//
// Inputs:  step (parameters: rows, floats per row, the learning rates, β1, β2,
//          ε, the bias corrections c1 and c2 computed on the host, the
//          isotropic-penalty factor),
//          grads: ∂L/∂p as the backward wrote it, rows × width f32 (GpuModel's layout).
// Outputs: params, m, v (rows × width f32 each), read-modify-written.
// Dispatch: one thread per row (Gaussian), workgroups of 256 along x, rows
//          past 65,535 workgroups continue along y (`grid_width` workgroups per y).
//
// The first `lead_len` floats of a row take `lead_lr`, the rest `rest_lr`
// (SH: the DC coefficient's three colours vs the higher degrees).
// With `isotropic_norm` ≠ 0 (only for the log-scales group, width 3) the
// gradient of the isotropic-scale penalty
//     weight · mean over rows and axes of |s_a − mean(s)|,   s = exp(p),
// is added to g first, `isotropic_norm` = weight / (3 · rows). A thread owns
// a whole row so that it reads the row's three scales before writing them.

struct Step {
    rows: u32,
    width: u32,
    lead_len: u32,
    grid_width: u32,
    lead_lr: f32,
    rest_lr: f32,
    beta1: f32,
    beta2: f32,
    epsilon: f32,
    correction1: f32,
    correction2: f32,
    isotropic_norm: f32,
}

const WORKGROUP: u32 = 256u;

@group(0) @binding(0) var<storage, read> step: Step;
@group(0) @binding(1) var<storage, read> grads: array<f32>;
@group(0) @binding(2) var<storage, read_write> params: array<f32>;
@group(0) @binding(3) var<storage, read_write> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;

// ∂/∂p_a of the penalty for the row starting at `base` (width 3).
fn isotropic_gradient(base: u32, a: u32) -> f32 {
    let s = exp(vec3<f32>(params[base], params[base + 1u], params[base + 2u]));
    let mean = (s.x + s.y + s.z) / 3.0;
    // sign(0) = 0: an axis at the mean pulls nowhere.
    let signs = sign(s - vec3<f32>(mean));
    let mean_sign = (signs.x + signs.y + signs.z) / 3.0;
    return step.isotropic_norm * (signs[a] - mean_sign) * s[a];
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let row = (group.y * step.grid_width + group.x) * WORKGROUP + local;
    if row >= step.rows {
        return;
    }
    let base = row * step.width;
    var penalty = vec3<f32>(0.0);
    if step.isotropic_norm != 0.0 {
        penalty = vec3<f32>(isotropic_gradient(base, 0u), isotropic_gradient(base, 1u), isotropic_gradient(base, 2u));
    }
    for (var c = 0u; c < step.width; c += 1u) {
        let j = base + c;
        var g = grads[j];
        if c < 3u {
            g += penalty[c];
        }
        let m_j = step.beta1 * m[j] + (1.0 - step.beta1) * g;
        let v_j = step.beta2 * v[j] + (1.0 - step.beta2) * g * g;
        m[j] = m_j;
        v[j] = v_j;
        let lr = select(step.rest_lr, step.lead_lr, c < step.lead_len);
        params[j] -= lr * (m_j / step.correction1) / (sqrt(v_j / step.correction2) + step.epsilon);
    }
}
