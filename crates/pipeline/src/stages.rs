//! Which stages run for a target: GS-ICP, then the refiner's camera,
//! object and light stages (the paper's ablation), each switchable.

use std::fmt;
use std::str::FromStr;

/// The stages after the initial pose, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stages {
    /// GS-ICP against the observed depth (skipped when there is none).
    pub icp: bool,
    /// The refiner's stages.
    pub refine: refine::Stages,
}

impl Stages {
    /// All four: the full GS2POSE pipeline.
    pub fn all() -> Self {
        Self { icp: true, refine: refine::Stages { camera: true, object: true, light: true } }
    }

    /// No stage: the initial pose is the answer.
    pub fn none() -> Self {
        Self { icp: false, refine: refine::Stages { camera: false, object: false, light: false } }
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

    /// `none`, or a comma list of `icp`, `camera`, `object`, `light`.
    fn from_str(s: &str) -> Result<Self, String> {
        let mut stages = Self::none();
        if s.trim() == "none" {
            return Ok(stages);
        }
        for name in s.split(',').map(str::trim) {
            let flag = match name {
                "icp" => &mut stages.icp,
                "camera" => &mut stages.refine.camera,
                "object" => &mut stages.refine.object,
                "light" => &mut stages.refine.light,
                other => return Err(format!("unknown stage `{other}`: use a comma list of icp, camera, object, light, or none")),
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
        let names: Vec<&str> = [(self.icp, "icp"), (r.camera, "camera"), (r.object, "object"), (r.light, "light")]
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
        assert!("icp,icp".parse::<Stages>().unwrap_err().contains("twice"));
        assert!("camera,gravity".parse::<Stages>().unwrap_err().contains("gravity"));
    }
}
