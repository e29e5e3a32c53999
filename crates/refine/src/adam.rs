//! Adam's moments of a flat parameter vector, with one learning rate per
//! parameter (the update is `splat::adam`'s); the refiner's twists,
//! exposure and SH all use it.

use splat::adam::AdamConfig;

/// β = (0.9, 0.999) as in reconstruction; ε = 1e-8 (PyTorch's default),
/// with which every refiner result in the docs was measured.
const CONFIG: AdamConfig<f64> = AdamConfig { beta1: 0.9, beta2: 0.999, epsilon: 1e-8 };

/// The moments of one group of parameters.
#[derive(Clone, Debug)]
pub(crate) struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    steps: i32,
}

impl Adam {
    pub(crate) fn new(len: usize) -> Self {
        Self { m: vec![0.0; len], v: vec![0.0; len], steps: 0 }
    }

    /// The update (to add to the parameters) for `gradient`, parameter `i`
    /// with learning rate `lr(i)`. Non-finite gradients must not reach here.
    pub(crate) fn step(&mut self, gradient: &[f64], lr: impl Fn(usize) -> f64) -> Vec<f64> {
        self.steps += 1;
        let corrections = CONFIG.corrections(self.steps);
        gradient
            .iter()
            .enumerate()
            .map(|(i, &g)| CONFIG.update(&mut self.m[i], &mut self.v[i], g, lr(i), corrections))
            .collect()
    }
}

/// Per-parameter learning rates that adapt to the gradient's sign
/// ([`crate::StepAdaptation`]): a rate is cut when its gradient turns
/// around, as the parameter stepped over the minimum along it, and grows
/// back while the sign holds, up to its phase's rate. Adam alone keeps
/// stepping by about its rate near the minimum, so a rate large enough to
/// reach a coarse start's error is also the error it ends with.
#[derive(Clone, Debug)]
pub(crate) struct StepRates {
    phase: Vec<f64>,
    rates: Vec<f64>,
    last_sign: Vec<f64>,
}

impl StepRates {
    pub(crate) fn new(phase: Vec<f64>) -> Self {
        let n = phase.len();
        Self { rates: phase.clone(), phase, last_sign: vec![0.0; n] }
    }

    /// The rates for `gradient`'s step, after adapting to its signs.
    pub(crate) fn update(&mut self, gradient: &[f64], shrink: f64, grow: f64) -> &[f64] {
        for (i, &g) in gradient.iter().enumerate() {
            let sign = if g > 0.0 { 1.0 } else if g < 0.0 { -1.0 } else { 0.0 };
            let product = sign * self.last_sign[i];
            if product < 0.0 {
                self.rates[i] *= shrink;
            } else if product > 0.0 {
                self.rates[i] = (self.rates[i] * grow).min(self.phase[i]);
            }
            self.last_sign[i] = sign;
        }
        &self.rates
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_has_the_learning_rate_against_the_gradient() {
        let mut adam = Adam::new(2);
        let step = adam.step(&[3.0, -0.5], |i| [0.1, 0.01][i]);
        assert!((step[0] + 0.1).abs() < 1e-6, "{step:?}");
        assert!((step[1] - 0.01).abs() < 1e-6, "{step:?}");
    }

    #[test]
    fn rates_shrink_where_the_gradient_turns_and_recover_where_it_holds() {
        let mut rates = StepRates::new(vec![0.1, 0.2]);
        assert_eq!(rates.update(&[1.0, 1.0], 0.5, 1.25), [0.1, 0.2], "the first step has nothing to compare");
        assert_eq!(rates.update(&[-1.0, 2.0], 0.5, 1.25), [0.05, 0.2], "capped at the phase's rate");
        assert_eq!(rates.update(&[-3.0, -2.0], 0.5, 1.25), [0.0625, 0.1]);
    }

    #[test]
    fn adapted_rates_settle_an_l1_minimum_closer_than_adam_alone() {
        // |x − 1|, as the refiner's L1 terms: the gradient keeps its size up
        // to the minimum, so Adam alone keeps stepping by about its rate.
        let run = |adapt: bool| {
            let (mut adam, mut rates, mut x) = (Adam::new(1), StepRates::new(vec![0.05]), 5.0);
            for _ in 0..200 {
                let g = [(x - 1.0f64).signum()];
                let lr = if adapt { rates.update(&g, 0.5, 1.25)[0] } else { 0.05 };
                x += adam.step(&g, |_| lr)[0];
            }
            (x - 1.0f64).abs()
        };
        let (plain, adapted) = (run(false), run(true));
        assert!(adapted < plain / 10.0, "adapted {adapted:e}, plain {plain:e}");
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut adam = Adam::new(1);
        let mut x = 5.0;
        for _ in 0..2000 {
            x += adam.step(&[2.0 * (x - 1.0)], |_| 0.05)[0];
        }
        assert!((x - 1.0).abs() < 1e-2, "x = {x}");
    }
}
