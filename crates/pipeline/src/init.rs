//! Where a target's initial pose comes from: the coarse stage (template
//! hypotheses from the object model, the Pose-Unet and PnP, or both),
//! ground truth turned and shifted by exact amounts (refiner studies), or
//! another method's BOP results CSV.

use std::collections::BTreeMap;
use std::path::Path;
use std::str::FromStr;

use bop::{Mask, ResultRow};
use coarse::{CoarseOptions, CoarsePose, PoseNet, TrainingSource};
use lie::{Intrinsics, Se3, So3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{PipelineError, Result};
use crate::estimator::{Estimator, TargetImage};
use crate::models::ObjectModel;
use crate::templates::TemplateInit;

/// Identifies one instance of one target (the BOP key and the index of the
/// instance among the frame's instances of that object).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct InstanceKey {
    pub scene_id: u32,
    pub im_id: u32,
    pub obj_id: u32,
    pub instance: u32,
}

/// Ground truth turned by exactly `rotation_deg` about a random axis through
/// the object's origin and shifted by exactly `translation_mm` in a random
/// direction; the same key and seed always give the same start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtNoise {
    pub rotation_deg: f64,
    pub translation_mm: f64,
    pub seed: u64,
}

impl FromStr for GtNoise {
    type Err = String;
    /// `ROT_DEG,TRANS_MM[,SEED]`.
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let number = |i: usize, what: &str| -> Result<f64, String> {
            let v: f64 = parts[i].parse().map_err(|_| format!("{what} `{}` is not a number (gt-noise:ROT_DEG,TRANS_MM[,SEED])", parts[i]))?;
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(format!("{what} must be a finite number ≥ 0, got {v}"))
            }
        };
        if !(2..=3).contains(&parts.len()) {
            return Err(format!("gt-noise takes ROT_DEG,TRANS_MM[,SEED], got `{s}`"));
        }
        let seed = match parts.get(2) {
            Some(text) => text.parse().map_err(|_| format!("seed `{text}` is not a non-negative integer"))?,
            None => 0,
        };
        Ok(Self { rotation_deg: number(0, "rotation")?, translation_mm: number(1, "translation")?, seed })
    }
}

impl GtNoise {
    /// The start for the instance `key` whose ground truth is `truth`.
    pub fn perturb(&self, truth: &Se3, key: InstanceKey) -> Se3 {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.seed, key));
        let axis = random_unit(&mut rng);
        let direction = random_unit(&mut rng);
        let turn = So3::exp(&(axis * self.rotation_deg.to_radians()));
        Se3::new(turn * truth.rotation, truth.translation + direction * (self.translation_mm * 1e-3))
    }
}

/// A uniformly random unit vector (normalised Gaussian sample).
fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        let n = v.norm();
        if n > 1e-9 {
            return v / n;
        }
    }
}

/// Box-Muller; rand 0.9 keeps its normal distribution in another crate.
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A per-instance seed (SplitMix64 over the key), so a resumed or
/// reordered run starts every target where the first run did.
fn mix(seed: u64, key: InstanceKey) -> u64 {
    let mut z = seed;
    for v in [key.scene_id, key.im_id, key.obj_id, key.instance] {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15 ^ u64::from(v));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    z
}

/// The poses of a BOP results CSV by target, best score first.
#[derive(Clone, Debug, Default)]
pub struct CsvPoses {
    by_target: BTreeMap<(u32, u32, u32), Vec<ResultRow>>,
    /// Why rows of a target could not be read (a NaN, a rotation that is
    /// none): that target fails with the reason, the others run.
    bad_rows: BTreeMap<(u32, u32, u32), Vec<String>>,
}

impl CsvPoses {
    pub fn read(path: &Path) -> Result<Self> {
        let (rows, bad) = bop::read_results_lenient(path)?;
        let mut by_target: BTreeMap<(u32, u32, u32), Vec<ResultRow>> = BTreeMap::new();
        for row in rows {
            by_target.entry((row.scene_id, row.im_id, row.obj_id)).or_default().push(row);
        }
        for rows in by_target.values_mut() {
            rows.sort_by(|a, b| b.score.total_cmp(&a.score));
        }
        let mut bad_rows: BTreeMap<(u32, u32, u32), Vec<String>> = BTreeMap::new();
        for row in bad {
            bad_rows.entry((row.scene_id, row.im_id, row.obj_id)).or_default().push(row.error.to_string());
        }
        Ok(Self { by_target, bad_rows })
    }

