//! INRIA PLY reading and writing, against real 3DGS files and hand-made bad ones.

use std::path::{Path, PathBuf};

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};
use splat::model::sh_coeffs_for_degree;
use splat::{GaussianModel, PlyProblem, SplatError};

/// assets/ ships the donut unchanged, so its tests run without the data folder.
const DONUT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../assets/models/donut_sh0.ply"
);

/// The SH-3 plane of the test data folder; `None` (the test skips) where it
/// is missing.
#[track_caller]
fn plane() -> Option<PathBuf> {
    testdata::require("3dgs/plane_sh3.ply")
}

/// The vertex rows of a PLY file as name → value maps, read without our loader.
fn raw_vertices(bytes: &[u8]) -> Vec<DefaultElement> {
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut &bytes[..])
        .expect("raw PLY parse");
    ply.payload["vertex"].clone()
}

fn raw_float(row: &DefaultElement, name: &str) -> f32 {
    match row.get(name) {
        Some(Property::Float(v)) => *v,
        other => panic!("property {name}: {other:?}"),
    }
}

/// Every value as its bit pattern, so that comparisons are bit-exact.
fn bits(model: &GaussianModel) -> Vec<u32> {
    let mut out = Vec::new();
    out.extend(model.means.iter().flatten().map(|v| v.to_bits()));
    out.extend(model.log_scales.iter().flatten().map(|v| v.to_bits()));
    out.extend(model.rotations.iter().flatten().map(|v| v.to_bits()));
    out.extend(model.opacity_logits.iter().map(|v| v.to_bits()));
    out.extend(model.sh.iter().flatten().map(|v| v.to_bits()));
    out
}

fn header_of(bytes: &[u8]) -> &[u8] {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("end_header")
        + 11;
    &bytes[..end]
}

/// The header the INRIA code (`GaussianModel.save_ply`) writes.
fn inria_header(n: usize, degree: u32) -> String {
    let rest = 3 * (sh_coeffs_for_degree(degree) - 1);
    let mut h = format!("ply\nformat binary_little_endian 1.0\nelement vertex {n}\n");
    let names = [
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ]
    .map(String::from)
    .into_iter()
    .chain((0..rest).map(|j| format!("f_rest_{j}")))
    .chain(
        [
            "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3",
        ]
        .map(String::from),
    );
    for name in names {
        h += &format!("property float {name}\n");
    }
    h + "end_header\n"
}

/// A degree-`degree` model whose every value is distinct.
fn numbered_model(n: usize, degree: u32) -> GaussianModel {
    let k = sh_coeffs_for_degree(degree);
    let f = |i: usize, what: usize| (i * 100 + what) as f32;
    GaussianModel::new(
        (0..n).map(|i| [f(i, 0), f(i, 1), f(i, 2)]).collect(),
        (0..n).map(|i| [-f(i, 3), -f(i, 4), -f(i, 5)]).collect(),
        (0..n)
            .map(|i| [f(i, 6), f(i, 7), f(i, 8), f(i, 9)])
            .collect(),
        (0..n).map(|i| f(i, 10)).collect(),
        degree,
        (0..n * k)
            .map(|e| [e as f32 + 0.25, e as f32 + 0.5, e as f32 + 0.75])
            .collect(),
    )
    .expect("valid model")
}

fn write_temp(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).expect("write temp file");
    path
}

fn load_error(path: &Path) -> (PlyProblem, String) {
    match GaussianModel::load_ply(path) {
        Ok(_) => panic!("{} loaded, expected an error", path.display()),
        Err(e) => {
            let message = e.to_string();
            assert!(
                message.contains(&path.display().to_string()),
                "message does not name the file: {message}"
            );
            match e {
                SplatError::Ply { problem, .. } => (problem, message),
                other => panic!("expected a PLY problem, got {other:?}"),
            }
        }
    }
}

