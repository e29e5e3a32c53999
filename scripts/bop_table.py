#!/usr/bin/env python3
"""The README's per-object accuracy tables from a `gs2pose run` CSV and log.

Scores only the images that are in the CSV (a run resumed over several invocations is
scored as far as it has got), optionally only those in a frames file (a list
of {"scene_id", "im_id"}) or only those not in it (`--exclude`). The
recalls come from `gs2pose eval` itself, so they are bop_toolkit's; this
script adds what eval does not print: the median rotation / translation error
per object from the log's `final` entry and the by-stage medians. A log
written by a run that was stopped mid-image may hold an instance twice: the
last line wins.

    python3 scripts/bop_table.py --dataset ../shared/data/lmo \
        --results docs/results/lmo_templates/coarse/gs2pose_lmo-test.csv \
        --log docs/results/lmo_templates/coarse/log.jsonl --stage init
"""
import argparse
import json
import os
import math
import statistics
import subprocess
import sys
import tempfile

# The paper's LM-O ADD(-S) per object (Table 2), for the last column.
PAPER_LMO = {1: 70.8, 5: 83.9, 6: 57.4, 8: 78.0, 9: 60.0, 10: 75.8, 11: 74.8, 12: 79.5}
PAPER_LMO_MEAN = 72.4
NAMES = {1: "ape", 5: "can", 6: "cat", 8: "driller", 9: "duck", 10: "eggbox", 11: "glue", 12: "holepuncher"}
SYMMETRIC = {10, 11}
COLUMNS = ["ad", "re5", "re5_te1cm", "mssd", "mspd", "ar_mssd", "ar_mspd"]


def fail(path, reason):
    sys.exit(f"{os.path.basename(sys.argv[0])}: {path}: {reason}")


def load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        fail(path, e)


def read_csv_images(path, max_rows=None):
    """The (scene, image) pairs of the CSV's rows (of its first `max_rows`)."""
    images = set()
    try:
        with open(path) as f:
            next(f, None)
            for n, line in enumerate(f, 2):
                if max_rows is not None and n > max_rows + 1:
                    break
                if line.strip():
                    s, i = line.split(",")[:2]
                    images.add((int(s), int(i)))
    except OSError as e:
        fail(path, e)
    except ValueError:
        fail(path, f"line {n} does not start with scene_id,im_id")
    return images


def read_log(path, images):
    """Last log line per (scene, image, object, instance) among `images`."""
    last = {}
    try:
        lines = open(path).read().splitlines()
    except OSError as e:
        fail(path, e)
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
        except ValueError as e:
            fail(path, f"line {n}: {e}")
        if (d["scene_id"], d["im_id"]) in images:
            last[(d["scene_id"], d["im_id"], d["obj_id"], d["instance"])] = d
    return last


def read_gt(dataset, images):
    """(scene, image, object) -> GT translation (mm), visib_fract and GT R (row-major)."""
    gt, visib, rot = {}, {}, {}
    for scene in {s for s, _ in images}:
        folder = os.path.join(dataset, "test", f"{scene:06d}")
        scene_gt = load_json(os.path.join(folder, "scene_gt.json"))
        info = load_json(os.path.join(folder, "scene_gt_info.json"))
        for (s, i) in images:
            if s != scene:
                continue
            for g, inf in zip(scene_gt[str(i)], info[str(i)]):
                gt[(s, i, g["obj_id"])] = g["cam_t_m2c"]
                visib[(s, i, g["obj_id"])] = inf["visib_fract"]
                rot[(s, i, g["obj_id"])] = g["cam_R_m2c"]
    return gt, visib, rot


def symmetries(dataset):
    """object -> the rotations (row-major 3x3) of its discrete symmetries, identity first."""
    info = load_json(os.path.join(dataset, "models", "models_info.json"))
    out = {}
    for obj, d in info.items():
        rs = [[1, 0, 0, 0, 1, 0, 0, 0, 1]]
        for m in d.get("symmetries_discrete", []):
            rs.append([m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]])
        out[int(obj)] = rs
    return out


def matmul(a, b):
    return [sum(a[3 * i + k] * b[3 * k + j] for k in range(3)) for i in range(3) for j in range(3)]


