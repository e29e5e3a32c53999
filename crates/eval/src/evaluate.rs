//! The whole evaluation of a results file, as bop_toolkit's
//! `eval_calc_errors.py` + `eval_calc_scores.py` (driven by
//! `eval_bop19_pose.py`) compute it for the 6D localisation task.
//!
//! For every target (scene, image, object, `inst_count`):
//! 1. only the `inst_count` highest-scored estimates of that object in that
//!    image are evaluated (`n_top = -1`); estimates for images or objects
//!    that are not targets are ignored;
//! 2. each is compared with every ground-truth instance of the object;
//! 3. the ground-truth instances that count ("valid") are, for BOP19
//!    (`visib_gt_min = -1`), the `inst_count` most visible instances of each
//!    target object ([`GtValidity::MostVisible`]); the 10 % visibility
//!    minimum of BOP19 is applied when the targets file is made, not here;
//! 4. estimates are matched greedily per criterion ([`match_poses`]) and
//!    recall = matched valid instances / valid instances, pooled over all
//!    images (overall) or per object, and averaged over the thresholds.

use std::collections::BTreeMap;
use std::path::Path;
use std::str::FromStr;

use bop::{Dataset, DepthMap, Frame, GtInstance, ResultRow, Scene, Split, Target};
use lie::{Camera, Se3};
use synth::Model;

use crate::error::{EvalError, Result};
use crate::matching::{match_poses, top_estimates, Candidate};
use crate::pose_error::{
    rotation_error_deg, sphere_projections_overlap, translation_error_m, GtPose, ModelPoints,
};
use crate::report::{Report, Scores};
use crate::symmetry::{symmetry_transformations, BOP19_MAX_SYM_DISC_STEP};
use crate::vsd::{bop19_vsd_taus, render_depth, vsd, BOP19_VSD_DELTA_M};

/// ADD(-S) is correct below this fraction of the diameter.
const AD_THRESHOLD: f64 = 0.1;
/// `re5`: rotation error below 5°.
const RE_THRESHOLD_DEG: f64 = 5.0;
/// `re5_te1cm`: and translation error below 1 cm.
const TE_THRESHOLD_M: f64 = 0.01;
/// MSPD errors are scaled to an image 640 pixels wide before thresholding.
const MSPD_REFERENCE_WIDTH_PX: f64 = 640.0;

/// `numpy.arange`-style values `start + i·step`, computed as numpy does so
/// that thresholds compare bit-for-bit like bop_toolkit's.
pub(crate) fn arange(start: f64, step: f64, count: u32) -> Vec<f64> {
    (0..count).map(|i| start + f64::from(i) * step).collect()
}

/// MSSD and VSD thresholds of AR_BOP19, fractions of the diameter (and of
/// 1 for VSD).
fn bop19_fraction_thresholds() -> Vec<f64> {
    arange(0.05, 0.05, 10)
}

/// MSPD thresholds of AR_BOP19, pixels at 640 px image width.
fn bop19_mspd_thresholds_px() -> Vec<f64> {
    arange(5.0, 5.0, 10)
}

/// `mssd` is the recall at this threshold of its grid: 0.2·diameter.
const MSSD_DEFAULT_THRESHOLD: usize = 3;
/// `mspd` is the recall at this threshold of its grid: 10 px.
const MSPD_DEFAULT_THRESHOLD: usize = 1;

/// A family of pose errors to compute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Metric {
    /// ADD, or ADD-S (ADI) for objects with symmetries: report key `ad`.
    Ad,
    /// Rotation and translation error: report keys `re5` and `re5_te1cm`.
    Rete,
    /// Maximum Symmetry-aware Surface Distance: `mssd` and `ar_mssd`.
    Mssd,
    /// Maximum Symmetry-aware Projection Distance: `mspd` and `ar_mspd`.
    Mspd,
    /// Visible Surface Discrepancy: `ar_vsd`. Needs depth images; skipped
    /// (see [`Report::missing_depth`]) when the split has none.
    Vsd,
}

