"""gs2pose.distributed on a local Ray cluster (2 CPUs) over the shipped LM-O
frames, with fast options (GT + 10°/10 mm, 2 refiner iterations at 32²
crops): 2 workers write the rows and log of a single `gs2pose run`, a rerun
resumes, and a run in which a worker is killed in the middle of an image
still has every target exactly once, finished images not run again."""

import json
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO

ray = pytest.importorskip("ray", reason="gs2pose.distributed needs Ray (pip install 'gs2pose[ray]'); scripts/test.sh installs it")

import gs2pose  # noqa: E402
from gs2pose import distributed  # noqa: E402  (after the skip: it is for Ray users)

LMO = REPO / "assets" / "lmo"
MODELS = REPO / "assets" / "models" / "lmo"
FAST = dict(init="gt-noise:10,10,0", iters=2, crop_side=32)
FAST_FLAGS = ["--init", "gt-noise:10,10,0", "--iters", "2", "--crop-side", "32"]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def csv_rows(path: Path) -> list:
    """(scene, im, obj), score, R (9), t (3) of each row, in file order."""
    rows = []
    for line in path.read_text().splitlines()[1:]:
        scene, im, obj, score, r, t, _time = line.split(",")
        rows.append(((int(scene), int(im), int(obj)), float(score), np.array(r.split(), float), np.array(t.split(), float)))
    return rows


def log_records(path: Path) -> list:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_two_workers_write_the_rows_and_log_of_a_single_run_and_a_rerun_resumes(local_ray, cli, tmp_path):
    single = subprocess.run(
        [cli, "run", "--dataset", LMO, "--models", MODELS, *FAST_FLAGS, "--out", tmp_path / "single.csv", "--log", tmp_path / "single.jsonl"],
        env={**os.environ, "WGPU_BACKEND": os.environ.get("WGPU_BACKEND", "vulkan")},
        capture_output=True,
        text=True,
    )
    assert single.returncode == 0, single.stderr
    out, log = tmp_path / "ray" / "out.csv", tmp_path / "ray" / "log.jsonl"
    summary = distributed.run(LMO, MODELS, out, log=log, workers=2, **FAST)
    assert (summary["images"], summary["images_resumed"], summary["instances_ok"], summary["instances_failed"]) == (2, 0, 16, 0)
    assert len({run["pid"] for run in summary["runs"]}) == 2, f"each worker took one of the two images: {summary['runs']}"
    assert not out.with_name("out.csv.parts").exists(), "the parts are merged and removed"

    expected, got = csv_rows(tmp_path / "single.csv"), csv_rows(out)
    assert [row[0] for row in got] == [row[0] for row in expected], "the same targets in the same order"
    assert len(got) == 16
    for (key, score, r, t), (_, score_1, r_1, t_1) in zip(got, expected):
        # Float noise only (the wheel and the binary are compiled apart): a
        # wrong pose is degrees (0.017 in R per degree) and millimetres off.
        assert abs(score - score_1) < 1e-3 and np.abs(r - r_1).max() < 1e-3 and np.abs(t - t_1).max() < 0.1, key
    records, records_1 = log_records(log), log_records(tmp_path / "single.jsonl")
    identity = lambda r: (r["scene_id"], r["im_id"], r["obj_id"], r["instance"], r["status"], [s["stage"] for s in r["stages"]])  # noqa: E731
    assert [identity(r) for r in records] == [identity(r) for r in records_1]
    for r, r_1 in zip(records, records_1):
        assert np.abs(np.subtract(r["final"]["t_mm"], r_1["final"]["t_mm"])).max() < 0.1

    text = out.read_text()
    again = distributed.run(LMO, MODELS, out, log=log, workers=2, **FAST)
    assert (again["images_resumed"], again["runs"]) == (2, []), "the rerun resumes: nothing left to run"
    assert out.read_text() == text and len(log_records(log)) == 16


def four_frame_split(root: Path) -> Path:
    """The shipped split with scene 2 copied as scene 3: 4 images, 32 targets."""
    data = root / "lmo4"
    shutil.copytree(LMO, data)
    shutil.copytree(data / "test" / "000002", data / "test" / "000003")
    targets = json.loads((LMO / "test_targets_bop19.json").read_text())
    targets += [{**t, "scene_id": 3} for t in targets]
    (data / "test_targets_bop19.json").write_text(json.dumps(targets))
    return data


