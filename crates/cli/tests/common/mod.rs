//! What the binary's tests share.

use std::path::{Path, PathBuf};

/// The LM-O meshes of `shared/data`.
pub fn lmo_models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lmo/models")
}

/// A fresh folder of this test run (the cli crate has no tempfile).
pub fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    dir
}
