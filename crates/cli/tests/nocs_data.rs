//! `gs2pose nocs-data` on two LM-O objects: the CSV lists readable crops of
//! the asked size, and NOCS values sit exactly on the mask, inside [0, 1].

use std::path::Path;

mod common;

use common::{fresh_dir, gs2pose, lmo_models, path_arg};

fn run(out: &Path, seed: u64) {
    let seed = seed.to_string();
    gs2pose([
        "nocs-data", "--models", path_arg(&lmo_models()), "--out", path_arg(out), "--objects", "1,5", "--samples", "3", "--size", "32",
        "--crop-scale", "1.3", "--seed", seed.as_str(),
    ]);
}

#[test]
fn nocs_data_writes_masked_nocs_crops_listed_in_the_csv() {
    let dir = fresh_dir("nocs_data_crops");
    run(&dir, 7);
    let csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("rgb,mask,nocs,obj_id,visib_fract"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for obj_id in ["1", "5"] {
        assert_eq!(rows.iter().filter(|r| r[3] == obj_id).count(), 3, "object {obj_id} in\n{csv}");
    }
    for row in &rows {
        let visib: f64 = row[4].parse().unwrap();
        assert!((0.3..=1.0).contains(&visib), "visib_fract {visib} below the default 0.3");
        let rgb = image::open(dir.join(row[0])).unwrap().to_rgb8();
        let mask = image::open(dir.join(row[1])).unwrap().to_luma8();
        let nocs = image::open(dir.join(row[2])).unwrap().to_rgb8();
        assert_eq!((rgb.dimensions(), mask.dimensions(), nocs.dimensions()), ((32, 32), (32, 32), (32, 32)));
        let inside = mask.pixels().filter(|p| p.0[0] > 0).count();
        assert!(inside > 32, "{}: the visible object covers only {inside} pixels", row[1]);
        let mut spread = [(u8::MAX, u8::MIN); 3];
        for (m, n) in mask.pixels().zip(nocs.pixels()) {
            if m.0[0] == 0 {
                assert_eq!(n.0, [0, 0, 0], "{}: NOCS off the mask", row[2]);
            } else {
                for ((lo, hi), value) in spread.iter_mut().zip(n.0) {
                    (*lo, *hi) = ((*lo).min(value), (*hi).max(value));
                }
            }
        }
        // A 3D surface seen over dozens of pixels spans a range of each
        // normalised coordinate (8-bit PNGs hold [0, 1] by construction).
        assert!(spread.iter().all(|(lo, hi)| hi - lo > 10), "{}: NOCS barely varies: {spread:?}", row[2]);
    }
}

#[test]
fn the_same_seed_gives_the_same_crops() {
    let (a, b) = (fresh_dir("nocs_data_seed_a"), fresh_dir("nocs_data_seed_b"));
    run(&a, 3);
    run(&b, 3);
    let csv = std::fs::read_to_string(a.join("samples.csv")).unwrap();
    assert_eq!(csv, std::fs::read_to_string(b.join("samples.csv")).unwrap());
    for line in csv.lines().skip(1) {
        for file in line.split(',').take(3) {
            assert_eq!(std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap(), "{file} differs");
        }
    }
}
