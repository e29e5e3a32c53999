//! The one place that finds the real data the tests read (`lmo/`, `3dgs/`,
//! `ycbv_real/`): none of it ships with the repository, so a fresh clone
//! must still pass its tests, skipping those that need the data and saying
//! why, while CI (`GS2POSE_REQUIRE_DATA=1`) fails instead of skipping.
//!
//! The folder is `$GS2POSE_DATA` when set (a relative path is taken from
//! the repository root, since cargo runs each test binary in its own
//! crate's folder), else `<repository>/../shared/data` when it exists.

pub mod fuzz;
pub mod shared;

use std::io::Write;
use std::path::{Path, PathBuf};

/// The variable naming the data folder.
pub const DATA_VAR: &str = "GS2POSE_DATA";
/// Set to `1` to turn a skip into a failure.
pub const REQUIRE_VAR: &str = "GS2POSE_REQUIRE_DATA";

/// The repository root: this crate sits at `crates/testdata`.
pub fn repo_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().and_then(Path::parent).expect("crates/testdata has a repository above it").to_path_buf()
}

/// The data folder where the tests take it from, whether or not it exists
/// when it comes from `$GS2POSE_DATA` (so that a skip names that path);
/// `None` when the variable is unset and the default folder is missing.
pub fn data_dir() -> Option<PathBuf> {
    match std::env::var_os(DATA_VAR) {
        Some(value) if !value.is_empty() => Some(repo_root().join(value)),
        _ => {
            let root = repo_root();
            let default = root.parent().map(|p| p.join("shared/data"))?;
            default.is_dir().then_some(default)
        }
    }
}

/// Whether missing data must fail the test rather than skip it.
pub fn data_required() -> bool {
    std::env::var(REQUIRE_VAR).is_ok_and(|v| v.trim() == "1")
}

/// The path of `sub` (a folder or file, such as `"lmo"` or
/// `"3dgs/donut_sh0.ply"`) inside the data folder when it is there.
/// When it is not, panics if [`data_required`], else prints why the calling
/// test is skipped and returns `None`, for the test to return early:
/// `let Some(lmo) = testdata::require("lmo") else { return };`
#[track_caller]
pub fn require(sub: &str) -> Option<PathBuf> {
    let dir = data_dir();
    if let Some(path) = dir.as_ref().map(|d| d.join(sub)).filter(|p| p.exists()) {
        return Some(path);
    }
    let wanted = match &dir {
        Some(d) => d.join(sub).display().to_string(),
        None => format!("{sub} ({DATA_VAR} is unset and {} does not exist)", default_dir_display()),
    };
    let test = caller_name();
    if data_required() {
        panic!(
            "{REQUIRE_VAR}=1 and {test} needs {wanted}, which is missing; \
             set {DATA_VAR} to the folder holding lmo/, 3dgs/, ycbv_real/ (see scripts/get_data.sh)"
        );
    }
    // Straight to the process's stderr: libtest captures `eprintln!` and
    // shows it only for a failing test, and a skip must be seen.
    let _ = writeln!(
        std::io::stderr().lock(),
        "skipped: {test} needs {wanted}; \
         set {DATA_VAR} to the folder holding lmo/, 3dgs/, ycbv_real/ (see scripts/get_data.sh)"
    );
    None
}

fn default_dir_display() -> String {
    repo_root().parent().map(|p| p.join("shared/data").display().to_string()).unwrap_or_else(|| "../shared/data".into())
}

/// libtest names each test's thread after the test; a test run on the main
/// thread (one test thread) or a bench gets its call site instead.
#[track_caller]
fn caller_name() -> String {
    match std::thread::current().name() {
        Some(name) if name != "main" => name.to_string(),
        _ => {
            let at = std::panic::Location::caller();
            format!("{}:{}", at.file(), at.line())
        }
    }
}
