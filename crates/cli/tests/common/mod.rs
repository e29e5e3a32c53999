//! What the binary's tests share (each test binary uses a part of it).
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The LM-O meshes of the test data folder; `None` (the test skips) where
/// they are missing.
#[track_caller]
pub fn lmo_models() -> Option<PathBuf> {
    testdata::require("lmo/models")
}

/// A fresh folder of this test run (the cli crate has no tempfile).
pub fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    dir
}

/// A models folder of `dir` with only these LM-O objects (small meshes read
/// fast); `None` as [`lmo_models`].
#[track_caller]
pub fn lmo_model_subset(dir: &Path, obj_ids: &[u32]) -> Option<PathBuf> {
    let models = dir.join("models_src");
    synth::copy_models(&lmo_models()?, obj_ids, &models).expect("copy the LM-O models");
    Some(models)
}

/// A path as a command-line argument (test paths are UTF-8).
pub fn path_arg(path: &Path) -> &str {
    path.to_str().expect("a UTF-8 test path")
}

/// Runs the binary (on lavapipe where there is no other adapter).
pub fn gs2pose_output<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gs2pose")).args(args).env("WGPU_BACKEND", "vulkan").output().expect("gs2pose runs")
}

/// Runs the binary, asserts it succeeded, and returns its stdout and stderr.
pub fn gs2pose<S: AsRef<OsStr> + std::fmt::Debug>(args: impl IntoIterator<Item = S> + Clone) -> String {
    let output = gs2pose_output(args.clone());
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let shown: Vec<S> = args.into_iter().collect();
    assert!(output.status.success(), "gs2pose {shown:?} failed:\n{stderr}");
    String::from_utf8_lossy(&output.stdout).into_owned() + &stderr
}

/// A two-frame synthetic split of the ape (`synth`, seed `seed`, 500–700 mm
/// away, no clutter) in `dir/synth`, and a models folder `dir/gs` with its
/// shipped 3DGS model; `None` as [`lmo_models`].
#[track_caller]
pub fn two_frame_ape(dir: &Path, seed: u64) -> Option<(PathBuf, PathBuf)> {
    let models = lmo_models()?;
    let data = dir.join("synth");
    let seed = seed.to_string();
    gs2pose(["synth", "--models", path_arg(&models), "--out", path_arg(&data), "--objects", "1", "--frames", "2", "--seed", &seed,
        "--clutter", "0", "--distance-mm", "500,700"]);
    let gs = dir.join("gs");
    std::fs::create_dir_all(&gs).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/lmo/obj_000001.ply");
    std::fs::copy(shipped, gs.join("obj_000001.ply")).unwrap();
    Some((data, gs))
}