def rotation_error_deg(r_est, r_gt, syms):
    """The angle between two rotations, the least over the object's symmetries (as BOP's re)."""
    best = 180.0
    for sym in syms:
        g = matmul(r_gt, sym)
        trace = sum(r_est[3 * k + i] * g[3 * k + i] for i in range(3) for k in range(3))
        best = min(best, math.degrees(math.acos(max(-1.0, min(1.0, (trace - 1) / 2)))))
    return best


def ray_split(t, truth):
    """|Δt| along the unit ray to the ground truth and across it (mm)."""
    norm = sum(x * x for x in truth) ** 0.5
    u = [x / norm for x in truth]
    delta = [a - b for a, b in zip(t, truth)]
    along = sum(a * b for a, b in zip(delta, u))
    across = sum((d - along * x) ** 2 for d, x in zip(delta, u)) ** 0.5
    return abs(along), across


# `ScoredStart::rank` of crates/pipeline/src/estimator.rs: the silhouette fit
# less START_COLOUR_WEIGHT times the colour distance.
START_COLOUR_WEIGHT = 0.1


def start_rank(start):
    """A log start's `ScoredStart::rank` (higher is better)."""
    return start["fit"] - START_COLOUR_WEIGHT * start["colour"]


def best_ranked_start(entry):
    """The start the coarse stage ranks first after its alignment (the first
    of equals first, as the estimator sorts), or None for a single start."""
    ranked = sorted(entry.get("starts") or [], key=lambda s: -start_rank(s))
    return ranked[0] if ranked else None


def pose_after(entry, stage):
    """The log's pose after `stage` (the final one if None), or None.
    "ranked" is the best ranked start after the alignment: what a run with
    `--stages align` answers, read from a run with later stages, whose
    final answer may have come from another of its refined starts."""
    if stage is None:
        return entry.get("final")
    if stage == "ranked":
        start = best_ranked_start(entry)
        if start is not None:
            return start["aligned"]
        stage = "align"
    return next((st for st in entry.get("stages", []) if st["stage"] == stage), None)


def score_after(entry, stage):
    """The CSV score of the pose after `stage`: the start's silhouette fit
    for "ranked", else the run's."""
    start = best_ranked_start(entry) if stage == "ranked" else None
    return start["fit"] if start is not None else entry.get("score", 1.0)


