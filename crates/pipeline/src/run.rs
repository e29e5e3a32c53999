//! A run over a BOP split: every target of a targets file, image by image,
//! through [`Estimator::estimate`], into a BOP results CSV.
//!
//! The CSV is appended image by image and synced ([`bop::ResultsWriter`]),
//! so a run that dies keeps every finished image; a rerun with the same
//! output skips the images already in it. A target that fails (no mask, no
//! model, a pose behind the camera, …) is recorded in the log with its
//! reason and the run goes on. Images whose every target failed have no row
//! and are tried again by a rerun.

use std::collections::btree_map::Entry;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use bop::{BopError, Dataset, DepthMap, Frame, ResultRow, ResultsWriter, Scene, Target};
use image::RgbImage;
use lie::Se3;
use serde_json::{json, Value};

use crate::error::{PipelineError, Result};
use crate::estimator::{Estimate, Estimator, PipelineOptions, ScoredStart, StageRecord, TargetImage};
use crate::init::{CoarseStage, CsvPoses, GtNoise, Init, InstanceKey};
use crate::masks::{nearest_to_pose, CandidateMask, Detections};
use crate::models::ModelLibrary;
use crate::vis::{Overlay, Stroke};

/// Where initial poses come from.
pub enum InitSource {
    Coarse(Box<CoarseStage>),
    GtNoise(GtNoise),
    Csv(CsvPoses),
}

impl InitSource {
    /// [`crate::CoarseInit::provenance_note`] of the coarse stage's Pose-Unet, where it has one.
    pub fn provenance_note(&self) -> Option<String> {
        match self {
            Self::Coarse(stage) => stage.posenet.as_ref().map(|posenet| posenet.provenance_note()),
            _ => None,
        }
    }

    fn name(&self) -> &'static str {
        match self {
            Self::Coarse(_) => "coarse",
            Self::GtNoise(_) => "gt-noise",
            Self::Csv(_) => "csv",
        }
    }
}

/// Where object masks come from.
pub enum MaskSource {
    /// The split's `mask_visib/` PNGs.
    MaskVisib,
    /// Rendered from the ground truth and the BOP meshes (`synth::frame_gt`,
    /// what `gs2pose masks` writes).
    GtRender,
    Detections(Detections),
}

/// Everything a run needs besides the dataset, the models and the GPU.
pub struct RunConfig {
    pub split: String,
    pub targets: Vec<Target>,
    pub init: InitSource,
    pub masks: MaskSource,
    /// Use the frames' depth (GS-ICP, the depth loss) where there is one.
    pub use_depth: bool,
    pub options: PipelineOptions,
    pub out_csv: PathBuf,
    /// Writes one overlay PNG per image here: the start in red, the estimate in green.
    pub vis_dir: Option<PathBuf>,
    /// Appends one JSON line per target instance here.
    pub log: Option<PathBuf>,
}

/// Where a run is, for a progress bar.
#[derive(Clone, Debug, Default)]
pub struct RunProgress {
    pub images_done: usize,
    pub images_total: usize,
    pub instances_ok: usize,
    pub instances_failed: usize,
    /// Something the user should hear now (a template bank being built).
    pub note: Option<String>,
}

/// What a run did.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    pub images: usize,
    /// Images skipped because the CSV already had them.
    pub images_resumed: usize,
    pub instances_ok: usize,
    pub instances_failed: usize,
    /// Each failed instance (the first of a target's when the whole target
    /// failed) with its reason, in run order; also in the log.
    pub failures: Vec<(InstanceKey, String)>,
    pub seconds: f64,
}

/// One instance to estimate: its start (a pose, or the coarse stage), its
/// mask and the ground truth it is paired with, if any (for the coarse
/// stage without a ground-truth mask: the one nearest to the chosen start,
/// known once it ran).
struct Job {
    key: InstanceKey,
    start: Option<Se3>,
    mask: CandidateMask,
    truth: Option<Se3>,
}

/// The frame's data every target of it shares.
struct LoadedFrame {
    rgb8: RgbImage,
    rgb: Vec<[f32; 3]>,
    depth: Option<DepthMap>,
}