impl Metric {
    pub const ALL: [Metric; 5] = [
        Metric::Ad,
        Metric::Rete,
        Metric::Mssd,
        Metric::Mspd,
        Metric::Vsd,
    ];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Ad => "ad",
            Metric::Rete => "rete",
            Metric::Mssd => "mssd",
            Metric::Mspd => "mspd",
            Metric::Vsd => "vsd",
        }
    }
}

impl FromStr for Metric {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self> {
        Metric::ALL
            .into_iter()
            .find(|m| m.name() == s.trim())
            .ok_or_else(|| EvalError::UnknownMetric(s.to_owned()))
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which ground-truth instances of a target image count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GtValidity {
    /// BOP19 (`visib_gt_min = -1`): of each target object, its
    /// `inst_count` instances with the largest `visib_fract`.
    MostVisible,
    /// `visib_gt_min ≥ 0` in bop_toolkit: every instance of a target object
    /// whose `visib_fract` is at least this.
    MinVisibFract(f64),
}

/// What to compute, and the parameters of the computation.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalOptions {
    pub metrics: Vec<Metric>,
    pub gt_validity: GtValidity,
    /// VSD's visibility tolerance δ, metres.
    pub vsd_delta_m: f64,
    /// See [`symmetry_transformations`].
    pub max_sym_disc_step: f64,
}

impl EvalOptions {
    /// `metrics` with the BOP19 parameters: most-visible instances, δ = 15 mm,
    /// symmetry step 0.01.
    pub fn bop19(metrics: &[Metric]) -> Self {
        Self {
            metrics: metrics.to_vec(),
            gt_validity: GtValidity::MostVisible,
            vsd_delta_m: BOP19_VSD_DELTA_M,
            max_sym_disc_step: BOP19_MAX_SYM_DISC_STEP,
        }
    }

    fn has(&self, metric: Metric) -> bool {
        self.metrics.contains(&metric)
    }
}

/// Reads a BOP targets file (`test_targets_bop19.json` or another of its
/// shape) from any path.
pub fn read_targets(path: &Path) -> Result<Vec<Target>> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        path: path.into(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| EvalError::TargetsFile {
        path: path.into(),
        source,
    })
}

