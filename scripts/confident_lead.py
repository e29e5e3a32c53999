#!/usr/bin/env python3
"""What `gs2pose run --confident-lead LEAD` answers, composed from two runs
of the same targets without the rule: one with `--refined-starts 1` and one
with `--refined-starts N --confident-lead off`.

Where the best ranked start leads the second by LEAD or more (ranks from the
N-start run's log, `ScoredStart::rank` of crates/pipeline/src/estimator.rs),
the rule refines that start alone, which is what the one-start run did; else
it refines N, as the other run did. Both runs rank the same aligned starts,
so the composition is the rule's answer up to the run-to-run noise of the
renderer's float atomics. Writes DIR/gs2pose_lmo-test.csv and DIR/log.jsonl
for scripts/bop_table.py and prints how many targets needed one refiner run.

    python3 scripts/confident_lead.py --lead 0.03 --one ONE_DIR --many MANY_DIR --out DIR
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bop_table import fail, start_rank  # noqa: E402

CSV, LOG = "gs2pose_lmo-test.csv", "log.jsonl"


def read_run(folder):
    """(header, {(scene, image, object): CSV line}, {same key: log entry})."""
    rows, log = {}, {}
    try:
        lines = open(os.path.join(folder, CSV)).read().splitlines()
        for line in lines[1:]:
            if line.strip():
                f = line.split(",")
                rows[(int(f[0]), int(f[1]), int(f[2]))] = line
        for n, line in enumerate(open(os.path.join(folder, LOG)), 1):
            if line.strip():
                d = json.loads(line)
                log[(d["scene_id"], d["im_id"], d["obj_id"])] = d
    except (OSError, ValueError, IndexError) as e:
        fail(folder, e)
    if not lines:
        fail(os.path.join(folder, CSV), "empty")
    return lines[0], rows, log


def lead(entry):
    """How far the best ranked start leads the second (None: a single start)."""
    ranks = sorted((start_rank(s) for s in entry.get("starts") or []), reverse=True)
    return ranks[0] - ranks[1] if len(ranks) > 1 else None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lead", type=float, required=True)
    ap.add_argument("--one", required=True, help="folder of the --refined-starts 1 run's CSV and log")
    ap.add_argument("--many", required=True, help="folder of the --refined-starts N --confident-lead off run's")
    ap.add_argument("--out", required=True)
    ap.add_argument("--frames", help="JSON list of {scene_id, im_id}: only these images of the N-start run")
    args = ap.parse_args()
    header, one_rows, one_log = read_run(args.one)
    _, many_rows, many_log = read_run(args.many)
    if args.frames:
        try:
            chosen = {(d["scene_id"], d["im_id"]) for d in json.load(open(args.frames))}
        except (OSError, ValueError, KeyError, TypeError) as e:
            fail(args.frames, e)
        many_log = {k: d for k, d in many_log.items() if k[:2] in chosen}
    rows, log, alone, missing = [], [], 0, 0
    for key, entry in sorted(many_log.items()):
        if key not in one_log or key not in one_rows or key not in many_rows:
            missing += 1
            continue
        m = lead(entry)
        confident = m is not None and m >= args.lead
        alone += confident
        rows.append((one_rows if confident else many_rows)[key])
        log.append(one_log[key] if confident else entry)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, CSV), "w") as f:
        f.write("\n".join([header] + rows) + "\n")
    with open(os.path.join(args.out, LOG), "w") as f:
        f.write("".join(json.dumps(d) + "\n" for d in log))
    print(f"{len(rows)} targets, {alone} refined alone at lead {args.lead}; {missing} not in both runs")


if __name__ == "__main__":
    main()
