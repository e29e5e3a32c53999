//! Where a target's object mask comes from: BOP's `mask_visib/`, masks
//! rendered from the ground truth (for datasets that ship none), or a BOP
//! detection file with RLE segmentations (what CNOS and the BOP default
//! detections write).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bop::Mask;
use lie::{Intrinsics, Se3};
use serde::Deserialize;

use crate::error::{PipelineError, Result};

/// A mask the run can pair with an initial pose.
#[derive(Clone, Debug)]
pub struct CandidateMask {
    pub mask: Mask,
    /// The ground-truth instance (index into `frame.gt`) the mask belongs
    /// to, when it comes from the ground truth.
    pub gt_index: Option<usize>,
    /// The detector's score (1 for ground-truth masks).
    pub score: f64,
}

impl CandidateMask {
    /// Mean pixel position; `None` for an empty mask.
    fn centroid(&self) -> Option<[f64; 2]> {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for (i, _) in self.mask.inside.iter().enumerate().filter(|(_, &m)| m) {
            sx += (i % self.mask.width as usize) as f64;
            sy += (i / self.mask.width as usize) as f64;
            n += 1;
        }
        (n > 0).then(|| [sx / n as f64, sy / n as f64])
    }
}

/// The candidate whose centroid lies nearest to where `cam_from_obj` puts
/// the object's origin: how a pose from a CSV, or a ground-truth start, is
/// paired with a detection.
pub fn nearest_to_pose<'a>(candidates: &'a [CandidateMask], cam_from_obj: &Se3, intrinsics: &Intrinsics) -> Option<&'a CandidateMask> {
    if cam_from_obj.translation.z <= 0.0 {
        return None;
    }
    let [u, v] = intrinsics.project(&cam_from_obj.translation);
    candidates
        .iter()
        .filter_map(|c| c.centroid().map(|[x, y]| (c, (x - u).powi(2) + (y - v).powi(2))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, _)| c)
}

/// One detection of a BOP detection JSON (a list of these).
#[derive(Clone, Debug, Deserialize)]
struct DetectionRecord {
    scene_id: u32,
    image_id: u32,
    category_id: u32,
    score: f64,
    segmentation: Rle,
}

/// COCO run-length encoding, column-major, starting with a run of zeros;
/// `counts` as a list (uncompressed, bop_toolkit) or as COCO's compressed
/// string (pycocotools).
#[derive(Clone, Debug, Deserialize)]
struct Rle {
    /// `[height, width]`.
    size: [u32; 2],
    counts: RleCounts,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
enum RleCounts {
    List(Vec<u64>),
    Compressed(String),
}

/// The detections of a file, by image and object, best score first.
#[derive(Clone, Debug, Default)]
pub struct Detections {
    path: PathBuf,
    by_target: BTreeMap<(u32, u32, u32), Vec<(f64, Rle)>>,
}

impl Detections {
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| PipelineError::io(path, e))?;
        let records: Vec<DetectionRecord> = serde_json::from_str(&text)
            .map_err(|e| PipelineError::BadFile { path: path.into(), reason: format!("not a BOP detection list: {e}") })?;
        let mut by_target: BTreeMap<(u32, u32, u32), Vec<(f64, Rle)>> = BTreeMap::new();
        for r in records {
            by_target.entry((r.scene_id, r.image_id, r.category_id)).or_default().push((r.score, r.segmentation));
        }
        for list in by_target.values_mut() {
            list.sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        Ok(Self { path: path.into(), by_target })
    }

    /// The decoded masks of object `obj_id` in image (`scene_id`, `im_id`),
    /// best first, checked against the frame size.
    pub fn masks(&self, scene_id: u32, im_id: u32, obj_id: u32, width: u32, height: u32) -> Result<Vec<CandidateMask>> {
        let Some(list) = self.by_target.get(&(scene_id, im_id, obj_id)) else { return Ok(Vec::new()) };
        list.iter()
            .map(|(score, rle)| {
                let bad = |reason: String| PipelineError::BadFile {
                    path: self.path.clone(),
                    reason: format!("detection of object {obj_id} in scene {scene_id} image {im_id}: {reason}"),
                };
                if rle.size != [height, width] {
                    return Err(bad(format!("RLE size {:?} is not the frame's [{height}, {width}]", rle.size)));
                }
                let mask = decode_rle(rle).map_err(bad)?;
                Ok(CandidateMask { mask, gt_index: None, score: *score })
            })
            .collect()
    }
}

fn decode_rle(rle: &Rle) -> Result<Mask, String> {
    let [height, width] = rle.size;
    let counts = match &rle.counts {
        RleCounts::List(list) => list.clone(),
        RleCounts::Compressed(text) => decompress_counts(text)?,
    };
    let n = width as usize * height as usize;
    if counts.iter().sum::<u64>() != n as u64 {
        return Err(format!("RLE counts sum to {}, the mask has {n} pixels", counts.iter().sum::<u64>()));
    }
    let mut inside = vec![false; n];
    let mut at = 0usize;
    for (run, &count) in counts.iter().enumerate() {
        if run % 2 == 1 {
            for k in at..at + count as usize {
                // Column-major: k = x·height + y.
                let (x, y) = (k / height as usize, k % height as usize);
                inside[y * width as usize + x] = true;
            }
        }
        at += count as usize;
    }
    Ok(Mask { width, height, inside })
}