    /// The poses for object `obj_id` in image (`scene_id`, `im_id`), best
    /// first; an error naming the bad lines when it has none but some rows
    /// could not be read, or when it has no row at all.
    pub fn poses(&self, scene_id: u32, im_id: u32, obj_id: u32) -> Result<&[ResultRow]> {
        let key = (scene_id, im_id, obj_id);
        match (self.by_target.get(&key), self.bad_rows.get(&key)) {
            (Some(rows), _) => Ok(rows),
            (None, Some(reasons)) => Err(PipelineError::NoInit(format!("the CSV's rows of object {obj_id} are unusable: {}", reasons.join("; ")))),
            (None, None) => Err(PipelineError::NoInit(format!("the CSV has no pose of object {obj_id} in this image"))),
        }
    }
}

/// The coarse stage: Pose-Unet on the crop around the mask, PnP + RANSAC on
/// its NOCS image.
pub struct CoarseInit {
    pub net: PoseNet,
    pub options: CoarseOptions,
}

impl CoarseInit {
    pub fn load(path: &Path) -> Result<Self> {
        Ok(Self { net: PoseNet::load(path)?, options: CoarseOptions::default() })
    }

    /// One line for the log: the model file and whether its training data
    /// names real frames, on which its scores would not be valid.
    pub fn provenance_note(&self) -> String {
        let path = self.net.path().display();
        match self.net.training_source() {
            TrainingSource::ModelsOnly => format!("coarse model {path}: trained on crops of the object models only, no real frames"),
            TrainingSource::RealFrames { frames } => format!(
                "coarse model {path}: warning: trained on crops of {frames} real annotated frames (the `frames_used` of a `\"source\": \"dataset\"` manifest in its gs2pose.training_data): scores on those frames are not valid"
            ),
            TrainingSource::Unknown => format!("coarse model {path}: training data unknown (gs2pose.training_data missing or incomplete): it may have seen real frames"),
        }
    }

    /// The coarse pose of `obj_id` inside the image's mask.
    fn estimate_in(&mut self, image: &TargetImage, obj_id: u32) -> Result<CoarsePose> {
        let (width, height) = (image.camera.width, image.camera.height);
        // The net reads the 8-bit sRGB that `TargetImage::rgb` holds over 255.
        let rgb = bop::rgb8_from_unit(image.rgb, width, height)
            .ok_or_else(|| PipelineError::Invalid(format!("the colour image is not {width}×{height}")))?;
        let mask = Mask { width, height, inside: image.mask.to_vec() };
        self.estimate(&rgb, &mask, &image.camera.intrinsics, obj_id)
    }

    /// The coarse pose of `obj_id` inside `mask` (frame-sized) of `rgb`.
    pub fn estimate(&mut self, rgb: &image::RgbImage, mask: &Mask, intrinsics: &Intrinsics, obj_id: u32) -> Result<CoarsePose> {
        let bbox = mask.bbox().ok_or_else(|| PipelineError::NoMask("the object mask is empty".into()))?;
        let model_box = *self.net.nocs_box(obj_id).ok_or_else(|| {
            PipelineError::NoInit(format!("the Pose-Unet knows objects {:?}, not {obj_id}", self.net.object_ids()))
        })?;
        let prediction = self.net.predict(rgb, mask, &bbox, obj_id)?;
        Ok(coarse::estimate_coarse(&prediction.nocs, &prediction.mask, intrinsics, &model_box, &self.options)?)
    }
}

/// Which hypotheses the coarse stage makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoarseSource {
    /// The Pose-Unet's NOCS and PnP + RANSAC (needs a trained net).
    Posenet,
    /// The template bank rendered from the object model.
    Templates,
    Both,
}

impl FromStr for CoarseSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "posenet" => Ok(Self::Posenet),
            "templates" => Ok(Self::Templates),
            "both" => Ok(Self::Both),
            other => Err(format!("the coarse source must be posenet, templates or both, got `{other}`")),
        }
    }
}

/// Hypotheses each coarse source gives by default (the CLI's, the demo's
/// and the README's tables').
pub const DEFAULT_COARSE_STARTS: usize = 8;

/// The coarse stage: the distinct starts of a target, from the template
/// bank, the Pose-Unet, or both (each up to `starts`); the estimator
/// aligns each to the mask and goes on from the one that fits best
/// ([`Init::Coarse`]).
pub struct CoarseStage {
    pub posenet: Option<CoarseInit>,
    pub templates: Option<TemplateInit>,
    /// Hypotheses each source contributes at most.
    pub starts: usize,
}

