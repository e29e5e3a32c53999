//! The INRIA 3DGS PLY reader, fuzzed: mutations of small binary and ASCII
//! files as 3DGS trainers write them give an error naming the file, never
//! a panic (`testdata::fuzz` has the mutations and the longer run).

use proptest::prelude::*;
use splat::GaussianModel;
use testdata::fuzz::{config, edits, mutate};

/// Three Gaussians of SH degree `degree`, as binary PLY bytes.
fn binary_seed(degree: u32) -> Vec<u8> {
    let k = splat::model::sh_coeffs_for_degree(degree);
    let model = GaussianModel::new(
        vec![[0.0, 0.0, 0.0], [0.01, -0.02, 0.03], [0.05, 0.0, -0.01]],
        vec![[-4.0, -4.5, -5.0]; 3],
        vec![[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5], [0.0, 1.0, 0.0, 0.0]],
        vec![0.0, 2.0, -1.0],
        degree,
        (0..3 * k).map(|i| [0.1 * i as f32, 0.2, -0.3]).collect(),
    )
    .unwrap();
    let mut bytes = Vec::new();
    model.write_ply(&mut bytes, std::path::Path::new("seed.ply")).unwrap();
    bytes
}

const ASCII_SEED: &str = "ply
format ascii 1.0
element vertex 2
property float x
property float y
property float z
property float f_dc_0
property float f_dc_1
property float f_dc_2
property float opacity
property float scale_0
property float scale_1
property float scale_2
property float rot_0
property float rot_1
property float rot_2
property float rot_3
end_header
0 0 0 0.5 0.5 0.5 1 -4 -4 -4 1 0 0 0
0.01 0.02 0.03 -0.5 0.1 0.2 -2 -5 -4 -3 0.5 0.5 0.5 0.5
";

proptest! {
    #![proptest_config(config())]

    #[test]
    fn inria_ply(seed in 0..3usize, edits in edits()) {
        let bytes = match seed {
            0 => binary_seed(0),
            1 => binary_seed(3),
            _ => ASCII_SEED.as_bytes().to_vec(),
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("point_cloud.ply");
        std::fs::write(&path, mutate(&bytes, &edits)).unwrap();
        if let Err(e) = GaussianModel::load_ply(&path) {
            let message = e.to_string();
            prop_assert!(message.contains(&*path.to_string_lossy()), "the error does not name the file: {message}");
        }
    }
}
