//! Adam's moments of the Gaussians on the host, row by row: the plain
//! mirror of the GPU step (`shaders/recon_adam.wgsl`, see `gpu_adam`; the
//! update is `splat::adam`'s), and the form the moments take while
//! densification gathers rows. One [`AdamState`] per parameter array; rows
//! are Gaussians.

/// The hyper-parameters shared by every group ([`AdamConfig::default`]: 3DGS's).
pub type AdamConfig = splat::adam::AdamConfig<f32>;

/// The learning rates of one parameter group: the first `lead_len` floats
/// of every row take `lead`, the others `rest` (the SH group: the DC
/// coefficient's three colours vs the higher degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowRates {
    pub lead: f32,
    pub rest: f32,
    pub lead_len: usize,
}

impl RowRates {
    /// One rate for every float of the group.
    pub fn uniform(lr: f32) -> Self {
        Self { lead: lr, rest: lr, lead_len: 0 }
    }

    /// The rate of float `column` of a row.
    pub fn at(&self, column: usize) -> f32 {
        if column < self.lead_len {
            self.lead
        } else {
            self.rest
        }
    }
}

/// First and second moments of one parameter array of `width` f32 per Gaussian.
#[derive(Clone, Debug, PartialEq)]
pub struct AdamState {
    width: usize,
    m: Vec<f32>,
    v: Vec<f32>,
    step: i32,
}

impl AdamState {
    pub fn new(width: usize, gaussians: usize) -> Self {
        Self { width, m: vec![0.0; width * gaussians], v: vec![0.0; width * gaussians], step: 0 }
    }

    /// A state from its parts (moments read back from the GPU); `m` and `v`
    /// hold `width` f32 per Gaussian.
    pub(crate) fn from_parts(width: usize, m: Vec<f32>, v: Vec<f32>, step: i32) -> Self {
        debug_assert_eq!(m.len(), v.len());
        Self { width, m, v, step }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn gaussians(&self) -> usize {
        self.m.len() / self.width
    }

    /// Steps taken so far (t of the bias correction).
    pub fn steps(&self) -> i32 {
        self.step
    }

    /// The first and second moments, flat, `width` per Gaussian.
    pub fn moments(&self) -> (&[f32], &[f32]) {
        (&self.m, &self.v)
    }

    /// One step `p ← p − lr·m̂/(√v̂ + ε)` for every element of `params`
    /// (flat, `width` per Gaussian), the rate of each by its column.
    pub fn step(&mut self, config: &AdamConfig, params: &mut [f32], grads: &[f32], rates: RowRates) {
        debug_assert_eq!(params.len(), self.m.len());
        debug_assert_eq!(grads.len(), self.m.len());
        self.step += 1;
        let corrections = config.corrections(self.step);
        for (j, ((p, &g), (m, v))) in params.iter_mut().zip(grads).zip(self.m.iter_mut().zip(self.v.iter_mut())).enumerate() {
            *p += config.update(m, v, g, rates.at(j % self.width), corrections);
        }
    }

    /// Keeps the rows `rows` (in that order, repeats allowed); the rows of
    /// the result from `fresh_from` on start from zero moments, as new
    /// Gaussians do in 3DGS. The step count goes on.
    pub fn gather(&mut self, rows: &[usize], fresh_from: usize) {
        let w = self.width;
        let pick = |values: &[f32]| -> Vec<f32> {
            rows.iter()
                .enumerate()
                .flat_map(|(k, &r)| (0..w).map(move |c| (k, r, c)))
                .map(|(k, r, c)| if k >= fresh_from { 0.0 } else { values[r * w + c] })
                .collect()
        };
        self.m = pick(&self.m);
        self.v = pick(&self.v);
    }

    /// Zeroes the moments of every row (after an opacity reset, as 3DGS does
    /// for the opacity group).
    pub fn reset(&mut self) {
        self.m.fill(0.0);
        self.v.fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_by_the_learning_rate_against_the_gradient_sign() {
        // At t = 1, m̂ = g and v̂ = g², so the step is lr·g/(|g| + ε) ≈ lr·sign(g).
        let config = AdamConfig::default();
        let mut state = AdamState::new(2, 1);
        let mut params = [1.0, -2.0];
        state.step(&config, &mut params, &[0.5, -3.0], RowRates::uniform(0.1));
        assert!((params[0] - 0.9).abs() < 1e-6, "{params:?}");
        assert!((params[1] + 1.9).abs() < 1e-6, "{params:?}");
    }

    #[test]
    fn gather_keeps_moments_of_old_rows_and_zeroes_new_ones() {
        let config = AdamConfig::default();
        let mut state = AdamState::new(1, 3);
        let mut p = [0.0; 3];
        state.step(&config, &mut p, &[1.0, 2.0, 3.0], RowRates::uniform(0.1));
        state.gather(&[2, 0, 2], 2);
        assert_eq!(state.m.len(), 3);
        assert!((state.m[0] - 0.3).abs() < 1e-6 && (state.m[1] - 0.1).abs() < 1e-6);
        assert_eq!((state.m[2], state.v[2]), (0.0, 0.0));
    }
}