/// Runs every target of `config` not yet in `config.out_csv`.
pub fn run_dataset(
    dataset: &Dataset,
    models: &mut ModelLibrary,
    estimator: &mut Estimator,
    config: &mut RunConfig,
    mut progress: impl FnMut(&RunProgress),
) -> Result<RunSummary> {
    let started = Instant::now();
    let split = dataset.split(&config.split)?;
    if let Some(parent) = config.out_csv.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| PipelineError::io(parent, e))?;
    }
    // The writer's lock comes before reading what is done, so that a second
    // run on the same output stops here instead of redoing every image.
    let mut writer = ResultsWriter::append(&config.out_csv)?;
    let done: BTreeSet<(u32, u32)> = bop::read_results(&config.out_csv)?.iter().map(|r| (r.scene_id, r.im_id)).collect();
    let mut images: BTreeMap<(u32, u32), Vec<&Target>> = BTreeMap::new();
    for t in &config.targets {
        images.entry((t.scene_id, t.im_id)).or_default().push(t);
    }
    let mut summary = RunSummary { images: images.len(), ..Default::default() };
    let mut state = RunProgress { images_total: images.len(), ..Default::default() };
    let mut log = config.log.as_deref().map(open_log).transpose()?;
    if let Some(dir) = &config.vis_dir {
        std::fs::create_dir_all(dir).map_err(|e| PipelineError::io(dir, e))?;
    }
    let mut overlay = config.vis_dir.as_ref().map(|_| Overlay::new(estimator.ctx()));
    let mut meshes: Option<BTreeMap<u32, synth::Model>> = None;
    let mut scenes: BTreeMap<u32, Scene> = BTreeMap::new();
    let init_name = config.init.name();

    for (&(scene_id, im_id), targets) in &images {
        if done.contains(&(scene_id, im_id)) {
            summary.images_resumed += 1;
            state.images_done += 1;
            progress(&state);
            continue;
        }
        let image_started = Instant::now();
        let fail = |key: InstanceKey, reason: String, log: &mut Option<LogFile>, state: &mut RunProgress, summary: &mut RunSummary| -> Result<()> {
            state.instances_failed += 1;
            summary.instances_failed += 1;
            write_log(log, &failed_record(key, init_name, &reason))?;
            summary.failures.push((key, reason));
            Ok(())
        };
        let scene = match scenes.entry(scene_id) {
            Entry::Occupied(known) => &*known.into_mut(),
            Entry::Vacant(slot) => match split.scene(scene_id) {
                Ok(scene) => &*slot.insert(scene),
                Err(e) => {
                    for t in targets {
                        fail(target_key(t, 0), format!("scene {scene_id}: {e}"), &mut log, &mut state, &mut summary)?;
                    }
                    state.images_done += 1;
                    progress(&state);
                    continue;
                }
            },
        };
        let loaded = scene.frame(im_id).map_err(PipelineError::from).and_then(|frame| {
            let camera = frame.camera()?;
            let loaded = load_frame(frame, config.use_depth)?;
            let masks = frame_masks(dataset, frame, &camera, &config.masks, loaded.depth.as_ref(), &mut meshes)?;
            Ok((frame, camera, loaded, masks))
        });
        let (frame, camera, loaded, gt_masks) = match loaded {
            Ok(v) => v,
            Err(e) => {
                for t in targets {
                    fail(target_key(t, 0), format!("image {im_id}: {e}"), &mut log, &mut state, &mut summary)?;
                }
                state.images_done += 1;
                progress(&state);
                continue;
            }
        };
        let mut canvas = overlay.as_ref().map(|_| loaded.rgb8.clone());
        let mut estimates: Vec<(InstanceKey, Estimate, f64)> = Vec::new();
        for target in targets {
            let jobs = match make_jobs(target, frame, &gt_masks, &config.masks, &config.init, &camera) {
                Ok(jobs) => jobs,
                Err(e) => {
                    fail(target_key(target, 0), e.to_string(), &mut log, &mut state, &mut summary)?;
                    continue;
                }
            };
            for job in jobs {
                let instance_started = Instant::now();
                let occluders = job.mask.gt_index.map(|own| other_masks(&gt_masks, own));
                let mut notes = |note: &str| {
                    state.note = Some(note.to_string());
                    progress(&state);
                };
                let outcome = models.get(estimator.ctx(), job.key.obj_id).and_then(|model| {
                    let image = TargetImage {
                        rgb: &loaded.rgb,
                        depth_m: loaded.depth.as_ref().map(|d| d.depth_m.as_slice()),
                        mask: &job.mask.mask.inside,
                        occluders: occluders.as_deref(),
                        camera,
                    };
                    let init = match (job.start, &mut config.init) {
                        (Some(pose), _) => Init::Pose(pose),
                        (None, InitSource::Coarse(coarse)) => Init::Coarse(coarse.sources(&mut notes)),
                        (None, _) => unreachable!("only the coarse stage makes jobs without a start"),
                    };
                    let estimate = estimator.estimate(model, &image, init, &config.options)?;
                    if let (Some(overlay), Some(canvas)) = (overlay.as_mut(), canvas.as_mut()) {
                        overlay.draw(estimator.ctx(), canvas, &camera, model, &estimate.stages[0].cam_from_obj, Stroke::INIT)?;
                        overlay.draw(estimator.ctx(), canvas, &camera, model, &estimate.cam_from_obj, Stroke::ESTIMATE)?;
                    }
                    Ok(estimate)
                });
                state.note = None;
                match outcome {
                    Ok(estimate) => {
                        let seconds = instance_started.elapsed().as_secs_f64();
                        let job = Job { truth: job.truth.or_else(|| nearest_truth(frame, job.key.obj_id, &estimate.stages[0].cam_from_obj)), ..job };
                        write_log(&mut log, &ok_record(&job, init_name, &estimate, seconds))?;
                        state.instances_ok += 1;
                        summary.instances_ok += 1;
                        estimates.push((job.key, estimate, job.mask.score));
                    }
                    Err(e) => fail(job.key, e.to_string(), &mut log, &mut state, &mut summary)?,
                }
            }
        }
        let time_s = image_started.elapsed().as_secs_f64();
        let rows: Vec<ResultRow> = estimates
            .iter()
            .map(|(key, estimate, mask_score)| ResultRow {
                scene_id: key.scene_id,
                im_id: key.im_id,
                obj_id: key.obj_id,
                score: estimate.score() * mask_score,
                cam_from_obj: estimate.cam_from_obj,
                time_s: Some(time_s),
            })
            .collect();
        if !rows.is_empty() {
            writer.write_image(&rows)?;
        }
        if let (Some(dir), Some(canvas)) = (&config.vis_dir, canvas) {
            let path = dir.join(format!("{scene_id:06}_{im_id:06}.png"));
            canvas.save(&path).map_err(|e| PipelineError::BadFile { path: path.clone(), reason: e.to_string() })?;
        }
        state.images_done += 1;
        progress(&state);
    }
    summary.seconds = started.elapsed().as_secs_f64();
    Ok(summary)
}

