//! The results CSV against bop_toolkit's exact format.

use std::fs;

use approx::assert_relative_eq;
use bop::{read_results, write_results, BopError, ResultRow, ResultsWriter};
use lie::{Se3, So3};
use nalgebra::Vector3;
use tempfile::TempDir;

fn row(
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    angle: f64,
    t_m: [f64; 3],
    time_s: Option<f64>,
) -> ResultRow {
    // A rotation by `angle` about an axis in the x-z plane.
    let (s, c) = (angle / 2.0).sin_cos();
    let rotation = So3::from_quaternion(c, 0.3 * s, 0.0, s).unwrap();
    ResultRow {
        scene_id,
        im_id,
        obj_id,
        score: 0.1 + angle,
        cam_from_obj: Se3::new(rotation, Vector3::from(t_m)),
        time_s,
    }
}

fn assert_same(a: &ResultRow, b: &ResultRow) {
    assert_eq!(
        (a.scene_id, a.im_id, a.obj_id),
        (b.scene_id, b.im_id, b.obj_id)
    );
    assert_eq!(a.score, b.score);
    assert_eq!(a.time_s, b.time_s);
    assert_relative_eq!(
        a.cam_from_obj.rotation.matrix(),
        b.cam_from_obj.rotation.matrix(),
        epsilon = 2e-9
    );
    assert_relative_eq!(
        a.cam_from_obj.translation,
        b.cam_from_obj.translation,
        epsilon = 1e-9
    );
}

#[test]
fn write_then_read_round_trips() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("gs2pose_lmo-test.csv");
    let rows = [
        row(2, 8, 1, 0.7, [-0.024877, -0.015640, 1.097186], Some(0.4123)),
        row(2, 8, 5, 2.9, [0.123456789, -0.5, 0.987654321], Some(0.4123)),
        row(3, 1, 12, -1.3, [0.0, 0.0, 2.0], None),
    ];
    write_results(&path, &rows).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("scene_id,im_id,obj_id,score,R,t,time\n"));
    assert!(
        text.lines()
            .nth(1)
            .unwrap()
            .ends_with(",-24.877000 -15.640000 1097.186000,0.4123"),
        "{text}"
    );
    assert!(text.lines().nth(3).unwrap().ends_with(",-1"), "{text}");
    let back = read_results(&path).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        assert_same(a, b);
    }
}

#[test]
fn bop_toolkit_line_parses_to_the_pose_in_metres() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("toolkit.csv");
    // As save_bop_results writes it: str() of numpy floats, no final newline.
    let text = "scene_id,im_id,obj_id,score,R,t,time\n\
                2,8,1,0.8765,0.89556014 0.43540977 0.09319581 0.43772791 -0.82255369 -0.36341162 -0.08157829 0.36621224 -0.92709042,-24.87779034 -15.64017889 1097.18626032,1.25";
    fs::write(&path, text).unwrap();
    let rows = read_results(&path).unwrap();
    assert_eq!(rows.len(), 1);
    let r = rows[0];
    assert_eq!(
        (r.scene_id, r.im_id, r.obj_id, r.score, r.time_s),
        (2, 8, 1, 0.8765, Some(1.25))
    );
    assert_relative_eq!(
        r.cam_from_obj.translation,
        Vector3::new(-0.02487779034, -0.01564017889, 1.09718626032),
        epsilon = 1e-12
    );
    let m = r.cam_from_obj.rotation.matrix();
    assert_relative_eq!(m[(0, 1)], 0.43540977, epsilon = 1e-3);
    assert_relative_eq!(m[(2, 0)], -0.08157829, epsilon = 1e-3);

    // Appending to that file starts a new line, as it had no final newline.
    let mut writer = ResultsWriter::append(&path).unwrap();
    writer
        .write_image(&[row(2, 27, 5, 0.2, [0.0, 0.1, 0.9], Some(0.5))])
        .unwrap();
    drop(writer);
    let rows = read_results(&path).unwrap();
    assert_eq!(rows.iter().map(|r| r.im_id).collect::<Vec<_>>(), [8, 27]);

    // bop_toolkit also reads header-less files.
    fs::write(&path, text.lines().nth(1).unwrap()).unwrap();
    assert_eq!(read_results(&path).unwrap().len(), 1);
}

