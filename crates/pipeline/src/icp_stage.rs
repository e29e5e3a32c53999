//! The GS-ICP stage: registrations from the initial pose and from the extra
//! starts of [`IcpStarts`], the one of best fit kept if it fits no worse
//! than the start.

use std::time::Instant;

use icp::{IcpOptions, Observation};
use lie::{Se3, Vector6};

use crate::error::Result;
use crate::estimator::{Estimator, PipelineOptions, Stage, StageRecord, TargetImage};
use crate::fit::FitWindow;
use crate::models::ObjectModel;

/// The extra starts of GS-ICP (each a full registration, ≈ 70 ms at
/// 640×480 on lavapipe).
#[derive(Clone, Debug, PartialEq)]
pub struct IcpStarts {
    /// From the initial pose turned by this angle (degrees) about each
    /// object axis, both ways (6 starts); `None`: none.
    pub turn_deg: Option<f64>,
    /// From the initial pose with the first stage moving only the
    /// translation (the first stage's pull toward the depth, before a
    /// rotation is fitted to the wrong correspondences of a far start).
    pub translation_first: bool,
}

impl IcpStarts {
    /// The initial pose alone.
    pub fn none() -> Self {
        Self { turn_deg: None, translation_first: false }
    }
}

impl std::str::FromStr for IcpStarts {
    type Err = String;

    /// `init` (the initial pose alone), or a comma list of `translation`
    /// and `turn:DEG` (the initial pose is always a start).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let mut starts = Self::none();
        if s.trim() == "init" {
            return Ok(starts);
        }
        for item in s.split(',').map(str::trim) {
            match item.split_once(':') {
                None if item == "translation" && !starts.translation_first => starts.translation_first = true,
                Some(("turn", deg)) if starts.turn_deg.is_none() => {
                    let deg: f64 = deg.trim().parse().map_err(|_| format!("`{item}`: the turn must be a number of degrees"))?;
                    if !(deg > 0.0 && deg < 180.0) {
                        return Err(format!("`{item}`: the turn must be in (0, 180) degrees"));
                    }
                    starts.turn_deg = Some(deg);
                }
                _ => return Err(format!("`{item}` in `{s}`: use init, or a comma list of translation and turn:DEG, each once")),
            }
        }
        Ok(starts)
    }
}

impl std::fmt::Display for IcpStarts {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let mut items = Vec::new();
        if self.translation_first {
            items.push("translation".to_string());
        }
        if let Some(deg) = self.turn_deg {
            items.push(format!("turn:{deg}"));
        }
        if items.is_empty() {
            f.write_str("init")
        } else {
            f.write_str(&items.join(","))
        }
    }
}

impl Estimator {
    /// GS-ICP from `init` and from [`PipelineOptions::icp_starts`]; the
    /// accepted registration of best fit, or `init` with the reason it was
    /// kept.
    pub(crate) fn icp_stage(&mut self, model: &ObjectModel, image: &TargetImage, init: Se3, options: &PipelineOptions) -> Result<StageRecord> {
        let started = Instant::now();
        let mut record = StageRecord { stage: Stage::Icp, cam_from_obj: init, loss: None, iterations: 0, seconds: None, note: None };
        let Some(depth) = image.depth_m else {
            record.note = Some("skipped: no depth".into());
            return Ok(record);
        };
        let (mut accepted, iterations, first_failure) = register_starts(model, image, depth, &init, options);
        record.iterations = iterations;
        let chosen = match (options.max_icp_fit_loss, accepted.len()) {
            (_, 0) => {
                record.note = first_failure;
                None
            }
            (None, 1) => accepted.pop(),
            (max_loss, _) => {
                let window = FitWindow::around_mask(image)?;
                let mut unique: Vec<icp::Registration> = Vec::with_capacity(accepted.len());
                for registration in accepted {
                    // Starts that converged to one pose fit alike: render it once.
                    if !unique.iter().any(|seen| same_pose(&seen.cam_from_obj, &registration.cam_from_obj)) {
                        unique.push(registration);
                    }
                }
                // The registrations, and the start where it is compared, in one batch.
                let mut poses: Vec<Se3> = unique.iter().map(|r| r.cam_from_obj).collect();
                poses.extend(max_loss.map(|_| init));
                let fits = self.fit_scores(model, &window, &poses, true)?;
                let (fit, best) = fits.iter().copied().zip(unique).max_by(|a, b| a.0.total_cmp(&b.0)).expect("one at least");
                match max_loss {
                    Some(max_loss) => {
                        let before = *fits.last().expect("the start is scored");
                        if fit < before - max_loss {
                            record.note = Some(format!("rejected: fit {fit:.3} < {before:.3} before ICP"));
                            None
                        } else {
                            Some(best)
                        }
                    }
                    None => Some(best),
                }
            }
        };
        if let Some(registration) = chosen {
            record.cam_from_obj = registration.cam_from_obj;
            record.loss = Some(registration.rmse_m);
        }
        record.seconds = Some(started.elapsed().as_secs_f64());
        Ok(record)
    }

}

