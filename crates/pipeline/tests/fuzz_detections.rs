//! The BOP detection JSON with RLE masks, fuzzed: mutations of a small file
//! (a list-counts and a COCO compressed-counts mask) give an error naming
//! the file, never a panic, when read and when the masks are decoded
//! (`testdata::fuzz` has the mutations and the longer run).

use pipeline::Detections;
use proptest::prelude::*;
use testdata::fuzz::{config, edits, mutate};

/// 4×3 masks of scene 2, image 7: object 1 by run lengths (column-major,
/// starting with background), object 5 by COCO's compressed string of the
/// same counts [2, 3, 7].
const SEED: &str = r#"[
  {"scene_id": 2, "image_id": 7, "category_id": 1, "score": 0.9, "bbox": [0, 0, 4, 3], "time": 0.1,
   "segmentation": {"size": [3, 4], "counts": [2, 3, 7]}},
  {"scene_id": 2, "image_id": 7, "category_id": 5, "score": 0.4, "bbox": [0, 0, 4, 3], "time": 0.1,
   "segmentation": {"size": [3, 4], "counts": "237"}}
]"#;

proptest! {
    #![proptest_config(config())]

    #[test]
    fn detection_json(edits in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("detections.json");
        std::fs::write(&path, mutate(SEED.as_bytes(), &edits)).unwrap();
        let names = |message: String| -> Result<(), TestCaseError> {
            prop_assert!(message.contains(&*path.to_string_lossy()), "the error does not name the file: {message}");
            Ok(())
        };
        match Detections::read(&path) {
            Ok(detections) => {
                for obj_id in [1, 5] {
                    if let Err(e) = detections.masks(2, 7, obj_id, 4, 3) {
                        names(e.to_string())?;
                    }
                }
            }
            Err(e) => names(e.to_string())?,
        }
    }
}

#[test]
fn the_seed_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("detections.json");
    std::fs::write(&path, SEED).unwrap();
    let detections = Detections::read(&path).unwrap();
    for obj_id in [1, 5] {
        let masks = detections.masks(2, 7, obj_id, 4, 3).unwrap();
        assert_eq!(masks.len(), 1);
        assert_eq!(masks[0].mask.count(), 3, "object {obj_id}");
    }
}
