//! Where gs2pose's metrics and bop_toolkit's could part: a pose at a
//! threshold, on a real LM-O ground truth whose rotation is not orthonormal.

mod common;

use eval::{evaluate, EvalOptions, GtPose, Metric, ModelPoints};
use lie::{Se3, So3};
use nalgebra::{Matrix3, Vector3};

/// LM-O image 365, object 12 (the holepuncher): an estimate whose MSPD
/// bop_toolkit computes as 9.99766 px (a hit at 10 px). Against the
/// ground truth projected onto SO(3) it is 10.00601 px, a miss.
const R: [f64; 9] = [
    -0.09152978658676147, 0.90647292137146, -0.41222459077835083, 0.4528895616531372, -0.3307790458202362,
    -0.827934980392456, -0.8868558406829834, -0.262472927570343, -0.3802560269832611,
];
const T_MM: [f64; 3] = [-112.60714721679688, 26.23556137084961, 576.1995239257812];
const BOP_TOOLKIT_MSPD_PX: f64 = 9.99766;

#[test]
fn mspd_at_the_threshold_equals_bop_toolkit_on_the_annotated_rotation() {
    let Some(lmo) = common::lmo() else { return };
    let scene = lmo.split.scene(2).unwrap();
    let frame = scene.frame(365).unwrap();
    let gt = frame.gt.iter().find(|g| g.obj_id == 12).unwrap();
    let deviation = (gt.cam_r_m2c_as_written.transpose() * gt.cam_r_m2c_as_written - Matrix3::identity()).abs().max();
    assert!(deviation > 1e-4, "this annotation is off orthonormal ({deviation:e}): the case at hand");
    let estimate = Se3::new(So3::from_matrix(&Matrix3::from_row_slice(&R)).unwrap(), Vector3::from(T_MM) * 1e-3);
    let mesh = lmo.dataset.eval_model(12).unwrap();
    let points = ModelPoints::new(12, &mesh.vertices_m).unwrap();
    let identity = [Se3::identity()];

    let mspd = points.mspd(&estimate, &GtPose::of(gt), &frame.intrinsics, &identity);
    assert!((mspd - BOP_TOOLKIT_MSPD_PX).abs() < 1e-4, "MSPD {mspd} px, bop_toolkit {BOP_TOOLKIT_MSPD_PX}");
    // What scoring against the orthonormalised rotation gave: a miss.
    let projected = points.mspd(&estimate, &gt.cam_from_obj.into(), &frame.intrinsics, &identity);
    assert!(projected > 10.0, "{projected}");

    // Through `evaluate`: the estimate is a hit at 10 px.
    let target = lmo.targets.iter().find(|t| (t.scene_id, t.im_id, t.obj_id) == (2, 365, 12)).unwrap().clone();
    let row = bop::ResultRow { scene_id: 2, im_id: 365, obj_id: 12, score: 1.0, cam_from_obj: estimate, time_s: None };
    let report = evaluate(&lmo.dataset, &lmo.split, &[row], &[target], &EvalOptions::bop19(&[Metric::Mspd])).unwrap();
    assert_eq!(report.overall.n, 1);
    assert_eq!(report.overall.mspd, Some(1.0), "{report}");
}