def write_stage_csv(path, log, stage):
    with open(path, "w") as f:
        f.write("scene_id,im_id,obj_id,score,R,t,time\n")
        for (scene, image, obj, _), d in sorted(log.items()):
            pose = pose_after(d, stage)
            if pose:
                rot, t = " ".join(map(str, pose["R"])), " ".join(map(str, pose["t_mm"]))
                f.write(f"{scene},{image},{obj},{score_after(d, stage)},{rot},{t},-1\n")


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--results", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--frames", help="JSON list of {scene_id, im_id}: score only these images")
    ap.add_argument("--exclude", action="store_true", help="score only the images NOT in --frames")
    ap.add_argument("--stage", help="score the pose after this stage of the log (e.g. init, align) instead of the CSV's; "
                    "'ranked': the best ranked start after the alignment, which is what --stages align answers")
    ap.add_argument("--gs2pose", default="target/release/gs2pose")
    args = ap.parse_args()

    images = read_csv_images(args.results)
    if args.frames:
        chosen = {(d["scene_id"], d["im_id"]) for d in load_json(args.frames)}
        images = images - chosen if args.exclude else images & chosen
    if not images:
        sys.exit("no images to score")
    all_targets = load_json(os.path.join(args.dataset, "test_targets_bop19.json"))
    targets = [t for t in all_targets if (t["scene_id"], t["im_id"]) in images]

    log = read_log(args.log, images)
    with tempfile.TemporaryDirectory() as tmp:
        tpath, jpath = os.path.join(tmp, "targets.json"), os.path.join(tmp, "scores.json")
        with open(tpath, "w") as f:
            json.dump(targets, f)
        results = args.results
        if args.stage:
            results = os.path.join(tmp, "stage_lmo-test.csv")
            write_stage_csv(results, log, args.stage)
        try:
            subprocess.run([args.gs2pose, "eval", "--dataset", args.dataset, "--results", results,
                            "--targets", tpath, "--metrics", "ad,rete,mssd,mspd", "--json", jpath],
                           check=True, stdout=subprocess.DEVNULL)
        except (OSError, subprocess.CalledProcessError) as e:
            fail(args.gs2pose, f"eval did not run ({e}); its message, if any, is above")
        scores = load_json(jpath)

    n_targets = sum(t["inst_count"] for t in targets)
    failed = [k for k, d in log.items() if "final" not in d]
    print(f"{len(images)} images, {n_targets} targets, {len(log)} in the log, {len(failed)} without a final pose")

    def row(label, s, entries, paper):
        finals = [pose_after(d, args.stage) for d in entries]
        finals = [f for f in finals if f]
        r, t = median([f["re_deg"] for f in finals]), median([f["te_mm"] for f in finals])
        cells = " | ".join(f"{s[c]:.3f}" for c in COLUMNS)
        return f"| {label} | {s['n']} | {cells} | {r:.1f}° / {t:.0f} mm | {paper} |"

    print("| object | n | ADD(-S) | R<5° | R<5° & t<1 cm | MSSD | MSPD | AR_MSSD | AR_MSPD | median R / t | paper ADD(-S) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for obj in sorted(int(o) for o in scores["objects"]):
        label = NAMES.get(obj, str(obj)) + ("*" if obj in SYMMETRIC else "")
        entries = [d for k, d in log.items() if k[2] == obj]
        paper = f"{PAPER_LMO[obj]} %" if obj in PAPER_LMO else ""
        print(row(label, scores["objects"][str(obj)], entries, paper))
    print(row("**all**", scores["overall"], list(log.values()), f"{PAPER_LMO_MEAN} %"))

    # By stage: the pose after each stage that ran, as the log records it,
    # and its translation error split along the ground truth's viewing ray
    # (depth) and across it. LM-O has one instance per object and image, so
    # the ground truth is the image's entry of that object.
    gt, visib, gt_rot = read_gt(args.dataset, images)
    by_stage = {}
    for k, d in log.items():
        truth = gt.get((k[0], k[1], k[2]))
        for st in d.get("stages", []):
            if (st.get("note") or "").startswith("skipped"):
                continue
            along, across = ray_split(st["t_mm"], truth) if truth else (float("nan"),) * 2
            by_stage.setdefault(st["stage"], []).append((st["re_deg"], st["te_mm"], along, across))
    print("by stage: median R / t, |along the ray| / |across it|")
    for name, rows in by_stage.items():
        r, t, z, xy = (median([x[i] for x in rows]) for i in range(4))
        print(f"  {name:8} {r:5.1f}° / {t:3.0f} mm   {z:3.0f} / {xy:4.1f} mm  (n {len(rows)})")
    buckets = [(0.9, 1.01, "visib_fract >= 0.9"), (0.7, 0.9, "0.7-0.9"), (0.0, 0.7, "< 0.7")]
    for lo, hi, label in buckets:
        zs = [ray_split(d["final"]["t_mm"], gt[k[:3]])[0] for k, d in log.items()
              if "final" in d and k[:3] in gt and lo <= visib[k[:3]] < hi]
        print(f"  final |along the ray| at {label}: median {median(zs):.0f} mm over {len(zs)}")
    # The coarse stage's target: rotation error (symmetry-aware) under 15° for
    # the targets at least half visible, after the stage scored.
    syms = symmetries(args.dataset)
    for lo, label in [(0.5, "visib_fract >= 0.5"), (0.0, "all")]:
        errors = []
        for k, d in log.items():
            if k[:3] not in gt_rot or visib[k[:3]] < lo:
                continue
            pose = pose_after(d, args.stage)
            errors.append(rotation_error_deg(pose["R"], gt_rot[k[:3]], syms.get(k[2], [[1, 0, 0, 0, 1, 0, 0, 0, 1]])) if pose else 180.0)
        share = sum(e < 15 for e in errors) / max(1, len(errors))
        print(f"  R < 15° (symmetry-aware) at {label}: {share:.3f} of {len(errors)}, median {median(errors):.1f}°")
    secs = [d["seconds"] for d in log.values() if "seconds" in d]
    print(f"seconds per target: median {median(secs):.1f}")


if __name__ == "__main__":
    main()
