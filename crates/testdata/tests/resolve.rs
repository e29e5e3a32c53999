//! The resolver under each setting. One test: the environment is process
//! wide, so the cases must not run in parallel.

use std::path::Path;

#[test]
fn data_folder_skip_and_require() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("testdata_resolve");
    std::fs::create_dir_all(root.join("lmo")).unwrap();
    std::env::remove_var(testdata::REQUIRE_VAR);

    std::env::set_var(testdata::DATA_VAR, &root);
    assert_eq!(testdata::data_dir(), Some(root.clone()));
    assert_eq!(testdata::require("lmo"), Some(root.join("lmo")));
    assert_eq!(testdata::require("3dgs/plane_sh3.ply"), None, "a missing part skips");

    // Relative to the repository, not to the crate folder cargo runs tests in.
    std::env::set_var(testdata::DATA_VAR, "crates/testdata");
    assert_eq!(testdata::require("src/lib.rs"), Some(testdata::repo_root().join("crates/testdata/src/lib.rs")));

    std::env::set_var(testdata::DATA_VAR, &root);
    std::env::set_var(testdata::REQUIRE_VAR, "1");
    assert!(testdata::require("lmo").is_some());
    let panic = std::panic::catch_unwind(|| testdata::require("3dgs/plane_sh3.ply")).unwrap_err();
    let message = panic.downcast_ref::<String>().unwrap();
    let missing = root.join("3dgs/plane_sh3.ply");
    for part in ["GS2POSE_REQUIRE_DATA=1", "GS2POSE_DATA", "scripts/get_data.sh", &missing.display().to_string()] {
        assert!(message.contains(part), "{message}");
    }
    std::env::remove_var(testdata::REQUIRE_VAR);
    std::env::remove_var(testdata::DATA_VAR);
}