#[test]
fn donut_loads_with_the_file_values_and_round_trips_bit_exact() {
    let model = GaussianModel::load_ply(DONUT).unwrap();
    assert_eq!(model.len(), 45_624);
    assert_eq!(model.sh_degree, 0);
    assert_eq!(model.sh.len(), model.len());

    let raw = raw_vertices(&std::fs::read(DONUT).unwrap());
    for (i, row) in raw.iter().enumerate() {
        assert_eq!(model.means[i], ["x", "y", "z"].map(|p| raw_float(row, p)));
        assert_eq!(
            model.sh[i],
            ["f_dc_0", "f_dc_1", "f_dc_2"].map(|p| raw_float(row, p))
        );
        assert_eq!(
            model.opacity_logits[i].to_bits(),
            raw_float(row, "opacity").to_bits()
        );
        assert_eq!(
            model.log_scales[i],
            ["scale_0", "scale_1", "scale_2"].map(|p| raw_float(row, p))
        );
        assert_eq!(
            model.rotations[i],
            ["rot_0", "rot_1", "rot_2", "rot_3"].map(|p| raw_float(row, p))
        );
    }

    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("donut.ply");
    model.save_ply(&saved).unwrap();
    let again = GaussianModel::load_ply(&saved).unwrap();
    assert_eq!(again.sh_degree, 0);
    assert_eq!(bits(&again), bits(&model));
    // The source has no normals; ours are written as 0, as INRIA does.
    assert_eq!(
        header_of(&std::fs::read(&saved).unwrap()),
        inria_header(model.len(), 0).as_bytes()
    );
}

#[test]
fn plane_sh3_round_trips_to_the_identical_file() {
    let Some(plane) = plane() else { return };
    let original = std::fs::read(&plane).unwrap();
    let model = GaussianModel::load_ply(&plane).unwrap();
    assert_eq!(model.len(), 13_982);
    assert_eq!(model.sh_degree, 3);
    assert_eq!(model.sh.len(), model.len() * 16);

    let raw = raw_vertices(&original);
    for (i, row) in raw.iter().enumerate() {
        assert_eq!(
            model.sh[i * 16],
            ["f_dc_0", "f_dc_1", "f_dc_2"].map(|p| raw_float(row, p))
        );
        for k in 1..16 {
            let expected = [0, 1, 2].map(|c| raw_float(row, &format!("f_rest_{}", c * 15 + k - 1)));
            assert_eq!(
                model.sh[i * 16 + k],
                expected,
                "Gaussian {i}, coefficient {k}"
            );
        }
    }

    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("plane.ply");
    model.save_ply(&saved).unwrap();
    // The file was written by the INRIA code with zero normals, so ours is
    // the same file byte for byte.
    let written = std::fs::read(&saved).unwrap();
    assert_eq!(header_of(&written), header_of(&original));
    assert!(
        written == original,
        "written file differs from the INRIA original"
    );
    assert_eq!(
        bits(&GaussianModel::load_ply(&saved).unwrap()),
        bits(&model)
    );
}

#[test]
fn degree_3_header_is_the_inria_header() {
    let mut bytes = Vec::new();
    numbered_model(5, 3)
        .write_ply(&mut bytes, Path::new("memory.ply"))
        .unwrap();
    let expected = inria_header(5, 3);
    assert_eq!(std::str::from_utf8(header_of(&bytes)).unwrap(), expected);
    assert_eq!(bytes.len(), expected.len() + 5 * 62 * 4);
}

#[test]
fn f_rest_is_written_channel_major() {
    for degree in 0..=3 {
        let model = numbered_model(4, degree);
        let k = sh_coeffs_for_degree(degree);
        let mut bytes = Vec::new();
        model
            .write_ply(&mut bytes, Path::new("memory.ply"))
            .unwrap();

        let raw = raw_vertices(&bytes);
        assert_eq!(raw.len(), 4);
        for (i, row) in raw.iter().enumerate() {
            let rest_count = row
                .keys()
                .filter(|name| name.starts_with("f_rest_"))
                .count();
            assert_eq!(rest_count, 3 * (k - 1));
            for c in 0..3 {
                assert_eq!(raw_float(row, &format!("f_dc_{c}")), model.sh[i * k][c]);
                for coeff in 1..k {
                    let j = c * (k - 1) + (coeff - 1);
                    assert_eq!(
                        raw_float(row, &format!("f_rest_{j}")),
                        model.sh[i * k + coeff][c],
                        "degree {degree}, f_rest_{j}"
                    );
                }
            }
            for n in ["nx", "ny", "nz"] {
                assert_eq!(raw_float(row, n), 0.0);
            }
            assert_eq!(raw_float(row, "opacity"), model.opacity_logits[i]);
            assert_eq!(
                raw_float(row, "rot_0"),
                model.rotations[i][0],
                "w comes first"
            );
            assert_eq!(raw_float(row, "scale_2"), model.log_scales[i][2]);
        }
        let again = GaussianModel::read_ply(&bytes[..], Path::new("memory.ply")).unwrap();
        assert_eq!(again, model);
    }
}