/// GS-ICP from every start of [`icp_starts`] against one target cloud: the
/// registrations that passed the inlier test, the Gauss-Newton steps of all
/// starts, and why the first failed start failed.
fn register_starts(
    model: &ObjectModel,
    image: &TargetImage,
    depth_m: &[f32],
    init: &Se3,
    options: &PipelineOptions,
) -> (Vec<icp::Registration>, u32, Option<String>) {
    let target = Observation::new(image.camera, depth_m, image.mask).and_then(|observation| {
        let target = icp::TargetCloud::from_observation(&observation, &options.icp.target, options.icp.min_points)?;
        Ok((observation, target))
    });
    let (observation, target) = match target {
        Ok(prepared) => prepared,
        Err(e) => return (Vec::new(), 0, Some(format!("not registrable: {e}"))),
    };
    let (mut accepted, mut iterations, mut first_failure) = (Vec::new(), 0, None);
    for (start, icp_options) in icp_starts(init, options) {
        match icp::register_to(&model.raycaster, &observation, &target, &start, &icp_options) {
            Ok(registration) => {
                iterations += registration.iterations as u32;
                if registration.inlier_fraction >= options.min_icp_inlier_fraction {
                    accepted.push(registration);
                } else {
                    first_failure.get_or_insert(format!(
                        "rejected: inlier fraction {:.2} < {:.2}",
                        registration.inlier_fraction, options.min_icp_inlier_fraction
                    ));
                }
            }
            Err(e) => {
                first_failure.get_or_insert(format!("not registrable: {e}"));
            }
        }
    }
    (accepted, iterations, first_failure)
}

/// Whether two registrations ended within 0.1° and 0.2 mm of each other.
fn same_pose(a: &Se3, b: &Se3) -> bool {
    a.rotation.angle_to(&b.rotation).to_degrees() < 0.1 && (a.translation - b.translation).norm() < 2e-4
}

/// Where GS-ICP starts, with the options of each start.
fn icp_starts(init: &Se3, options: &PipelineOptions) -> Vec<(Se3, IcpOptions)> {
    let mut starts = vec![(*init, options.icp.clone())];
    if options.icp_starts.translation_first && options.icp.translation_only_stages == 0 {
        starts.push((*init, IcpOptions { translation_only_stages: 1, ..options.icp.clone() }));
    }
    if let Some(turn_deg) = options.icp_starts.turn_deg {
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                let mut tau = Vector6::zeros();
                tau[3 + axis] = sign * turn_deg.to_radians();
                starts.push((init.right_perturb(&tau), options.icp.clone()));
            }
        }
    }
    starts
}

#[cfg(test)]
mod tests {
    use super::*;
    use lie::So3;

    #[test]
    fn icp_starts_parse_and_round_trip() {
        for text in ["init", "translation", "turn:20", "translation,turn:12.5"] {
            let starts: IcpStarts = text.parse().unwrap();
            assert_eq!(starts.to_string(), text);
        }
        assert_eq!("turn:20,translation".parse::<IcpStarts>().unwrap().to_string(), "translation,turn:20");
        for bad in ["", "turn", "turn:x", "turn:0", "turn:200", "translation,translation", "spin:3"] {
            assert!(bad.parse::<IcpStarts>().is_err(), "{bad}");
        }
        let (init, options) = (Se3::identity(), PipelineOptions::default());
        let all = IcpStarts { turn_deg: Some(20.0), translation_first: true };
        let starts = icp_starts(&init, &PipelineOptions { icp_starts: all, ..options.clone() });
        assert_eq!(starts.len(), 8);
        assert_eq!(starts[1].1.translation_only_stages, 1);
        for (pose, _) in &starts[2..] {
            assert!((pose.rotation.angle_to(&So3::identity()).to_degrees() - 20.0).abs() < 1e-9 && pose.translation.norm() < 1e-12);
        }
        assert_eq!(icp_starts(&init, &PipelineOptions { icp_starts: IcpStarts::none(), ..options }).len(), 1);
    }
}
