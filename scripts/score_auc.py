#!/usr/bin/env python3
"""How well a `gs2pose run`'s confidence tells right poses from wrong ones.

For every instance of the CSV's images, the log's final pose is scored
against the ground truth by ADD(-S) < 0.1·d (ADD-S for the symmetric eggbox
and glue, on the `models_eval` points), and the area under the ROC curve is
printed for two confidences: the log's `score` (what the CSV's score column
held when the run was made) and the silhouette fit of the final pose
(1 − the `realign` stage's loss; the score since c6e4267). An AUC of 1
ranks every right pose above every wrong one, 0.5 is chance. `--rows N`
takes the first N rows only (a run whose later rows were made with another
score):

    python3 scripts/score_auc.py --dataset ../shared/data/lmo \
        --results RESULTS.csv --log LOG.jsonl
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bop_table import SYMMETRIC, fail, load_json, read_csv_images, read_log  # noqa: E402


def model_points(path):
    """The vertices of a binary little-endian BOP model PLY (x, y, z first)."""
    try:
        data = open(path, "rb").read()
    except OSError as e:
        fail(path, e)
    end = data.find(b"end_header\n")
    header = data[:end].decode("ascii", "replace").splitlines()
    if end < 0 or "format binary_little_endian 1.0" not in header:
        fail(path, "not a binary little-endian PLY")
    count = next((int(line.split()[-1]) for line in header if line.startswith("element vertex")), None)
    properties, in_vertex = [], False
    for line in header:
        if line.startswith("element"):
            in_vertex = line.startswith("element vertex")
        elif in_vertex and line.startswith("property"):
            properties.append(line.split())
    if count is None or [p[1:] for p in properties[:3]] != [["float", "x"], ["float", "y"], ["float", "z"]]:
        fail(path, "expected float x, y, z as the first vertex properties")
    if any(p[1] != "float" for p in properties):
        fail(path, "only float vertex properties are read")
    stride = 4 * len(properties)
    body = data[end + len(b"end_header\n") :][: count * stride]
    if len(body) < count * stride:
        fail(path, f"ends inside the vertex data ({count} vertices declared)")
    return np.frombuffer(body, dtype="<f4").reshape(count, len(properties))[:, :3].astype(np.float64)


def add_error(points, R, t, R_gt, t_gt, symmetric):
    est, gt = points @ R.T + t, points @ R_gt.T + t_gt
    if not symmetric:
        return float(np.mean(np.linalg.norm(est - gt, axis=1)))
    # ADD-S: each estimated point's distance to the nearest true one.
    nearest = [np.min(np.linalg.norm(gt - p, axis=1)) for p in est]
    return float(np.mean(nearest))


def auc(values, right):
    """P(a right pose's value > a wrong one's), ties half."""
    pos = np.array([v for v, r in zip(values, right) if r])
    neg = np.array([v for v, r in zip(values, right) if not r])
    if not len(pos) or not len(neg):
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (len(pos) * len(neg)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--results", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--rows", type=int, help="only the images of the CSV's first ROWS rows")
    args = ap.parse_args()

    images = read_csv_images(args.results, args.rows)
    log = read_log(args.log, images)
    eval_dir = os.path.join(args.dataset, "models_eval")
    info = load_json(os.path.join(eval_dir, "models_info.json"))
    scene_gt = {}
    points = {}
    logged, fits, right = [], [], []
    for (scene, image, obj, instance), d in sorted(log.items()):
        if d.get("status") == "failed" or "final" not in d:
            continue
        if scene not in scene_gt:
            scene_gt[scene] = load_json(os.path.join(args.dataset, "test", f"{scene:06d}", "scene_gt.json"))
        same_object = [g for g in scene_gt[scene].get(str(image), []) if g["obj_id"] == obj]
        if instance >= len(same_object):
            fail(args.log, f"scene {scene} image {image} object {obj}: no ground-truth instance {instance}")
        if obj not in points:
            points[obj] = model_points(os.path.join(eval_dir, f"obj_{obj:06d}.ply"))
        g = same_object[instance]
        error = add_error(
            points[obj],
            np.array(d["final"]["R"]).reshape(3, 3),
            np.array(d["final"]["t_mm"]),
            np.array(g["cam_R_m2c"]).reshape(3, 3),
            np.array(g["cam_t_m2c"]),
            obj in SYMMETRIC,
        )
        realign = next((s for s in d["stages"] if s["stage"] == "realign"), None)
        if realign is None or realign.get("loss") is None:
            continue
        right.append(error < 0.1 * info[str(obj)]["diameter"])
        logged.append(d["score"])
        fits.append(1.0 - realign["loss"])
    if not right:
        fail(args.log, "no instance of the CSV's images with a realign stage and a loss")
    print(f"{len(right)} instances, {sum(right)} within ADD(-S) < 0.1·d")
    print(f"AUC of the log's score:              {auc(logged, right):.3f}")
    print(f"AUC of the final silhouette fit:     {auc(fits, right):.3f}")


if __name__ == "__main__":
    main()