/// Evaluates `results` on the `targets` of `split`; see the module docs.
///
/// Errors: a result for an object without a model in `models_info.json`, a
/// non-finite score or pose, a target listed twice, a target object absent
/// from its image's ground truth, a ground-truth instance without
/// `scene_gt_info.json` entry, missing files (depth images for VSD).
/// Several rows for the same image and object, even identical ones, are
/// separate estimates, as in bop_toolkit: they compete for the
/// `inst_count` places and cannot match the same instance twice.
pub fn evaluate(
    dataset: &Dataset,
    split: &Split,
    results: &[ResultRow],
    targets: &[Target],
    options: &EvalOptions,
) -> Result<Report> {
    let models_info = dataset.models_info()?;
    for row in results {
        check_result(row, &models_info)?;
    }
    let targets_by_image = organise_targets(targets)?;
    let scenes: BTreeMap<u32, Scene> = targets_by_image
        .keys()
        .map(|&scene_id| Ok((scene_id, split.scene(scene_id)?)))
        .collect::<Result<_>>()?;
    // VSD compares with the measured depth. A split without any (such as
    // the RGB-only LM-O copy) is scored on the other metrics, and the report
    // says why VSD is missing.
    let missing_depth = options
        .has(Metric::Vsd)
        .then(|| {
            scenes
                .values()
                .map(|scene| scene.dir().join("depth"))
                .find(|dir| !dir.is_dir())
        })
        .flatten();
    let options = &EvalOptions {
        metrics: options
            .metrics
            .iter()
            .copied()
            .filter(|&m| m != Metric::Vsd || missing_depth.is_none())
            .collect(),
        ..options.clone()
    };
    let mut estimates: BTreeMap<(u32, u32, u32), Vec<&ResultRow>> = BTreeMap::new();
    for row in results {
        estimates
            .entry((row.scene_id, row.im_id, row.obj_id))
            .or_default()
            .push(row);
    }

    let models = load_models(dataset, &models_info, targets, options)?;
    let mut tally = Tally::default();
    let mut first_missing_depth = None;
    let (mut images_total, mut images_with_depth) = (0, 0);
    for (&scene_id, images) in &targets_by_image {
        let scene = &scenes[&scene_id];
        for (&im_id, im_targets) in images {
            let frame = scene.frame(im_id)?;
            let image = ImageContext::new(frame, im_targets, options)?;
            images_total += 1;
            if image.depth_test.is_some() {
                images_with_depth += 1;
            } else if options.has(Metric::Vsd) && first_missing_depth.is_none() {
                first_missing_depth = Some(frame.depth_path());
            }
            for (&obj_id, &inst_count) in im_targets {
                let gts: Vec<(usize, &GtInstance)> = frame
                    .gt
                    .iter()
                    .enumerate()
                    .filter(|(_, g)| g.obj_id == obj_id)
                    .collect();
                if gts.is_empty() {
                    return Err(EvalError::TargetWithoutGt {
                        scene_id,
                        im_id,
                        obj_id,
                    });
                }
                let valid_count = gts.iter().filter(|(i, _)| image.gt_valid[*i]).count();
                *tally.targets.entry(obj_id).or_default() += valid_count;
                if image.depth_test.is_some() {
                    *tally.vsd_targets.entry(obj_id).or_default() += valid_count;
                }
                let rows = estimates
                    .get(&(scene_id, im_id, obj_id))
                    .map_or(&[][..], Vec::as_slice);
                let top: Vec<&ResultRow> = top_estimates(rows, |r| r.score, inst_count as usize)
                    .into_iter()
                    .copied()
                    .collect();
                let model = &models[&obj_id];
                image.score_object(&mut tally, obj_id, model, &top, &gts, options)?;
            }
        }
    }
    let options = &EvalOptions {
        metrics: options
            .metrics
            .iter()
            .copied()
            .filter(|&m| m != Metric::Vsd || images_with_depth > 0)
            .collect(),
        ..options.clone()
    };
    let mut report = tally.report(&targets_by_image, options);
    report.missing_depth = missing_depth.or(first_missing_depth);
    if options.has(Metric::Vsd) {
        report.vsd_images = Some((images_with_depth, images_total));
    }
    Ok(report)
}

/// The models of the target objects.
fn load_models(
    dataset: &Dataset,
    models_info: &BTreeMap<u32, bop::ModelInfo>,
    targets: &[Target],
    options: &EvalOptions,
) -> Result<BTreeMap<u32, ObjectModel>> {
    let mut models = BTreeMap::new();
    for t in targets {
        if models.contains_key(&t.obj_id) {
            continue;
        }
        let info = models_info.get(&t.obj_id).ok_or(EvalError::UnknownObject {
            listed_in: "targets",
            scene_id: t.scene_id,
            im_id: t.im_id,
            obj_id: t.obj_id,
        })?;
        models.insert(
            t.obj_id,
            ObjectModel::load(dataset, t.obj_id, info, options)?,
        );
    }
    Ok(models)
}

fn check_result(row: &ResultRow, models_info: &BTreeMap<u32, bop::ModelInfo>) -> Result<()> {
    let (scene_id, im_id, obj_id) = (row.scene_id, row.im_id, row.obj_id);
    if !models_info.contains_key(&obj_id) {
        return Err(EvalError::UnknownObject {
            listed_in: "results",
            scene_id,
            im_id,
            obj_id,
        });
    }
    let non_finite = |what| {
        Err(EvalError::NonFiniteEstimate {
            scene_id,
            im_id,
            obj_id,
            what,
        })
    };
    if !row.score.is_finite() {
        return non_finite("score");
    }
    if row
        .cam_from_obj
        .rotation
        .matrix()
        .iter()
        .any(|v| !v.is_finite())
    {
        return non_finite("rotation");
    }
    if row.cam_from_obj.translation.iter().any(|v| !v.is_finite()) {
        return non_finite("translation");
    }
    Ok(())
}

