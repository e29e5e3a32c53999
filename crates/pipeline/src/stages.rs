//! Which stages run for a target: the silhouette alignment of a coarse
//! start, GS-ICP, then the refiner's camera, object and light stages (the
//! paper's ablation), each switchable.

use std::fmt;
use std::str::FromStr;

/// The stages after the initial pose, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stages {
    /// Scale and shift the start's translation so that the model's
    /// silhouette matches the mask in area and centroid (for starts whose
    /// depth is unreliable: PnP on a Pose-Unet NOCS crop).
    pub align: bool,
    /// GS-ICP against the observed depth (skipped when there is none).
    pub icp: bool,
    /// The refiner's stages.
    pub refine: refine::Stages,
    /// [`Stages::align`] once more after the refiner, kept only if the fit
    /// (with depth, where there is depth) improves: the refined rotation
    /// makes the silhouette's size a better cue to the depth than the
    /// coarse one did, and an RGB-only refiner hardly moves the depth.
    pub realign: bool,
}

impl Stages {
    /// GS-ICP and the three refiner stages: the full GS2POSE pipeline from a
    /// given start.
    pub fn all() -> Self {
        Self { align: false, icp: true, refine: refine::Stages { camera: true, object: true, light: true }, realign: false }
    }

    /// [`Stages::all`] between two silhouette alignments: from the coarse stage.
    pub fn from_coarse() -> Self {
        Self { align: true, realign: true, ..Self::all() }
    }

    /// No stage: the initial pose is the answer.
    pub fn none() -> Self {
        Self { align: false, icp: false, refine: refine::Stages { camera: false, object: false, light: false }, realign: false }
    }

    /// Whether any refiner stage runs.
    pub fn refines(&self) -> bool {
        let r = self.refine;
        r.camera || r.object || r.light
    }
}

impl Default for Stages {
    fn default() -> Self {
        Self::all()
    }
}

impl FromStr for Stages {
    type Err = String;

    /// `none`, or a comma list of `align`, `icp`, `camera`, `object`,
    /// `light`, `realign` (run in that order whatever the list's).
    fn from_str(s: &str) -> Result<Self, String> {
        let mut stages = Self::none();
        if s.trim() == "none" {
            return Ok(stages);
        }
        for name in s.split(',').map(str::trim) {
            let flag = match name {
                "align" => &mut stages.align,
                "icp" => &mut stages.icp,
                "camera" => &mut stages.refine.camera,
                "object" => &mut stages.refine.object,
                "light" => &mut stages.refine.light,
                "realign" => &mut stages.realign,
                other => {
                    return Err(format!("unknown stage `{other}`: use a comma list of align, icp, camera, object, light, realign, or none"))
                }
            };
            if *flag {
                return Err(format!("stage `{name}` is listed twice in `{s}`"));
            }
            *flag = true;
        }
        Ok(stages)
    }
}

impl fmt::Display for Stages {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = self.refine;
        let names: Vec<&str> = [(self.align, "align"), (self.icp, "icp"), (r.camera, "camera"), (r.object, "object"), (r.light, "light"), (self.realign, "realign")]
            .into_iter()
            .filter_map(|(on, name)| on.then_some(name))
            .collect();
        if names.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&names.join(","))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lists_and_none_and_round_trips() {
        assert_eq!("none".parse::<Stages>().unwrap(), Stages::none());
        assert_eq!("icp,camera,object,light".parse::<Stages>().unwrap(), Stages::all());
        let some: Stages = "object, icp".parse().unwrap();
        assert!(some.icp && some.refine.object && !some.refine.camera && !some.refine.light);
        assert_eq!(some.to_string(), "icp,object");
        assert_eq!(Stages::none().to_string(), "none");
        assert_eq!("align,icp,camera,object,light,realign".parse::<Stages>().unwrap(), Stages::from_coarse());
        assert_eq!(Stages::from_coarse().to_string(), "align,icp,camera,object,light,realign");
        assert_eq!("realign,icp".parse::<Stages>().unwrap().to_string(), "icp,realign");
        assert!("icp,icp".parse::<Stages>().unwrap_err().contains("twice"));
        assert!("camera,gravity".parse::<Stages>().unwrap_err().contains("gravity"));
    }
}
