//! The Gaussian model as a structure of arrays, in the parameterisation that
//! 3DGS optimises and the INRIA PLY stores: log-scales, opacity logits,
//! (w, x, y, z) quaternions and SH coefficients.

use crate::error::SplatError;

/// Number of SH coefficients per colour channel for a degree (0..=3).
pub const fn sh_coeffs_for_degree(degree: u32) -> usize {
    ((degree + 1) * (degree + 1)) as usize
}

/// A 3DGS model in its own frame ("object frame"), in model units.
/// All vectors have one entry per Gaussian, except `sh`, which has
/// `sh_coeffs_for_degree(sh_degree)` entries per Gaussian.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GaussianModel {
    pub means: Vec<[f32; 3]>,
    /// Natural log of the standard deviations along the Gaussian's own axes.
    pub log_scales: Vec<[f32; 3]>,
    /// (w, x, y, z); not necessarily unit: normalised wherever it is used, as 3DGS does.
    pub rotations: Vec<[f32; 4]>,
    /// Logit of the opacity: opacity = sigmoid(logit).
    pub opacity_logits: Vec<f32>,
    pub sh_degree: u32,
    /// Coefficient-major per Gaussian: `sh[i * K + k]` is the RGB triple of
    /// basis function `k` of Gaussian `i`, `K = sh_coeffs_for_degree(sh_degree)`.
    /// `k = 0` is the DC term (INRIA's `f_dc_*`).
    pub sh: Vec<[f32; 3]>,
}

impl GaussianModel {
    /// Builds a model from its arrays and checks it with [`Self::validate`].
    pub fn new(
        means: Vec<[f32; 3]>,
        log_scales: Vec<[f32; 3]>,
        rotations: Vec<[f32; 4]>,
        opacity_logits: Vec<f32>,
        sh_degree: u32,
        sh: Vec<[f32; 3]>,
    ) -> Result<Self, SplatError> {
        let model = Self {
            means,
            log_scales,
            rotations,
            opacity_logits,
            sh_degree,
            sh,
        };
        model.validate()?;
        Ok(model)
    }

    /// Checks what every consumer of the model relies on: one entry per
    /// Gaussian in each array (`K` in `sh`), a degree of at most 3, finite
    /// values, and no zero quaternion (normalising it would give NaN).
    pub fn validate(&self) -> Result<(), SplatError> {
        if self.sh_degree > 3 {
            return Err(SplatError::ShDegreeTooHigh(self.sh_degree));
        }
        let n = self.len();
        let k = self.sh_coeffs_per_gaussian();
        for (field, len, expected) in [
            ("log_scales", self.log_scales.len(), n),
            ("rotations", self.rotations.len(), n),
            ("opacity_logits", self.opacity_logits.len(), n),
            ("sh", self.sh.len(), n * k),
        ] {
            if len != expected {
                return Err(SplatError::LengthMismatch {
                    field,
                    len,
                    expected,
                });
            }
        }
        for i in 0..n {
            let non_finite = |field| SplatError::NonFiniteGaussian { field, gaussian: i };
            if !all_finite(&self.means[i]) {
                return Err(non_finite("means"));
            }
            if !all_finite(&self.log_scales[i]) {
                return Err(non_finite("log_scales"));
            }
            if !all_finite(&self.rotations[i]) {
                return Err(non_finite("rotations"));
            }
            if !self.opacity_logits[i].is_finite() {
                return Err(non_finite("opacity_logits"));
            }
            if !self.sh[i * k..(i + 1) * k].iter().all(all_finite) {
                return Err(non_finite("sh"));
            }
            if self.rotations[i].iter().all(|&c| c == 0.0) {
                return Err(SplatError::ZeroVector {
                    field: "rotations",
                    index: i,
                });
            }
        }
        Ok(())
    }

    /// The axis-aligned box (min, max corners) of the means; `None` when
    /// the model is empty.
    pub fn bounding_box(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.means.first()?;
        Some(self.means.iter().fold((first, first), |(lo, hi), m| {
            (
                std::array::from_fn(|a| lo[a].min(m[a])),
                std::array::from_fn(|a| hi[a].max(m[a])),
            )
        }))
    }

    /// Opacity of Gaussian `i` in (0, 1): the sigmoid of its logit.
    pub fn opacity(&self, i: usize) -> f32 {
        1.0 / (1.0 + (-self.opacity_logits[i]).exp())
    }

    /// Standard deviations of Gaussian `i` along its own axes (model units).
    pub fn scales(&self, i: usize) -> [f32; 3] {
        self.log_scales[i].map(f32::exp)
    }

    /// The same model in other length units: means and scales multiplied by
    /// `factor` (e.g. 1e-3 turns a BOP model in millimetres into metres).
    /// Opacity, rotations and colours do not depend on the unit.
    pub fn rescaled(mut self, factor: f32) -> Self {
        let log_factor = factor.ln();
        for m in &mut self.means {
            *m = m.map(|v| v * factor);
        }
        for s in &mut self.log_scales {
            *s = s.map(|v| v + log_factor);
        }
        self
    }