/// Targets as scene → image → object → `inst_count`.
type TargetsByImage = BTreeMap<u32, BTreeMap<u32, BTreeMap<u32, u32>>>;

fn organise_targets(targets: &[Target]) -> Result<TargetsByImage> {
    let mut by_image = TargetsByImage::new();
    for t in targets {
        let objects = by_image
            .entry(t.scene_id)
            .or_default()
            .entry(t.im_id)
            .or_default();
        if objects.insert(t.obj_id, t.inst_count).is_some() {
            return Err(EvalError::DuplicateTarget {
                scene_id: t.scene_id,
                im_id: t.im_id,
                obj_id: t.obj_id,
            });
        }
    }
    Ok(by_image)
}

/// Which of the frame's ground-truth instances count (eval_calc_scores.py).
fn valid_gt(
    frame: &Frame,
    im_targets: &BTreeMap<u32, u32>,
    validity: GtValidity,
) -> Result<Vec<bool>> {
    let visib: Vec<f64> = frame
        .gt
        .iter()
        .enumerate()
        .map(|(gt_index, g)| {
            g.info
                .map(|info| info.visib_fract)
                .ok_or(EvalError::MissingGtInfo {
                    scene_id: frame.scene_id,
                    im_id: frame.im_id,
                    gt_index,
                })
        })
        .collect::<Result<_>>()?;
    let mut valid = vec![false; frame.gt.len()];
    match validity {
        GtValidity::MinVisibFract(min) => {
            for (i, g) in frame.gt.iter().enumerate() {
                valid[i] = im_targets.contains_key(&g.obj_id) && visib[i] >= min;
            }
        }
        GtValidity::MostVisible => {
            let mut by_visibility: Vec<usize> = (0..frame.gt.len()).collect();
            by_visibility.sort_by(|&a, &b| visib[b].total_cmp(&visib[a]));
            let mut to_add = im_targets.clone();
            for i in by_visibility {
                if let Some(left) = to_add
                    .get_mut(&frame.gt[i].obj_id)
                    .filter(|left| **left > 0)
                {
                    valid[i] = true;
                    *left -= 1;
                }
            }
        }
    }
    Ok(valid)
}

/// What the metrics need of one object.
struct ObjectModel {
    diameter_m: f64,
    /// ADD-S rather than ADD.
    symmetric: bool,
    points: ModelPoints,
    /// For MSSD and MSPD; includes the identity.
    symmetries: Vec<Se3>,
    /// The evaluation mesh ready to rasterise, for VSD.
    raster: Option<Model>,
}

impl ObjectModel {
    fn load(
        dataset: &Dataset,
        obj_id: u32,
        info: &bop::ModelInfo,
        options: &EvalOptions,
    ) -> Result<Self> {
        let mesh = dataset.eval_model(obj_id)?;
        let points = ModelPoints::new(obj_id, &mesh.vertices_m)?;
        // bop_toolkit renders the same `models_eval` meshes for VSD.
        let raster = if options.has(Metric::Vsd) {
            let path = dataset
                .root()
                .join("models_eval")
                .join(format!("obj_{obj_id:06}.ply"));
            Some(Model::from_mesh(&mesh, &path)?)
        } else {
            None
        };
        Ok(Self {
            diameter_m: info.diameter_m,
            symmetric: info.is_symmetric(),
            points,
            symmetries: symmetry_transformations(info, options.max_sym_disc_step),
            raster,
        })
    }

    /// The estimate's centre is at least a diameter from the ground truth's:
    /// bop_toolkit gives such pairs an infinite ADD and MSSD.
    fn too_far(&self, est: &Se3, gt: &GtPose) -> bool {
        translation_error_m(&est.translation, &gt.translation) >= self.diameter_m
    }
}

/// Per-image data shared by the objects of the image.
struct ImageContext<'a> {
    frame: &'a Frame,
    camera: Camera,
    /// Which ground-truth instances count, by index.
    gt_valid: Vec<bool>,
    /// The measured depth, read only when VSD is asked for.
    depth_test: Option<DepthMap>,
}

