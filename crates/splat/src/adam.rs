//! Adam (Kingma & Ba) with the bias correction PyTorch and 3DGS use: the
//! one update rule of the project. Reconstruction steps the Gaussians with
//! it in f32 (the host mirror of its GPU kernel, `recon::AdamState`), the
//! refiner its pose twist, exposure and GS-light colours in f64
//! (`refine`'s moments); each keeps its moments in the layout it needs.

use nalgebra::RealField;

/// The hyper-parameters of every parameter group.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig<T> {
    pub beta1: T,
    pub beta2: T,
    pub epsilon: T,
}

impl<T: RealField + Copy> Default for AdamConfig<T> {
    /// 3DGS's: β = (0.9, 0.999), ε = 1e-15.
    fn default() -> Self {
        Self { beta1: nalgebra::convert(0.9), beta2: nalgebra::convert(0.999), epsilon: nalgebra::convert(1e-15) }
    }
}

impl<T: RealField + Copy> AdamConfig<T> {
    /// The bias corrections `(1 − β1^t, 1 − β2^t)` after `step` = t steps
    /// (a GPU kernel gets them from here, so both sides divide by the same numbers).
    pub fn corrections(&self, step: i32) -> (T, T) {
        (T::one() - self.beta1.powi(step), T::one() - self.beta2.powi(step))
    }

    /// Moves one parameter's moments `m`, `v` by its gradient `g` and returns
    /// its step `−lr·m̂/(√v̂ + ε)`, with `corrections` of the current step count.
    pub fn update(&self, m: &mut T, v: &mut T, g: T, lr: T, (correction1, correction2): (T, T)) -> T {
        *m = self.beta1 * *m + (T::one() - self.beta1) * g;
        *v = self.beta2 * *v + (T::one() - self.beta2) * g * g;
        let m_hat = *m / correction1;
        let v_hat = *v / correction2;
        -lr * m_hat / (v_hat.sqrt() + self.epsilon)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_step_matches_a_hand_computed_update() {
        let config = AdamConfig { beta1: 0.9, beta2: 0.999, epsilon: 1e-8 };
        let (mut m, mut v) = (0.0f64, 0.0f64);
        let first = config.update(&mut m, &mut v, 1.0, 0.01, config.corrections(1));
        assert!((first + 0.01).abs() < 1e-9, "the first step is the rate against the gradient: {first}");
        let second = config.update(&mut m, &mut v, -2.0, 0.01, config.corrections(2));
        // m = 0.9·0.1 + 0.1·(−2) = −0.11, v = 0.999·0.001 + 0.001·4 = 0.004999.
        let m_hat = -0.11 / (1.0 - 0.9f64.powi(2));
        let v_hat = 0.004999 / (1.0 - 0.999f64.powi(2));
        assert!((second + 0.01 * m_hat / (v_hat.sqrt() + 1e-8)).abs() < 1e-12, "{second}");
    }
}
