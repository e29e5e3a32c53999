//! The scores of an evaluation, as JSON and as a plain-text table.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{EvalError, Result};

/// The recalls of one object (or of all), each in [0, 1]; `None` for what
/// was not computed. The field names are the JSON keys.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Scores {
    /// Valid ground-truth instances evaluated: the recalls' denominator.
    pub n: usize,
    /// ADD recall at 0.1·diameter, ADD-S for objects with symmetries.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ad: Option<f64>,
    /// Rotation error below 5°.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub re5: Option<f64>,
    /// Rotation error below 5° and translation error below 1 cm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub re5_te1cm: Option<f64>,
    /// MSSD recall at 0.2·diameter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mssd: Option<f64>,
    /// MSPD recall at 10 px (errors scaled to a 640 px wide image).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mspd: Option<f64>,
    /// MSSD recall averaged over 0.05..0.50·diameter (AR_MSSD of BOP19).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ar_mssd: Option<f64>,
    /// MSPD recall averaged over 5..50 px at 640 px width (AR_MSPD).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ar_mspd: Option<f64>,
    /// VSD recall averaged over τ and the thresholds 0.05..0.50 (AR_VSD).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ar_vsd: Option<f64>,
    /// AR_BOP19: the mean of `ar_vsd`, `ar_mssd` and `ar_mspd`, when all three exist.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ar: Option<f64>,
}

impl Scores {
    pub(crate) fn fill_ar(&mut self) {
        if let (Some(vsd), Some(mssd), Some(mspd)) = (self.ar_vsd, self.ar_mssd, self.ar_mspd) {
            self.ar = Some((vsd + mssd + mspd) / 3.0);
        }
    }

    /// Every recall with its JSON key, in the order of the table.
    pub fn recalls(&self) -> [(&'static str, Option<f64>); 9] {
        [
            ("ad", self.ad),
            ("re5", self.re5),
            ("re5_te1cm", self.re5_te1cm),
            ("mssd", self.mssd),
            ("mspd", self.mspd),
            ("ar_mssd", self.ar_mssd),
            ("ar_mspd", self.ar_mspd),
            ("ar_vsd", self.ar_vsd),
            ("ar", self.ar),
        ]
    }
}

/// Scores over all targets and per object.
///
/// Serialises as `{"overall": {...}, "objects": {"1": {...}, ...}}`;
/// [`fmt::Display`] prints the table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// Recalls pooled over all targets (not the mean of the objects').
    pub overall: Scores,
    /// Per object of the targets file.
    pub objects: BTreeMap<u32, Scores>,
    /// VSD was asked for but this is missing: a target scene's `depth/`
    /// folder (VSD, `ar_vsd` and `ar`, was skipped), or else the first
    /// missing depth image of a target image (VSD counts only the targets
    /// of the images that have one; see `vsd_images`).
    #[serde(skip)]
    pub missing_depth: Option<PathBuf>,
    /// With VSD asked for: (target images with a depth image, target images).
    #[serde(skip)]
    pub vsd_images: Option<(usize, usize)>,
}

impl Report {
    pub fn to_json(&self) -> String {
        // A struct of numbers and maps with integer keys always serialises.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    pub fn write_json(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_json() + "\n").map_err(|source| EvalError::Io {
            path: path.into(),
            source,
        })
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let shown: Vec<&str> = self
            .overall
            .recalls()
            .iter()
            .filter(|(_, v)| v.is_some())
            .map(|(name, _)| *name)
            .collect();
        write!(f, "{:>8} {:>8}", "object", "n")?;
        for name in &shown {
            write!(f, " {name:>9}")?;
        }
        writeln!(f)?;
        let row = |f: &mut fmt::Formatter<'_>, label: &str, scores: &Scores| {
            write!(f, "{label:>8} {:>8}", scores.n)?;
            for (name, value) in scores.recalls() {
                if shown.contains(&name) {
                    match value {
                        Some(v) => write!(f, " {v:>9.4}")?,
                        None => write!(f, " {:>9}", "-")?,
                    }
                }
            }
            writeln!(f)
        };
        for (obj_id, scores) in &self.objects {
            row(f, &obj_id.to_string(), scores)?;
        }
        row(f, "all", &self.overall)?;
        match (&self.missing_depth, self.vsd_images) {
            (Some(missing), Some((with_depth, images))) if with_depth > 0 => writeln!(
                f,
                "VSD on {with_depth} of {images} images: the others have no depth image (first: {}); ar_vsd and ar count those {with_depth} images' targets only.",
                missing.display()
            )?,
            (Some(missing), _) => writeln!(
                f,
                "VSD skipped: the split has no depth images ({} does not exist), so no ar_vsd and no ar.",
                missing.display()
            )?,
            _ => {}
        }
        if self.missing_depth.is_none()
            && self.overall.ar.is_none()
            && (self.overall.ar_mssd.is_some() || self.overall.ar_mspd.is_some())
        {
            writeln!(f, "ar (AR_BOP19) needs the metrics vsd, mssd and mspd.")?;
        }
        Ok(())
    }
}