#[test]
fn ascii_file_is_read_by_name_in_any_order_ignoring_extras() {
    // Mip-Splatting's `filter_3D` and a colour are extra; the properties are
    // shuffled; there are no normals; the quaternion is not unit and must
    // stay as it is.
    let text = "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 2\n\
        property float rot_3\nproperty float opacity\nproperty float filter_3D\nproperty float z\n\
        property float y\nproperty float x\nproperty float f_dc_2\nproperty float f_dc_1\n\
        property float f_dc_0\nproperty uchar red\nproperty float scale_0\nproperty float scale_1\n\
        property float scale_2\nproperty float rot_0\nproperty float rot_1\nproperty float rot_2\n\
        end_header\n\
        4 -2.5 0.01 3 2 1 0.3 0.2 0.1 255 -1 -2 -3 1 2 3\n\
        0.5 1.5 0.02 -3 -2 -1 -0.3 -0.2 -0.1 0 -4 -5 -6 2 0 0\n";
    let model = GaussianModel::read_ply(text.as_bytes(), Path::new("hand.ply")).unwrap();
    assert_eq!(model.sh_degree, 0);
    assert_eq!(model.means, vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]);
    assert_eq!(model.sh, vec![[0.1, 0.2, 0.3], [-0.1, -0.2, -0.3]]);
    assert_eq!(model.opacity_logits, vec![-2.5, 1.5]);
    assert_eq!(
        model.log_scales,
        vec![[-1.0, -2.0, -3.0], [-4.0, -5.0, -6.0]]
    );
    assert_eq!(
        model.rotations,
        vec![[1.0, 2.0, 3.0, 4.0], [2.0, 0.0, 0.0, 0.5]]
    );
}

/// A small valid ASCII file of degree 0 whose header lines can be edited.
fn ascii_ply(properties: &[&str], rows: &[&str]) -> String {
    let mut s = format!("ply\nformat ascii 1.0\nelement vertex {}\n", rows.len());
    for p in properties {
        s += &format!("property {p}\n");
    }
    s += "end_header\n";
    for r in rows {
        s += r;
        s += "\n";
    }
    s
}

const SH0_PROPERTIES: [&str; 14] = [
    "float x",
    "float y",
    "float z",
    "float f_dc_0",
    "float f_dc_1",
    "float f_dc_2",
    "float opacity",
    "float scale_0",
    "float scale_1",
    "float scale_2",
    "float rot_0",
    "float rot_1",
    "float rot_2",
    "float rot_3",
];
const SH0_ROW: &str = "1 2 3 0.1 0.2 0.3 0 -1 -1 -1 1 0 0 0";

#[test]
fn the_ascii_helper_file_is_valid() {
    let text = ascii_ply(&SH0_PROPERTIES, &[SH0_ROW, SH0_ROW]);
    assert_eq!(
        GaussianModel::read_ply(text.as_bytes(), Path::new("ok.ply"))
            .unwrap()
            .len(),
        2
    );
}

#[test]
fn missing_property_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let properties: Vec<&str> = SH0_PROPERTIES
        .iter()
        .copied()
        .filter(|p| *p != "float opacity")
        .collect();
    let path = write_temp(
        &dir,
        "no_opacity.ply",
        ascii_ply(&properties, &["1 2 3 0.1 0.2 0.3 -1 -1 -1 1 0 0 0"]).as_bytes(),
    );
    let (problem, message) = load_error(&path);
    assert!(
        matches!(&problem, PlyProblem::MissingProperty(p) if p == "opacity"),
        "{message}"
    );
    assert!(message.contains("`opacity`"), "{message}");
}

#[test]
fn non_float_property_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let mut properties = SH0_PROPERTIES;
    properties[7] = "uchar scale_0";
    let path = write_temp(
        &dir,
        "uchar_scale.ply",
        ascii_ply(&properties, &["1 2 3 0.1 0.2 0.3 0 1 -1 -1 1 0 0 0"]).as_bytes(),
    );
    let (problem, message) = load_error(&path);
    assert!(
        matches!(&problem, PlyProblem::NotFloat { property, .. } if property == "scale_0"),
        "{message}"
    );
    assert!(message.contains("uchar"), "{message}");
}