impl<'a> ImageContext<'a> {
    fn new(
        frame: &'a Frame,
        im_targets: &BTreeMap<u32, u32>,
        options: &EvalOptions,
    ) -> Result<Self> {
        // An image without a depth image is scored on the other metrics;
        // VSD counts the targets of the images that have one.
        let depth_test = if options.has(Metric::Vsd) {
            match frame.depth_m() {
                Ok(depth) => Some(depth),
                Err(bop::BopError::MissingFile { .. }) => None,
                Err(e) => return Err(e.into()),
            }
        } else {
            None
        };
        Ok(Self {
            frame,
            camera: frame.camera()?,
            gt_valid: valid_gt(frame, im_targets, options.gt_validity)?,
            depth_test,
        })
    }

    /// Computes the errors of `top` (the evaluated estimates of one target
    /// object) w.r.t. its ground-truth instances `gts` and adds the matches
    /// of every criterion to `tally`.
    fn score_object(
        &self,
        tally: &mut Tally,
        obj_id: u32,
        model: &ObjectModel,
        top: &[&ResultRow],
        gts: &[(usize, &GtInstance)],
        options: &EvalOptions,
    ) -> Result<()> {
        let gt_valid = &self.gt_valid;
        let candidates = |error: &mut dyn FnMut(&Se3, &GtPose) -> f64| -> Vec<Candidate<1>> {
            top.iter()
                .map(|row| Candidate {
                    score: row.score,
                    errors: gts
                        .iter()
                        .map(|(i, g)| (*i, [error(&row.cam_from_obj, &GtPose::of(g))]))
                        .collect(),
                })
                .collect()
        };
        let count = |cands: &[Candidate<1>], thresholds: &[f64]| -> Vec<usize> {
            thresholds
                .iter()
                .map(|&th| matched(&match_poses(cands, gt_valid, [th])))
                .collect()
        };

        if options.has(Metric::Ad) {
            let cands = candidates(&mut |est, gt| {
                if model.too_far(est, gt) {
                    f64::INFINITY
                } else if model.symmetric {
                    model.points.adi(est, gt) / model.diameter_m
                } else {
                    model.points.add(est, gt) / model.diameter_m
                }
            });
            tally.add(ScoreKind::Ad, obj_id, count(&cands, &[AD_THRESHOLD]));
        }
        if options.has(Metric::Rete) {
            let re = candidates(&mut |est, gt| rotation_error_deg(est.rotation.matrix(), &gt.rotation));
            tally.add(ScoreKind::Re5, obj_id, count(&re, &[RE_THRESHOLD_DEG]));
            let rete: Vec<Candidate<2>> = top
                .iter()
                .map(|row| Candidate {
                    score: row.score,
                    errors: gts
                        .iter()
                        .map(|(i, g)| {
                            let (est, gt) = (&row.cam_from_obj, GtPose::of(g));
                            (
                                *i,
                                [
                                    rotation_error_deg(est.rotation.matrix(), &gt.rotation),
                                    translation_error_m(&est.translation, &gt.translation),
                                ],
                            )
                        })
                        .collect(),
                })
                .collect();
            let matches = match_poses(&rete, gt_valid, [RE_THRESHOLD_DEG, TE_THRESHOLD_M]);
            tally.add(ScoreKind::Re5Te1cm, obj_id, vec![matched(&matches)]);
        }
        if options.has(Metric::Mssd) {
            let cands = candidates(&mut |est, gt| {
                if model.too_far(est, gt) {
                    f64::INFINITY
                } else {
                    model.points.mssd(est, gt, &model.symmetries) / model.diameter_m
                }
            });
            tally.add(
                ScoreKind::Mssd,
                obj_id,
                count(&cands, &bop19_fraction_thresholds()),
            );
        }
        if options.has(Metric::Mspd) {
            let scale = MSPD_REFERENCE_WIDTH_PX / f64::from(self.camera.width);
            let intrinsics = self.frame.intrinsics;
            let cands = candidates(&mut |est, gt| {
                scale * model.points.mspd(est, gt, &intrinsics, &model.symmetries)
            });
            tally.add(
                ScoreKind::Mspd,
                obj_id,
                count(&cands, &bop19_mspd_thresholds_px()),
            );
        }
        // Both exist exactly when VSD is asked for.
        if let (Some(raster), Some(depth_test)) = (&model.raster, &self.depth_test) {
            let per_tau = self.vsd_errors(
                raster,
                depth_test,
                model.diameter_m,
                top,
                gts,
                options.vsd_delta_m,
            )?;
            let thresholds = bop19_fraction_thresholds();
            let counts = per_tau
                .iter()
                .flat_map(|cands| count(cands, &thresholds))
                .collect();
            tally.add(ScoreKind::Vsd, obj_id, counts);
        }
        Ok(())
    }