fn target_key(t: &Target, instance: u32) -> InstanceKey {
    InstanceKey { scene_id: t.scene_id, im_id: t.im_id, obj_id: t.obj_id, instance }
}

fn load_frame(frame: &Frame, use_depth: bool) -> Result<LoadedFrame> {
    let rgb8 = frame.rgb()?;
    let rgb = bop::unit_rgb(&rgb8);
    let depth = if use_depth {
        match frame.depth_m() {
            Ok(depth) => Some(depth),
            Err(BopError::MissingFile { .. }) => None,
            Err(e) => return Err(e.into()),
        }
    } else {
        None
    };
    Ok(LoadedFrame { rgb8, rgb, depth })
}

/// Ground-truth masks of every annotated instance of the frame (index =
/// `frame.gt` index) when the source is the ground truth; empty for
/// detections.
fn frame_masks(
    dataset: &Dataset,
    frame: &Frame,
    camera: &lie::Camera,
    source: &MaskSource,
    depth: Option<&DepthMap>,
    meshes: &mut Option<BTreeMap<u32, synth::Model>>,
) -> Result<Vec<CandidateMask>> {
    let candidate = |(gt_index, mask)| CandidateMask { mask, gt_index: Some(gt_index), score: 1.0 };
    match source {
        MaskSource::MaskVisib => {
            (0..frame.gt.len()).map(|i| Ok(candidate((i, frame.mask_visib(i)?)))).collect()
        }
        MaskSource::GtRender => {
            if meshes.is_none() {
                let info = dataset.models_info()?;
                let ids: Vec<u32> = info.keys().copied().collect();
                *meshes = Some(synth::load_models(&dataset.root().join("models"), &info, ids)?);
            }
            let meshes = meshes.as_ref().expect("loaded above");
            let gt = synth::frame_gt(camera, meshes, frame, depth)?;
            Ok(gt.into_iter().enumerate().map(|(i, g)| candidate((i, g.mask_visib))).collect())
        }
        MaskSource::Detections(_) => Ok(Vec::new()),
    }
}

