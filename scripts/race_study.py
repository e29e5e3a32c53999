#!/usr/bin/env python3
"""What a race of the refined starts (`gs2pose run --race-iterations N
--race-margin M`) would answer, composed from a run without one whose
refined starts' fits were recorded at several points of the refiner
(CHECKPOINTS: one JSON line per target, `starts[].fits[i]` the fit of that
start at point i, `starts[].start` its index in the log's `starts`).

At point i, the starts within M of the best fit go on and the one of best
final fit among them wins; its answer is the one the full run's log
records for it (`starts[k].refined`), since a run that takes turns ends
where it ends alone. Writes DIR/gs2pose_lmo-test.csv and DIR/log.jsonl for
scripts/bop_table.py and prints the refiner iterations per target.

    python3 scripts/race_study.py --run RUN_DIR --checkpoints FILE --point I --margin M --out DIR
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bop_table import fail  # noqa: E402
from confident_lead import CSV, LOG, read_run  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True, help="folder of the run's CSV and log (no race)")
    ap.add_argument("--checkpoints", required=True)
    ap.add_argument("--point", type=int, required=True, help="index into each start's fits")
    ap.add_argument("--at-iteration", type=int, required=True, help="the refiner iterations a start has run at that point")
    ap.add_argument("--margin", type=float, required=True)
    ap.add_argument("--iterations", type=int, default=60, help="the refiner's schedule")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    header, rows, log = read_run(args.run)
    try:
        points = [json.loads(line) for line in open(args.checkpoints) if line.strip()]
        points = {(p["scene_id"], p["im_id"], p["obj_id"]): p["starts"] for p in points}
    except (OSError, ValueError, KeyError, TypeError) as e:
        fail(args.checkpoints, e)
    out_rows, out_log, iterations, moved = [], [], 0, 0
    for key, entry in sorted(log.items()):
        row, starts = rows[key].split(","), points.get(key, [])
        if len(starts) > 1:
            leader = max(s["fits"][args.point] for s in starts)
            kept = [s for s in starts if s["fits"][args.point] >= leader - args.margin]
            iterations += args.iterations * len(kept) + args.at_iteration * (len(starts) - len(kept))
            winner = max(kept, key=lambda s: s["final_fit"])["start"]
            if winner != max(starts, key=lambda s: s["final_fit"])["start"]:
                moved += 1
                refined = entry["starts"][winner]["refined"]
                row[3:6] = [str(refined["fit"]), " ".join(map(str, refined["R"])), " ".join(map(str, refined["t_mm"]))]
                entry = dict(entry, final={k: refined[k] for k in ("R", "t_mm", "re_deg", "te_mm") if k in refined})
        else:
            iterations += args.iterations
        out_rows.append(",".join(row))
        out_log.append(entry)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, CSV), "w") as f:
        f.write("\n".join([header] + out_rows) + "\n")
    with open(os.path.join(args.out, LOG), "w") as f:
        f.write("".join(json.dumps(d) + "\n" for d in out_log))
    n = max(len(out_rows), 1)
    print(f"{len(out_rows)} targets, {iterations / n:.0f} refiner iterations per target, {moved} answers changed")


if __name__ == "__main__":
    main()
