//! `gs2pose run --images` and `--shard` on the two shipped LM-O frames: the
//! shards of a split together give the whole run's rows, each image in one
//! shard; a list picks its images; bad values are refused with the reason.
//! `--stages none` from GT + 10°/10 mm: the rows are exact, so a shard's
//! rows can be compared with the whole run's byte for byte (but the time).

use std::path::{Path, PathBuf};

mod common;

use common::{fresh_dir, gs2pose, gs2pose_output, path_arg as s};

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

/// Runs `gs2pose run` on the shipped frames with `extra` and returns the
/// CSV's rows without their time column.
fn rows(dir: &Path, name: &str, extra: &[&str]) -> Vec<String> {
    let (data, models) = (assets().join("lmo"), assets().join("models/lmo"));
    let out = dir.join(format!("{name}.csv"));
    let mut args = vec!["run", "--dataset", s(&data), "--models", s(&models), "--init", "gt-noise:10,10,0", "--stages", "none", "--out", s(&out)];
    args.extend_from_slice(extra);
    gs2pose(args);
    let text = std::fs::read_to_string(&out).unwrap();
    text.lines().skip(1).map(|line| line.rsplit_once(',').unwrap().0.to_owned()).collect()
}

fn images(rows: &[String]) -> Vec<String> {
    let mut images: Vec<String> = rows.iter().map(|r| r.split(',').take(2).collect::<Vec<_>>().join(":")).collect();
    images.dedup();
    images
}

#[test]
fn shards_together_give_the_whole_run_and_a_list_its_images() {
    let dir = fresh_dir("run_images");
    let whole = rows(&dir, "whole", &[]);
    assert_eq!(whole.len(), 16, "the 16 shipped targets");
    assert_eq!(images(&whole), ["2:402", "2:773"]);

    let first = rows(&dir, "shard0", &["--shard", "0/2"]);
    let second = rows(&dir, "shard1", &["--shard", "1/2"]);
    assert_eq!(images(&first), ["2:402"]);
    assert_eq!(images(&second), ["2:773"]);
    assert_eq!([first, second].concat(), whole, "the shards' rows are the whole run's");
    // A third shard of three is empty: refused rather than a CSV of nothing.
    let out = dir.join("shard2.csv");
    let (data, models) = (assets().join("lmo"), assets().join("models/lmo"));
    let output = gs2pose_output(["run", "--dataset", s(&data), "--models", s(&models), "--out", s(&out), "--shard", "2/3"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("no target left to run"), "{stderr}");

    let listed = dir.join("images.txt");
    std::fs::write(&listed, "2:773\n").unwrap();
    let from_file = rows(&dir, "from_file", &["--images", &format!("@{}", s(&listed))]);
    assert_eq!(from_file, whole[8..], "@FILE: image 773's 8 rows");
    let both = rows(&dir, "both", &["--images", "2:773,2:402"]);
    assert_eq!(both, whole);
}

#[test]
fn bad_image_lists_and_shards_are_refused_with_the_reason() {
    let dir = fresh_dir("run_images_bad");
    let (data, models) = (assets().join("lmo"), assets().join("models/lmo"));
    let out = dir.join("out.csv");
    let missing = dir.join("no_such_list.txt");
    let missing_arg = format!("@{}", s(&missing));
    let cases: [(&str, &str, String); 5] = [
        ("--images", "2:402,2:999", "image 2:999 has no target".into()),
        ("--images", "2:4o2", "`2:4o2` is not SCENE:IM".into()),
        ("--images", &missing_arg, format!("{}: No such file", s(&missing))),
        ("--shard", "2/2", "I must be below N".into()),
        ("--shard", "1", "`1` is not I/N".into()),
    ];
    for (flag, value, expected) in cases {
        let output = gs2pose_output(["run", "--dataset", s(&data), "--models", s(&models), "--out", s(&out), flag, value]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success() && stderr.contains(&expected), "{flag} {value}: expected `{expected}` in:\n{stderr}");
    }
    assert!(!out.exists(), "no run started");
}