#[test]
fn unknown_f_rest_count_is_an_error_naming_the_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut properties = SH0_PROPERTIES.to_vec();
    let rest: Vec<String> = (0..5).map(|j| format!("float f_rest_{j}")).collect();
    properties.extend(rest.iter().map(String::as_str));
    let path = write_temp(
        &dir,
        "five_rest.ply",
        ascii_ply(&properties, &[&format!("{SH0_ROW} 0 0 0 0 0")]).as_bytes(),
    );
    let (problem, message) = load_error(&path);
    assert!(
        matches!(problem, PlyProblem::UnknownShCount(5)),
        "{message}"
    );
    assert!(message.contains('5'), "{message}");
}

#[test]
fn missing_f_rest_index_is_named() {
    // Nine f_rest properties (degree 1) but f_rest_8 is replaced by f_rest_9.
    let dir = tempfile::tempdir().unwrap();
    let mut properties = SH0_PROPERTIES.to_vec();
    let rest: Vec<String> = (0..8)
        .chain([9])
        .map(|j| format!("float f_rest_{j}"))
        .collect();
    properties.extend(rest.iter().map(String::as_str));
    let path = write_temp(
        &dir,
        "gap.ply",
        ascii_ply(&properties, &[&format!("{SH0_ROW} 0 0 0 0 0 0 0 0 0")]).as_bytes(),
    );
    let (problem, message) = load_error(&path);
    assert!(
        matches!(&problem, PlyProblem::MissingProperty(p) if p == "f_rest_8"),
        "{message}"
    );
}

#[test]
fn truncated_binary_file_is_reported() {
    let Some(plane) = plane() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(plane).unwrap();
    let path = write_temp(&dir, "truncated.ply", &bytes[..bytes.len() - 100]);
    let (problem, message) = load_error(&path);
    assert!(
        matches!(problem, PlyProblem::Truncated { declared: 13_982 }),
        "{message}"
    );
    assert!(message.contains("truncated"), "{message}");
}

#[test]
fn header_declaring_more_vertices_than_the_data_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(DONUT).unwrap();
    let header_len = header_of(&bytes).len();
    let header = std::str::from_utf8(&bytes[..header_len])
        .unwrap()
        .replace("element vertex 45624", "element vertex 45630");
    let mut edited = header.into_bytes();
    edited.extend_from_slice(&bytes[header_len..]);
    let path = write_temp(&dir, "count.ply", &edited);
    let (problem, message) = load_error(&path);
    assert!(
        matches!(
            problem,
            PlyProblem::TooFewVertices {
                declared: 45_630,
                found: 45_624
            }
        ),
        "{message}"
    );
}

#[test]
fn nan_value_is_reported_with_the_gaussian_index() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = Vec::new();
    numbered_model(10, 1)
        .write_ply(&mut bytes, Path::new("memory.ply"))
        .unwrap();
    // Degree 1: 3 + 3 + 3 + 9 floats before `opacity`, 26 floats a record.
    let offset = header_of(&bytes).len() + (7 * 26 + 18) * 4;
    bytes[offset..offset + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let path = write_temp(&dir, "nan.ply", &bytes);
    let (problem, message) = load_error(&path);
    match problem {
        PlyProblem::InvalidModel(inner) => {
            assert!(
                matches!(
                    *inner,
                    SplatError::NonFiniteGaussian {
                        field: "opacity_logits",
                        gaussian: 7
                    }
                ),
                "{message}"
            );
        }
        other => panic!("expected an invalid model, got {other:?}"),
    }
    assert!(message.contains("Gaussian 7"), "{message}");
}

#[test]
fn not_a_ply_and_missing_file_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_temp(&dir, "garbage.ply", b"this is not a ply file\n");
    let (problem, _) = load_error(&path);
    assert!(matches!(problem, PlyProblem::Parse(_)));

    let missing = dir.path().join("does_not_exist.ply");
    let err = GaussianModel::load_ply(&missing).unwrap_err();
    assert!(matches!(err, SplatError::Io { .. }));
    assert!(err.to_string().contains("does_not_exist.ply"));
}

#[test]
fn invalid_model_is_not_saved() {
    let dir = tempfile::tempdir().unwrap();
    let mut model = numbered_model(3, 0);
    model.rotations[1] = [0.0; 4];
    let path = dir.path().join("bad.ply");
    let err = model.save_ply(&path).unwrap_err();
    assert!(
        matches!(
            err,
            SplatError::ZeroVector {
                field: "rotations",
                index: 1
            }
        ),
        "{err}"
    );
    assert!(!path.exists());
}