    /// The same model with its SH cut to `degree` (no change when it is
    /// already at or below it): the higher bands are dropped, the lower kept
    /// exactly. Shrinks a model file ~4× from degree 3 to 1.
    pub fn truncated_sh(mut self, degree: u32) -> Self {
        if degree >= self.sh_degree {
            return self;
        }
        let (old, new) = (self.sh_coeffs_per_gaussian(), sh_coeffs_for_degree(degree));
        self.sh = self.sh.chunks_exact(old).flat_map(|c| c[..new].iter().copied()).collect();
        self.sh_degree = degree;
        self
    }

    pub fn len(&self) -> usize {
        self.means.len()
    }

    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    pub fn sh_coeffs_per_gaussian(&self) -> usize {
        sh_coeffs_for_degree(self.sh_degree)
    }
}

fn all_finite<const N: usize>(v: &[f32; N]) -> bool {
    v.iter().all(|c| c.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_sh_keeps_the_low_bands_of_every_gaussian() {
        let mut model = two_gaussians(3);
        model.sh = (0..32).map(|i| [i as f32, 0.5 * i as f32, -(i as f32)]).collect();
        let cut = model.clone().truncated_sh(1);
        assert_eq!(cut.sh_degree, 1);
        assert_eq!(cut.sh.len(), 2 * 4);
        for g in 0..2 {
            assert_eq!(&cut.sh[g * 4..g * 4 + 4], &model.sh[g * 16..g * 16 + 4]);
        }
        cut.validate().unwrap();
        assert_eq!(model.clone().truncated_sh(3).sh, model.sh);
    }

    fn two_gaussians(sh_degree: u32) -> GaussianModel {
        let k = sh_coeffs_for_degree(sh_degree);
        GaussianModel {
            means: vec![[1.0, -2.0, 3.0], [-1.0, 4.0, 0.5]],
            log_scales: vec![[0.0, 1.0, -1.0], [2.0, 0.0, 0.0]],
            rotations: vec![[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0]],
            opacity_logits: vec![0.0, 3.0],
            sh_degree,
            sh: vec![[0.1, 0.2, 0.3]; 2 * k],
        }
    }

    #[test]
    fn rescaling_scales_means_and_standard_deviations_only() {
        let model = two_gaussians(1);
        let metres = model.clone().rescaled(1e-3);
        for i in 0..2 {
            for a in 0..3 {
                assert!((metres.means[i][a] - model.means[i][a] * 1e-3).abs() < 1e-9);
                assert!((metres.scales(i)[a] / model.scales(i)[a] - 1e-3).abs() < 1e-9);
            }
        }
        assert_eq!((metres.rotations, metres.opacity_logits, metres.sh), (model.rotations, model.opacity_logits, model.sh));
    }

    #[test]
    fn valid_model_passes_and_derived_values_are_right() {
        let model = two_gaussians(2);
        model.validate().unwrap();
        assert_eq!(
            model.bounding_box(),
            Some(([-1.0, -2.0, 0.5], [1.0, 4.0, 3.0]))
        );
        assert_eq!(model.opacity(0), 0.5);
        assert!((model.opacity(1) - 1.0 / (1.0 + (-3.0f32).exp())).abs() < 1e-7);
        assert_eq!(model.scales(0), [1.0, 1.0f32.exp(), (-1.0f32).exp()]);
        assert_eq!(GaussianModel::default().bounding_box(), None);
    }

    #[test]
    fn defects_are_found() {
        let mut model = two_gaussians(1);
        model.sh.pop();
        assert!(matches!(
            model.validate(),
            Err(SplatError::LengthMismatch {
                field: "sh",
                len: 7,
                expected: 8
            })
        ));

        let mut model = two_gaussians(1);
        model.opacity_logits.push(0.0);
        assert!(matches!(
            model.validate(),
            Err(SplatError::LengthMismatch {
                field: "opacity_logits",
                ..
            })
        ));

        let mut model = two_gaussians(3);
        model.sh_degree = 4;
        assert!(matches!(
            model.validate(),
            Err(SplatError::ShDegreeTooHigh(4))
        ));

        let mut model = two_gaussians(3);
        model.sh[16 + 5][2] = f32::INFINITY;
        assert!(matches!(
            model.validate(),
            Err(SplatError::NonFiniteGaussian {
                field: "sh",
                gaussian: 1
            })
        ));

        let mut model = two_gaussians(0);
        model.means[0][1] = f32::NAN;
        assert!(matches!(
            model.validate(),
            Err(SplatError::NonFiniteGaussian {
                field: "means",
                gaussian: 0
            })
        ));

        let mut model = two_gaussians(0);
        model.rotations[1] = [0.0; 4];
        assert!(matches!(
            model.validate(),
            Err(SplatError::ZeroVector {
                field: "rotations",
                index: 1
            })
        ));

        let model = two_gaussians(0);
        let rebuilt = GaussianModel::new(
            model.means.clone(),
            model.log_scales.clone(),
            model.rotations.clone(),
            model.opacity_logits.clone(),
            model.sh_degree,
            model.sh[..1].to_vec(),
        );
        assert!(matches!(
            rebuilt,
            Err(SplatError::LengthMismatch { field: "sh", .. })
        ));
    }
}
