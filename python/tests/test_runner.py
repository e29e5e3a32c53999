"""gs2pose.DatasetRunner: `gs2pose run` in this process over chosen images
of the shipped LM-O frames, its options `gs2pose run`'s flags as keywords."""

import json

import pytest

import gs2pose
from conftest import REPO

LMO = REPO / "assets" / "lmo"
MODELS = REPO / "assets" / "models" / "lmo"


@pytest.fixture(scope="module")
def runner() -> gs2pose.DatasetRunner:
    # --stages none: the start itself, exact and fast.
    return gs2pose.DatasetRunner(LMO, MODELS, init="gt-noise:10,10,0", stages="none", objects=[1, 5, 6])


def test_a_runner_runs_the_images_it_is_given_and_resumes_like_gs2pose_run(runner, tmp_path):
    assert runner.images == [(2, 402), (2, 773)]
    out, log = tmp_path / "out.csv", tmp_path / "log.jsonl"
    summary = runner.run([(2, 773)], out, log)
    assert (summary["images"], summary["images_resumed"], summary["instances_ok"], summary["instances_failed"]) == (1, 0, 3, 0)
    rows = [line.split(",")[:3] for line in out.read_text().splitlines()[1:]]
    assert rows == [["2", "773", "1"], ["2", "773", "5"], ["2", "773", "6"]], "--objects 1,5,6 of image 773 only"
    assert [json.loads(line)["obj_id"] for line in log.read_text().splitlines()] == [1, 5, 6]
    again = runner.run([(2, 402), (2, 773)], out, log)
    assert (again["images"], again["images_resumed"], again["instances_ok"]) == (2, 1, 3), "773 is skipped, 402 run"


def test_bad_options_and_images_are_refused_with_gs2pose_runs_messages(runner, tmp_path):
    with pytest.raises(ValueError, match="invalid value 'x' for '--crop-side"):
        gs2pose.DatasetRunner(LMO, MODELS, crop_side="x")
    with pytest.raises(ValueError, match="--init must be coarse, gt-noise"):
        gs2pose.DatasetRunner(LMO, MODELS, init="truth")
    with pytest.raises(ValueError, match="`out` is given to run"):
        gs2pose.DatasetRunner(LMO, MODELS, out=tmp_path / "o.csv")
    with pytest.raises(ValueError, match="image 2:999 has no target"):
        runner.run([(2, 999)], tmp_path / "o.csv")
    assert not (tmp_path / "o.csv").exists()


def test_a_runner_with_a_pose_unet_writes_its_provenance_line(tmp_path, capsys):
    """What `gs2pose run --coarse posenet` prints before a run, once per runner."""
    import subprocess
    import sys

    path = tmp_path / "tiny_posenet.onnx"
    script = REPO / "crates" / "coarse" / "tests" / "make_tiny_posenet.py"
    subprocess.run([sys.executable, str(script), str(path), "32", json.dumps({"data": [{"source": "models"}]}), "train"], check=True, timeout=120)  # fmt: skip
    capsys.readouterr()
    gs2pose.DatasetRunner(LMO, MODELS, coarse="posenet", coarse_model=path, stages="none", objects=[1, 5])
    err = capsys.readouterr().err
    assert err == f"coarse model {path}: trained on crops of the object models only, no real frames\n", err


def test_keywords_become_gs2pose_runs_flags():
    """A switch is there or not; a boolean flag with a value is told true or false."""
    from gs2pose import _gs2pose

    flags = _gs2pose.run_flags(no_depth=True, filter_downscale=False, iters=4, objects=[1, 5], vis=None)
    assert flags == ["--no-depth", "--filter-downscale", "false", "--iters", "4", "--objects", "1,5"]
    assert _gs2pose.run_flags(no_depth=False, filter_downscale=True) == ["--filter-downscale", "true"]