/// COCO's compressed counts: each count is a variable-length run of 6-bit
/// groups (character − 48; bit 5 = more follows, the last group's bit 4 =
/// sign), and counts after the second are stored as differences to the one
/// two places before. Written here because no maintained Rust crate reads
/// pycocotools' format.
fn decompress_counts(text: &str) -> Result<Vec<u64>, String> {
    let bytes = text.as_bytes();
    let mut counts: Vec<i64> = Vec::new();
    let mut p = 0;
    while p < bytes.len() {
        let (mut value, mut shift) = (0i64, 0u32);
        loop {
            let c = i64::from(bytes.get(p).copied().ok_or("compressed RLE ends inside a count")?) - 48;
            if !(0..64).contains(&c) {
                return Err(format!("byte {p} of the compressed RLE is not a count character"));
            }
            if shift > 55 {
                return Err("compressed RLE count too long".into());
            }
            value |= (c & 0x1f) << shift;
            p += 1;
            shift += 5;
            if c & 0x20 == 0 {
                if c & 0x10 != 0 {
                    value |= -1i64 << shift;
                }
                break;
            }
        }
        if counts.len() > 2 {
            value += counts[counts.len() - 2];
        }
        counts.push(value);
    }
    counts.into_iter().map(|c| u64::try_from(c).map_err(|_| format!("negative RLE count {c}"))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// pycocotools' encoder, written from its description, to check the
    /// decoder against masks whose counts need several groups and differences.
    fn compress(counts: &[i64]) -> String {
        let mut out = String::new();
        for (i, &c) in counts.iter().enumerate() {
            let mut x = if i > 2 { c - counts[i - 2] } else { c };
            loop {
                let mut group = x & 0x1f;
                x >>= 5;
                let more = if group & 0x10 != 0 { x != -1 } else { x != 0 };
                if more {
                    group |= 0x20;
                }
                out.push((group as u8 + 48) as char);
                if !more {
                    break;
                }
            }
        }
        out
    }

    #[test]
    fn list_and_compressed_counts_decode_to_the_same_column_major_mask() {
        // A 4 (high) x 3 (wide) mask: column 0 rows 1-2, column 2 rows 0-3.
        let list = Rle { size: [4, 3], counts: RleCounts::List(vec![1, 2, 5, 4]) };
        let mask = decode_rle(&list).unwrap();
        let expected = [[false, false, true], [true, false, true], [true, false, true], [false, false, true]];
        for (y, row) in expected.iter().enumerate() {
            for (x, &v) in row.iter().enumerate() {
                assert_eq!(mask.get(x as u32, y as u32), v, "pixel ({x}, {y})");
            }
        }
        let counts = [1i64, 2, 5, 4];
        let compressed = Rle { size: [4, 3], counts: RleCounts::Compressed(compress(&counts)) };
        assert_eq!(decode_rle(&compressed).unwrap(), mask);
    }

    #[test]
    fn long_and_decreasing_runs_survive_compression() {
        let counts = [70_000i64, 3, 12_345, 900, 2, 1_000_000, 31, 16];
        assert_eq!(decompress_counts(&compress(&counts)).unwrap(), counts.map(|c| c as u64).to_vec());
        assert_eq!(decompress_counts("0").unwrap(), vec![0]);
    }

    #[test]
    fn bad_rle_is_an_error_not_a_panic() {
        assert!(decode_rle(&Rle { size: [2, 2], counts: RleCounts::List(vec![1, 2]) }).unwrap_err().contains("sum"));
        assert!(decompress_counts("0`").is_err(), "ends inside a count");
        assert!(decompress_counts("0 ").is_err(), "space is no count character");
    }

    #[test]
    fn detections_file_is_read_sorted_and_size_checked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("det.json");
        let text = r#"[
            {"scene_id": 2, "image_id": 3, "category_id": 5, "score": 0.4, "bbox": [0,0,1,1], "time": 0.1,
             "segmentation": {"size": [2, 2], "counts": [0, 1, 3]}},
            {"scene_id": 2, "image_id": 3, "category_id": 5, "score": 0.9, "bbox": [0,0,1,1], "time": 0.1,
             "segmentation": {"size": [2, 2], "counts": [3, 1]}}
        ]"#;
        std::fs::write(&path, text).unwrap();
        let detections = Detections::read(&path).unwrap();
        let masks = detections.masks(2, 3, 5, 2, 2).unwrap();
        assert_eq!(masks.len(), 2);
        assert_eq!(masks[0].score, 0.9);
        assert!(masks[0].mask.get(1, 1) && masks[0].mask.count() == 1);
        assert!(masks[1].mask.get(0, 0) && masks[1].mask.count() == 1);
        assert!(detections.masks(2, 3, 6, 2, 2).unwrap().is_empty());
        let err = detections.masks(2, 3, 5, 4, 2).unwrap_err().to_string();
        assert!(err.contains("det.json") && err.contains("RLE size"), "{err}");
        std::fs::write(&path, "{}").unwrap();
        assert!(Detections::read(&path).unwrap_err().to_string().contains("det.json"));
    }
}