#[test]
fn appending_writer_keeps_every_finished_image() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("run.csv");
    let first = [
        row(2, 8, 1, 0.1, [0.0, 0.0, 1.0], Some(0.3)),
        row(2, 8, 5, 0.2, [0.1, 0.0, 1.0], Some(0.3)),
    ];
    let second = [row(2, 27, 1, 0.3, [0.0, 0.1, 1.0], Some(0.2))];
    let mut writer = ResultsWriter::append(&path).unwrap();
    writer.write_image(&first).unwrap();
    // Readable while the writer is still open.
    assert_eq!(read_results(&path).unwrap().len(), 2);
    drop(writer);
    // Resume: the header is not written twice.
    let mut writer = ResultsWriter::append(&path).unwrap();
    writer.write_image(&second).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    assert_eq!(text.matches("scene_id").count(), 1);
    let back = read_results(&path).unwrap();
    for (a, b) in first.iter().chain(&second).zip(&back) {
        assert_same(a, b);
    }
    // A second writer of the file is refused while one holds it, and the
    // file is left as it was.
    for second_writer in [ResultsWriter::append(&path), ResultsWriter::create(&path)] {
        match second_writer {
            Err(BopError::Locked { path: locked }) => assert_eq!(locked, path),
            other => panic!("a second writer of a held file: {other:?}"),
        }
    }
    assert_eq!(read_results(&path).unwrap().len(), 3);
    drop(writer);
    // `create` starts over.
    ResultsWriter::create(&path).unwrap();
    assert!(read_results(&path).unwrap().is_empty());
}

#[test]
fn the_lenient_reader_keeps_the_rows_it_can_and_names_the_others() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("other_method.csv");
    let good = "2,8,1,0.9,1 0 0 0 1 0 0 0 1,0 0 600,0.1";
    fs::write(&path, format!("scene_id,im_id,obj_id,score,R,t,time\n{good}\n2,9,5,0.8,nan 0 0 0 1 0 0 0 1,0 0 600,0.1\n2,9,6,0.7,1 0 0 0 1 0 0 0 1,0 0 inf,0.1\n")).unwrap();
    let (rows, bad) = bop::read_results_lenient(&path).unwrap();
    assert_eq!(rows.iter().map(|r| (r.im_id, r.obj_id)).collect::<Vec<_>>(), [(8, 1)]);
    assert_eq!(bad.iter().map(|b| (b.scene_id, b.im_id, b.obj_id)).collect::<Vec<_>>(), [(2, 9, 5), (2, 9, 6)]);
    let first = bad[0].error.to_string();
    assert!(first.contains("other_method.csv") && first.contains("line 3") && first.contains("non-finite"), "{first}");
    // The strict reader stops at the first of them.
    let strict = read_results(&path).unwrap_err().to_string();
    assert_eq!(strict, first);
    // Ids that do not parse name no target: the file is refused.
    fs::write(&path, format!("{good}\n2,x,1,0.9,1 0 0 0 1 0 0 0 1,0 0 600,0.1\n")).unwrap();
    let err = bop::read_results_lenient(&path).unwrap_err().to_string();
    assert!(err.contains("other_method.csv:2") && err.contains("im_id `x`"), "{err}");
}

#[test]
fn bad_lines_name_file_and_line() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("bad.csv");
    let good = "2,8,1,0.5,1 0 0 0 1 0 0 0 1,0 0 1000,0.1";
    for (line, expect) in [
        ("2,8,1,0.5,1 0 0 0 1 0 0 0 1,0 0 1000", "7"),
        ("2,8,1,0.5,1 0 0 0 1 0 0 0,0 0 1000,0.1", "R"),
        ("2,8,x,0.5,1 0 0 0 1 0 0 0 1,0 0 1000,0.1", "obj_id"),
        ("2,8,1,0.5,1 0 0 0 1 0 0 0 1,0 0,0.1", "t"),
    ] {
        fs::write(
            &path,
            format!("scene_id,im_id,obj_id,score,R,t,time\n{good}\n{line}\n"),
        )
        .unwrap();
        match read_results(&path).unwrap_err() {
            BopError::CsvLine {
                path: p,
                line: 3,
                reason,
            } => {
                assert_eq!(p, path);
                assert!(reason.contains(expect), "{reason}");
            }
            e => panic!("wrong error for {line}: {e}"),
        }
    }
    fs::write(&path, "2,8,1,0.5,1 0 0 0 3 0 0 0 1,0 0 1000,0.1\n").unwrap();
    assert!(matches!(
        read_results(&path),
        Err(BopError::Geometry { .. })
    ));
}
