//! SSIM as the 3DGS training code computes it (`utils/loss_utils.py`): per
//! channel, an 11 × 11 Gaussian window with σ = 1.5, 'same' size with zero
//! padding, C1 = 0.01², C2 = 0.03², averaged over pixels and channels; in
//! f64, with its gradient. One CPU implementation for the reference loss and
//! for the reconstruction's quality metrics.

const SSIM_C1: f64 = 0.01 * 0.01;
const SSIM_C2: f64 = 0.03 * 0.03;
const WINDOW_RADIUS: usize = 5;
const WINDOW_SIGMA: f64 = 1.5;

/// SSIM of `a` against `b` (3DGS's `ssim`, mean over pixels and channels) and
/// its gradient with respect to `a`. Both images are `width × height`, row-major.
pub fn ssim(a: &[[f64; 3]], b: &[[f64; 3]], width: usize, height: usize) -> (f64, Vec<[f64; 3]>) {
    masked_ssim(a, b, width, height, &vec![true; width * height])
}

/// [`ssim`] with the map averaged over the `counted` pixels only (the
/// windows still see every pixel); 1 with a zero gradient when none counts.
pub fn masked_ssim(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    width: usize,
    height: usize,
    counted: &[bool],
) -> (f64, Vec<[f64; 3]>) {
    let blur = |plane: &[f64]| gaussian_blur(plane, width, height);
    let n = width * height;
    let counted_pixels = counted.iter().filter(|&&c| c).count();
    if counted_pixels == 0 {
        return (1.0, vec![[0.0; 3]; n]);
    }
    let norm = 1.0 / (3 * counted_pixels) as f64;
    let mut total = 0.0;
    let mut grad = vec![[0.0; 3]; n];
    for ch in 0..3 {
        let x: Vec<f64> = a.iter().map(|p| p[ch]).collect();
        let y: Vec<f64> = b.iter().map(|p| p[ch]).collect();
        let product =
            |u: &[f64], v: &[f64]| -> Vec<f64> { u.iter().zip(v).map(|(p, q)| p * q).collect() };
        let (mu_x, mu_y) = (blur(&x), blur(&y));
        let (e_xx, e_yy, e_xy) = (
            blur(&product(&x, &x)),
            blur(&product(&y, &y)),
            blur(&product(&x, &y)),
        );

        // dSSIM/d(mu_x), d(E[x²]), d(E[xy]) per window, before the blur's adjoint.
        let mut v_mu_x = vec![0.0; n];
        let mut v_e_xx = vec![0.0; n];
        let mut v_e_xy = vec![0.0; n];
        for p in (0..n).filter(|&p| counted[p]) {
            let (mx, my) = (mu_x[p], mu_y[p]);
            let var_x = e_xx[p] - mx * mx;
            let var_y = e_yy[p] - my * my;
            let cov = e_xy[p] - mx * my;
            let a1 = 2.0 * mx * my + SSIM_C1;
            let a2 = 2.0 * cov + SSIM_C2;
            let b1 = mx * mx + my * my + SSIM_C1;
            let b2 = var_x + var_y + SSIM_C2;
            let s = a1 * a2 / (b1 * b2);
            total += s;
            v_mu_x[p] = norm
                * ((2.0 * my * a2 - 2.0 * my * a1) / (b1 * b2)
                    - s * (2.0 * mx / b1 - 2.0 * mx / b2));
            v_e_xx[p] = norm * (-s / b2);
            v_e_xy[p] = norm * (2.0 * a1 / (b1 * b2));
        }
        // The zero-padded blur with a symmetric window is its own adjoint.
        let (g_mu, g_xx, g_xy) = (blur(&v_mu_x), blur(&v_e_xx), blur(&v_e_xy));
        for p in 0..n {
            grad[p][ch] = g_mu[p] + 2.0 * x[p] * g_xx[p] + y[p] * g_xy[p];
        }
    }
    (total * norm, grad)
}

/// The normalised 11-tap Gaussian (σ = 1.5) of the SSIM window; the 2D
/// window is its outer product.
fn window() -> [f64; 2 * WINDOW_RADIUS + 1] {
    let mut w: [f64; 2 * WINDOW_RADIUS + 1] = std::array::from_fn(|i| {
        let d = i as f64 - WINDOW_RADIUS as f64;
        (-d * d / (2.0 * WINDOW_SIGMA * WINDOW_SIGMA)).exp()
    });
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= sum);
    w
}

/// 'Same'-size 2D convolution with the SSIM window and zeros outside the
/// image (what `conv2d(padding = 5)` does), done separably.
fn gaussian_blur(plane: &[f64], width: usize, height: usize) -> Vec<f64> {
    let w = window();
    let r = WINDOW_RADIUS as isize;
    let taps = |len: usize, i: usize| {
        let i = i as isize;
        ((i - r).max(0)..(i + r + 1).min(len as isize))
            .map(move |j| (j as usize, w[(j - i + r) as usize]))
    };
    let mut rows = vec![0.0; plane.len()];
    for y in 0..height {
        for x in 0..width {
            rows[y * width + x] = taps(width, x)
                .map(|(j, wj)| wj * plane[y * width + j])
                .sum();
        }
    }
    let mut out = vec![0.0; plane.len()];
    for y in 0..height {
        for x in 0..width {
            out[y * width + x] = taps(height, y)
                .map(|(j, wj)| wj * rows[j * width + x])
                .sum();
        }
    }
    out
}