    /// VSD candidates, one list per τ. Each pose is rendered once.
    fn vsd_errors(
        &self,
        raster: &Model,
        depth_test: &DepthMap,
        diameter_m: f64,
        top: &[&ResultRow],
        gts: &[(usize, &GtInstance)],
        delta_m: f64,
    ) -> Result<Vec<Vec<Candidate<1>>>> {
        let taus = bop19_vsd_taus();
        let radius = 0.5 * diameter_m;
        let mut gt_depth: Vec<Option<DepthMap>> = vec![None; gts.len()];
        let mut per_tau: Vec<Vec<Candidate<1>>> = taus.iter().map(|_| Vec::new()).collect();
        for row in top {
            let est = &row.cam_from_obj;
            let mut est_depth: Option<DepthMap> = None;
            let mut errors_per_gt = Vec::with_capacity(gts.len());
            for (k, (gt_index, g)) in gts.iter().enumerate() {
                let errors = if sphere_projections_overlap(
                    radius,
                    &est.translation,
                    &g.cam_from_obj.translation,
                ) {
                    let est_map =
                        est_depth.get_or_insert_with(|| render_depth(&self.camera, raster, est));
                    let gt_map = gt_depth[k]
                        .get_or_insert_with(|| render_depth(&self.camera, raster, &g.cam_from_obj));
                    vsd(
                        depth_test,
                        est_map,
                        gt_map,
                        &self.frame.intrinsics,
                        delta_m,
                        &taus,
                        diameter_m,
                    )?
                } else {
                    vec![1.0; taus.len()]
                };
                errors_per_gt.push((*gt_index, errors));
            }
            for (t, cands) in per_tau.iter_mut().enumerate() {
                cands.push(Candidate {
                    score: row.score,
                    errors: errors_per_gt.iter().map(|(i, e)| (*i, [e[t]])).collect(),
                });
            }
        }
        Ok(per_tau)
    }
}

fn matched(matches: &[Option<usize>]) -> usize {
    matches.iter().flatten().count()
}

/// A family of recalls of the report, each counted at one or more criteria
/// (thresholds, or pairs of τ and threshold for VSD).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum ScoreKind {
    Ad,
    Re5,
    Re5Te1cm,
    Mssd,
    Mspd,
    Vsd,
}