impl CoarseStage {
    /// This stage's sources, for [`Init::Coarse`].
    pub fn sources<'a>(&'a mut self, notes: &'a mut dyn FnMut(&str)) -> CoarseSources<'a> {
        CoarseSources { templates: self.templates.as_mut(), posenet: self.posenet.as_mut(), starts: self.starts, notes }
    }
}

/// The sources of [`Init::Coarse`], borrowed from wherever their owner keeps them.
pub struct CoarseSources<'a> {
    pub templates: Option<&'a mut TemplateInit>,
    pub posenet: Option<&'a mut CoarseInit>,
    /// Hypotheses each source contributes at most.
    pub starts: usize,
    /// Hears what a user waits for (a bank being rendered).
    pub notes: &'a mut dyn FnMut(&str),
}

/// Where [`Estimator::estimate`] starts from.
pub enum Init<'a> {
    /// One pose (metres): a perturbed ground truth, another method's.
    Pose(Se3),
    /// Several poses (metres): each is aligned and ranked by its fit, the
    /// best goes on ([`Estimator::estimate`]).
    Starts(Vec<Se3>),
    /// The coarse stage's hypotheses of the object inside the image's mask,
    /// ranked as [`Init::Starts`] are.
    Coarse(CoarseSources<'a>),
}

impl CoarseSources<'_> {
    /// The starts of object `model` inside `image.mask`, best first: the
    /// templates' then the net's (`image.occluders`: the pixels where other
    /// objects may hide it). With both sources, one that finds nothing is
    /// passed over.
    pub(crate) fn starts(self, estimator: &mut Estimator, model: &ObjectModel, image: &TargetImage) -> Result<Vec<Se3>> {
        if self.starts == 0 {
            return Err(PipelineError::Invalid("the coarse stage needs at least one start".into()));
        }
        let mut starts = Vec::new();
        let mut failures: Vec<(&str, PipelineError)> = Vec::new();
        if let Some(templates) = self.templates {
            templates.matching.hypotheses = self.starts;
            let (ctx, renderer) = estimator.gpu();
            match templates.hypotheses(ctx, renderer, model, &image.camera, image.rgb, image.mask, image.occluders, self.notes) {
                Ok(found) => starts.extend(found.iter().map(|h| h.cam_from_obj)),
                Err(e) => failures.push(("templates", e)),
            }
        }
        if let Some(posenet) = self.posenet {
            posenet.options.ransac.num_hypotheses = self.starts;
            match posenet.estimate_in(image, model.obj_id) {
                Ok(pose) => starts.extend(pose.poses()),
                Err(e) => failures.push(("posenet", e)),
            }
        }
        if starts.is_empty() {
            return Err(match failures.len() {
                0 => PipelineError::NoInit("the coarse stage has neither a template bank nor a Pose-Unet".into()),
                // A source alone keeps its own error (an unknown object, an empty mask).
                1 => failures.remove(0).1,
                _ => PipelineError::NoInit(failures.iter().map(|(source, e)| format!("{source}: {e}")).collect::<Vec<_>>().join("; ")),
            });
        }
        Ok(starts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gt_noise_turns_and_shifts_by_exactly_the_asked_amounts() {
        let truth = Se3::new(So3::exp(&Vector3::new(0.3, -1.0, 0.5)), Vector3::new(0.05, -0.02, 0.8));
        let noise: GtNoise = "10,10,3".parse().unwrap();
        for instance in 0..20 {
            let key = InstanceKey { scene_id: 2, im_id: 7, obj_id: 5, instance };
            let start = noise.perturb(&truth, key);
            assert!((start.rotation.angle_to(&truth.rotation).to_degrees() - 10.0).abs() < 1e-9);
            assert!(((start.translation - truth.translation).norm() - 0.010).abs() < 1e-12);
            assert_eq!(start, noise.perturb(&truth, key), "not deterministic");
        }
        let a = noise.perturb(&truth, InstanceKey { scene_id: 2, im_id: 7, obj_id: 5, instance: 0 });
        let b = noise.perturb(&truth, InstanceKey { scene_id: 2, im_id: 8, obj_id: 5, instance: 0 });
        assert!(a.rotation.angle_to(&b.rotation) > 1e-6, "two targets got the same axis");
        assert!("10".parse::<GtNoise>().is_err());
        assert!("10,-1".parse::<GtNoise>().is_err());
        assert!("ten,1".parse::<GtNoise>().unwrap_err().contains("ten"));
    }

}