def complete_lines(path: Path) -> list:
    return [line for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")] if path.exists() else []


def kill_a_worker_midway(parts: Path, killed: dict, stop: threading.Event) -> None:
    """SIGKILLs the first worker seen inside an image after it finished one:
    its part lists a finished image and its log has lines of one it has not
    finished. Records its pid, what it had finished and the image it was in."""
    while not stop.is_set():
        for done in parts.glob("*.done"):
            finished = {tuple(map(int, line.split(":"))) for line in complete_lines(done)}
            started = {(r["scene_id"], r["im_id"]) for r in map(json.loads, complete_lines(done.with_suffix(".jsonl")))}
            inside = started - finished
            if finished and inside:
                pid = int(done.stem.split("-")[1])
                killed.update(pid=pid, finished=finished, inside=inside.pop())
                os.kill(pid, signal.SIGKILL)
                return
        time.sleep(0.02)


def test_a_worker_killed_midway_has_its_image_run_again_and_every_target_is_written_once(local_ray, tmp_path):
    data = four_frame_split(tmp_path)
    out, log = tmp_path / "out.csv", tmp_path / "log.jsonl"
    killed: dict = {}
    stop = threading.Event()
    watcher = threading.Thread(target=kill_a_worker_midway, args=(tmp_path / "out.csv.parts", killed, stop))
    watcher.start()
    try:
        summary = distributed.run(data, MODELS, out, log=log, workers=2, max_retries=2, **FAST)
    finally:
        stop.set()
        watcher.join()
    assert killed, "no worker was seen inside its second image"
    assert summary["retried"] == [killed["inside"]], "the image the worker died in was handed out again, and only it"
    finished_by = {}
    for run in summary["runs"]:
        finished_by.setdefault(run["image"], []).append(run["pid"])
    assert sorted(finished_by) == [(2, 402), (2, 773), (3, 402), (3, 773)]
    assert all(len(pids) == 1 for pids in finished_by.values()), f"each image finished once: {finished_by}"
    for image in killed["finished"]:
        assert finished_by[image] == [killed["pid"]], f"{image}, finished before the kill, was not run again"
    assert finished_by[killed["inside"]] != [killed["pid"]]

    targets = [(t["scene_id"], t["im_id"], t["obj_id"]) for t in json.loads((data / "test_targets_bop19.json").read_text())]
    rows = [row[0] for row in csv_rows(out)]
    assert sorted(rows) == sorted(targets) and len(rows) == 32, "every target exactly once in the CSV"
    records = log_records(log)
    assert sorted((r["scene_id"], r["im_id"], r["obj_id"]) for r in records) == sorted(targets), "and in the log"
    assert all(r["status"] == "ok" for r in records)
    assert [row[:2] for row in rows] == sorted(row[:2] for row in rows), "images in scene/image order"
    assert not (tmp_path / "out.csv.parts").exists()


def test_the_console_entry_takes_gs2pose_runs_flags_and_says_what_is_wrong(capsys, tmp_path):
    assert distributed.main(["run", "--help"]) == 0
    shown = capsys.readouterr().out
    assert "--workers" in shown and "--address" in shown and "--crop-side" in shown and "--shard" in shown
    code = distributed.main(["run", "--dataset", str(LMO), "--models", str(MODELS), "--out", str(tmp_path / "o.csv"), "--crop-side", "x"])
    assert code == 1 and "invalid value 'x' for '--crop-side" in capsys.readouterr().err
    code = distributed.main(["run", "--dataset", str(LMO), "--models", str(MODELS), "--out", str(tmp_path / "o.csv"), "--images", "2:999"])
    assert code == 1 and "image 2:999 has no target" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists(), "nothing started"
    assert distributed.main(["walk"]) == 2


def test_the_merge_takes_each_finished_image_once_in_order_and_leaves_out_the_rest(tmp_path):
    """The merge alone, on parts as workers leave them: one died inside an
    image another then finished, one died after syncing an image's rows but
    before listing it as finished, in the middle of a row."""
    header = "scene_id,im_id,obj_id,score,R,t,time\n"
    row = lambda s, i, o: f"{s},{i},{o},0.5,1 0 0 0 1 0 0 0 1,0 0 500,1.0\n"  # noqa: E731
    line = lambda s, i, o: json.dumps({"scene_id": s, "im_id": i, "obj_id": o, "instance": 0, "status": "ok"}) + "\n"  # noqa: E731
    parts = tmp_path / "out.csv.parts"
    parts.mkdir()
    part_files = {
        "100-1": (row(2, 773, 1) + row(2, 773, 5), line(2, 773, 1) + line(2, 773, 5) + line(3, 1, 1), "2:773\n"),
        "200-2": (row(3, 1, 1) + row(2, 402, 1), line(3, 1, 1) + line(2, 402, 1), "3:1\n2:402\n"),
        "300-3": (row(2, 9, 1) + "2,9,5,0.5,1 0", line(2, 9, 1), ""),
    }
    for stem, (csv, log_lines, done) in part_files.items():
        (parts / f"{stem}.csv").write_text(header + csv)
        (parts / f"{stem}.jsonl").write_text(log_lines)
        (parts / f"{stem}.done").write_text(done)
    assert distributed._resumable(parts) == {(2, 773), (3, 1), (2, 402)}, "2:9 was never listed as finished"
    out, log = tmp_path / "out.csv", tmp_path / "log.jsonl"
    out.write_text(header + row(1, 1, 1).rstrip("\n"))  # a row from before, no newline after it (as bop_toolkit writes)
    with distributed._locked(out) as out_file:
        with pytest.raises(RuntimeError, match="another run is writing it"):
            with distributed._locked(out):
                pass
        # The lock is gs2pose run's: its results writer stops too.
        runner = gs2pose.DatasetRunner(LMO, MODELS, init="gt-noise:10,10,0", stages="none")
        with pytest.raises(ValueError, match="another process is writing this file"):
            runner.run([(2, 402)], out)
        distributed._merge(out_file, log, parts)
    assert out.read_text() == header + row(1, 1, 1) + row(2, 402, 1) + row(2, 773, 1) + row(2, 773, 5) + row(3, 1, 1)
    assert log.read_text() == line(2, 402, 1) + line(2, 773, 1) + line(2, 773, 5) + line(3, 1, 1), "3:1's lines from the part that finished it"
    assert not parts.exists()