impl ScoreKind {
    fn of(metric: Metric) -> &'static [ScoreKind] {
        match metric {
            Metric::Ad => &[ScoreKind::Ad],
            Metric::Rete => &[ScoreKind::Re5, ScoreKind::Re5Te1cm],
            Metric::Mssd => &[ScoreKind::Mssd],
            Metric::Mspd => &[ScoreKind::Mspd],
            Metric::Vsd => &[ScoreKind::Vsd],
        }
    }

    fn criteria(self) -> usize {
        match self {
            ScoreKind::Ad | ScoreKind::Re5 | ScoreKind::Re5Te1cm => 1,
            ScoreKind::Mssd => bop19_fraction_thresholds().len(),
            ScoreKind::Mspd => bop19_mspd_thresholds_px().len(),
            ScoreKind::Vsd => bop19_vsd_taus().len() * bop19_fraction_thresholds().len(),
        }
    }

    /// Sets the report's numbers of this family from the recall at each criterion.
    fn fill(self, scores: &mut Scores, recalls: &[f64]) {
        let average =
            (!recalls.is_empty()).then(|| recalls.iter().sum::<f64>() / recalls.len() as f64);
        match self {
            ScoreKind::Ad => scores.ad = recalls.first().copied(),
            ScoreKind::Re5 => scores.re5 = recalls.first().copied(),
            ScoreKind::Re5Te1cm => scores.re5_te1cm = recalls.first().copied(),
            ScoreKind::Mssd => {
                scores.mssd = recalls.get(MSSD_DEFAULT_THRESHOLD).copied();
                scores.ar_mssd = average;
            }
            ScoreKind::Mspd => {
                scores.mspd = recalls.get(MSPD_DEFAULT_THRESHOLD).copied();
                scores.ar_mspd = average;
            }
            ScoreKind::Vsd => scores.ar_vsd = average,
        }
    }
}

/// Counts of valid ground-truth instances and of matched ones.
#[derive(Default)]
struct Tally {
    /// Valid ground-truth instances per object.
    targets: BTreeMap<u32, usize>,
    /// Those of images with a depth image, which VSD is scored on.
    vsd_targets: BTreeMap<u32, usize>,
    /// Matched valid instances per family, object and criterion.
    true_positives: BTreeMap<ScoreKind, BTreeMap<u32, Vec<usize>>>,
}

impl Tally {
    fn add(&mut self, kind: ScoreKind, obj_id: u32, counts: Vec<usize>) {
        let sums = self
            .true_positives
            .entry(kind)
            .or_default()
            .entry(obj_id)
            .or_insert_with(|| vec![0; counts.len()]);
        for (sum, count) in sums.iter_mut().zip(counts) {
            *sum += count;
        }
    }

    /// The recalls per object and pooled over all objects.
    fn report(&self, targets_by_image: &TargetsByImage, options: &EvalOptions) -> Report {
        let mut objects: BTreeMap<u32, Scores> = targets_by_image
            .values()
            .flat_map(|images| images.values().flat_map(|objects| objects.keys().copied()))
            .map(|obj_id| {
                let n = self.targets.get(&obj_id).copied().unwrap_or(0);
                (
                    obj_id,
                    Scores {
                        n,
                        ..Scores::default()
                    },
                )
            })
            .collect();
        let mut overall = Scores {
            n: objects.values().map(|s| s.n).sum(),
            ..Scores::default()
        };
        for &kind in options.metrics.iter().flat_map(|&m| ScoreKind::of(m)) {
            let none_matched = vec![0; kind.criteria()];
            let mut pooled = none_matched.clone();
            let mut pooled_targets = 0;
            for (obj_id, scores) in objects.iter_mut() {
                let tps = self
                    .true_positives
                    .get(&kind)
                    .and_then(|per_object| per_object.get(obj_id))
                    .unwrap_or(&none_matched);
                for (sum, tp) in pooled.iter_mut().zip(tps) {
                    *sum += tp;
                }
                let n = match kind {
                    ScoreKind::Vsd => self.vsd_targets.get(obj_id).copied().unwrap_or(0),
                    _ => scores.n,
                };
                pooled_targets += n;
                kind.fill(scores, &recalls(tps, n));
            }
            kind.fill(&mut overall, &recalls(&pooled, pooled_targets));
        }
        overall.fill_ar();
        for scores in objects.values_mut() {
            scores.fill_ar();
        }
        Report {
            overall,
            objects,
            missing_depth: None,
            vsd_images: None,
        }
    }
}

/// bop_toolkit's `calc_recall` at each criterion: 0 without targets.
fn recalls(true_positives: &[usize], targets: usize) -> Vec<f64> {
    true_positives
        .iter()
        .map(|&tp| {
            if targets == 0 {
                0.0
            } else {
                tp as f64 / targets as f64
            }
        })
        .collect()
}