/// The union of the ground-truth masks of every instance but `own`: where
/// another annotated object is in front. (Detections get none: their
/// masks overlap and repeat one another, and would hide the object itself.)
fn other_masks(gt_masks: &[CandidateMask], own: usize) -> Vec<bool> {
    let mut union = vec![false; gt_masks.get(own).map_or(0, |m| m.mask.inside.len())];
    for other in gt_masks.iter().enumerate().filter(|(i, _)| *i != own).map(|(_, m)| &m.mask.inside) {
        union.iter_mut().zip(other).for_each(|(u, &o)| *u |= o);
    }
    union
}

/// The ground truth of object `obj_id` in `frame` nearest to `pose`, for the log's error columns.
fn nearest_truth(frame: &Frame, obj_id: u32, pose: &Se3) -> Option<Se3> {
    frame
        .gt
        .iter()
        .filter(|gt| gt.obj_id == obj_id)
        .map(|gt| gt.cam_from_obj)
        .min_by(|a, b| (a.translation - pose.translation).norm().total_cmp(&(b.translation - pose.translation).norm()))
}

/// The instances of `target` to estimate, each with its start and mask.
fn make_jobs(
    target: &Target,
    frame: &Frame,
    gt_masks: &[CandidateMask],
    masks: &MaskSource,
    init: &InitSource,
    camera: &lie::Camera,
) -> Result<Vec<Job>> {
    let obj_id = target.obj_id;
    let wanted = target.inst_count as usize;
    let gt_of_obj: Vec<usize> = (0..frame.gt.len()).filter(|&i| frame.gt[i].obj_id == obj_id).collect();
    let candidates: Vec<CandidateMask> = match masks {
        MaskSource::Detections(detections) => {
            detections.masks(target.scene_id, target.im_id, obj_id, camera.width, camera.height)?
        }
        _ => gt_of_obj.iter().map(|&i| gt_masks[i].clone()).filter(|c| c.mask.count() > 0).collect(),
    };
    if candidates.is_empty() {
        return Err(PipelineError::NoMask(format!("no non-empty mask of object {obj_id} in this image")));
    }
    let key = |instance: usize| target_key(target, instance as u32);
    let pick_mask = |pose: &Se3, gt_index: Option<usize>| -> Result<CandidateMask> {
        gt_index
            .and_then(|i| candidates.iter().find(|c| c.gt_index == Some(i)))
            .or_else(|| nearest_to_pose(&candidates, pose, &camera.intrinsics))
            .cloned()
            .ok_or_else(|| PipelineError::NoMask(format!("no mask of object {obj_id} near the initial pose")))
    };
    let mut jobs = Vec::new();
    match init {
        InitSource::GtNoise(noise) => {
            if gt_of_obj.is_empty() {
                return Err(PipelineError::NoInit(format!("gt-noise: image has no ground truth of object {obj_id}")));
            }
            for (n, &i) in gt_of_obj.iter().take(wanted).enumerate() {
                let truth = frame.gt[i].cam_from_obj;
                let init = noise.perturb(&truth, key(n));
                jobs.push(Job { key: key(n), start: Some(init), mask: pick_mask(&truth, Some(i))?, truth: Some(truth) });
            }
        }
        InitSource::Csv(poses) => {
            let rows = poses.poses(target.scene_id, target.im_id, obj_id)?;
            for (n, row) in rows.iter().take(wanted).enumerate() {
                let init = row.cam_from_obj;
                jobs.push(Job { key: key(n), start: Some(init), mask: pick_mask(&init, None)?, truth: nearest_truth(frame, obj_id, &init) });
            }
        }
        InitSource::Coarse(_) => {
            for (n, mask) in candidates.iter().take(wanted).enumerate() {
                let truth = mask.gt_index.map(|i| frame.gt[i].cam_from_obj);
                jobs.push(Job { key: key(n), start: None, mask: mask.clone(), truth });
            }
        }
    }
    Ok(jobs)
}

