"""evaluate: ground-truth poses written as a BOP results CSV score 1.0; the
same poses 20 cm off lose exactly the translation-dependent recalls."""

import numpy as np
import pytest

import gs2pose
from conftest import LMO

FAST_METRICS = ["ad", "rete", "mssd", "mspd"]
RECALLS = {"ad", "re5", "re5_te1cm", "mssd", "mspd", "ar_mssd", "ar_mspd"}
ROTATION_RECALLS = {"re5", "re5_te1cm"}
# R < 5 deg of the ground truth itself (crates/eval/tests/lmo.rs says why).
ROUGH_ANNOTATIONS_RE5 = 686 / 728


def write_results(path, lmo, offset_mm=(0.0, 0.0, 0.0)):
    """bop_toolkit's CSV: R row-major and t in mm, space-separated."""
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    wanted = {(t.scene_id, t.im_id, t.obj_id) for t in lmo.targets()}
    for frame in lmo:
        for gt in frame.gt:
            if (frame.scene_id, frame.im_id, gt.obj_id) in wanted:
                r = " ".join(repr(float(v)) for v in gt.cam_from_obj[:3, :3].ravel())
                t = " ".join(repr(float(v)) for v in gt.cam_from_obj[:3, 3] + np.asarray(offset_mm))
                lines.append(f"{frame.scene_id},{frame.im_id},{gt.obj_id},1.0,{r},{t},0.5")
    path.write_text("\n".join(lines) + "\n")


def test_ground_truth_scores_one(lmo, tmp_path):
    csv = tmp_path / "gt_lmo-test.csv"
    write_results(csv, lmo)
    # The default metrics include vsd, which LM-O here (no depth) skips.
    report = gs2pose.evaluate(LMO, csv)
    overall = report["overall"]
    assert set(overall) == RECALLS | {"n"}
    # Rotation errors are bop_toolkit's, against the annotated matrices
    # (up to 9.4e-3 off orthonormal): the projected annotation this CSV
    # holds is >= 5 deg from the written one for 42 of 728 targets.
    assert overall["re5"] == overall["re5_te1cm"] == ROUGH_ANNOTATIONS_RE5
    assert all(overall[k] == 1.0 for k in RECALLS - ROTATION_RECALLS)
    assert overall["n"] == sum(t.inst_count for t in lmo.targets())
    target_objects = {t.obj_id for t in lmo.targets()}
    assert set(report["objects"]) == target_objects
    for scores in report["objects"].values():
        assert set(scores) == RECALLS | {"n"} and all(scores[k] == 1.0 for k in RECALLS - ROTATION_RECALLS)
    assert sum(s["n"] for s in report["objects"].values()) == overall["n"]


def test_shifted_poses_fail_the_translation_metrics(lmo, tmp_path):
    csv = tmp_path / "shifted_lmo-test.csv"
    # 200 mm along the optical axis: far beyond 0.1·diameter (LM-O's largest
    # is 261 mm) even for ADD-S on the symmetric objects 10 and 11.
    write_results(csv, lmo, offset_mm=(0.0, 0.0, 200.0))
    overall = gs2pose.evaluate(str(LMO), str(csv), metrics=["ad", "rete"])["overall"]
    assert overall == {"n": 728, "ad": 0.0, "re5": ROUGH_ANNOTATIONS_RE5, "re5_te1cm": 0.0}


def test_unknown_metric_is_value_error(tmp_path):
    with pytest.raises(ValueError, match="unknown metric `add`"):
        gs2pose.evaluate(LMO, tmp_path / "x.csv", metrics=["add"])


def test_missing_csv_is_file_not_found(lmo, tmp_path):
    # The dataset is opened before the CSV is read: it must be there.
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        gs2pose.evaluate(LMO, tmp_path / "missing.csv", metrics=FAST_METRICS)