type LogFile = (File, PathBuf);

fn open_log(path: &Path) -> Result<LogFile> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| PipelineError::io(parent, e))?;
    }
    let file = OpenOptions::new().create(true).append(true).open(path).map_err(|e| PipelineError::io(path, e))?;
    Ok((file, path.into()))
}

fn write_log(log: &mut Option<LogFile>, record: &Value) -> Result<()> {
    if let Some((file, path)) = log {
        writeln!(file, "{record}").and_then(|_| file.flush()).map_err(|e| PipelineError::io(path.as_path(), e))?;
    }
    Ok(())
}

fn key_fields(key: InstanceKey) -> Value {
    json!({"scene_id": key.scene_id, "im_id": key.im_id, "obj_id": key.obj_id, "instance": key.instance})
}

fn failed_record(key: InstanceKey, init: &str, reason: &str) -> Value {
    let mut record = key_fields(key);
    record["status"] = json!("failed");
    record["init"] = json!(init);
    record["error"] = json!(reason);
    record
}

/// R row-major, t in millimetres (BOP's units), and, when the instance has
/// a ground truth, the rotation (degrees) and translation (mm) errors.
fn pose_fields(pose: &Se3, truth: Option<&Se3>) -> Value {
    let r = pose.rotation.matrix();
    let mut fields = json!({
        "R": (0..9).map(|k| r[(k / 3, k % 3)]).collect::<Vec<f64>>(),
        "t_mm": pose.translation.iter().map(|v| v * 1e3).collect::<Vec<f64>>(),
    });
    if let Some(truth) = truth {
        fields["re_deg"] = json!(pose.rotation.angle_to(&truth.rotation).to_degrees());
        fields["te_mm"] = json!((pose.translation - truth.translation).norm() * 1e3);
    }
    fields
}

fn stage_record(s: &StageRecord, truth: Option<&Se3>) -> Value {
    let mut v = pose_fields(&s.cam_from_obj, truth);
    v["stage"] = json!(s.stage);
    v["loss"] = json!(s.loss);
    v["iterations"] = json!(s.iterations);
    v["seconds"] = json!(s.seconds);
    v["note"] = json!(s.note);
    v
}

fn ok_record(job: &Job, init: &str, estimate: &Estimate, seconds: f64) -> Value {
    let mut record = key_fields(job.key);
    record["status"] = json!("ok");
    record["init"] = json!(init);
    record["seconds"] = json!(seconds);
    record["refine_seconds"] = json!(estimate.refine_seconds);
    record["score"] = json!(estimate.score());
    record["final"] = pose_fields(&estimate.cam_from_obj, job.truth.as_ref());
    record["stages"] = Value::Array(estimate.stages.iter().map(|s| stage_record(s, job.truth.as_ref())).collect());
    if !estimate.starts.is_empty() {
        let start = |s: &ScoredStart| {
            let mut v = json!({"init": pose_fields(&s.init, job.truth.as_ref()), "aligned": pose_fields(&s.aligned, job.truth.as_ref()), "fit": s.fit, "colour": s.colour});
            if let Some(fit) = s.race_fit {
                v["race_fit"] = json!(fit);
            }
            if let Some(refined) = &s.refined {
                let mut r = pose_fields(&refined.cam_from_obj, job.truth.as_ref());
                r["fit"] = json!(refined.fit);
                r["seconds"] = json!(refined.seconds);
                v["refined"] = r;
            }
            v
        };
        record["starts"] = Value::Array(estimate.starts.iter().map(start).collect());
    }
    record
}
