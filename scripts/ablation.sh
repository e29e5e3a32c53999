#!/usr/bin/env bash
# The refiner's stage ablation on the two shipped LM-O frames (16 targets):
# start GT + exactly 10°/10 mm, 30 iterations at the default 128² crops, one
# `gs2pose run` per stage set (and GS-light on both schedules), each
# evaluated with `gs2pose eval`. Writes out/ablation/.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo build --release --locked -p cli
out=out/ablation
mkdir -p "$out"
# name, --stages, --light-schedule
for row in "none none reference" "camera camera reference" "camera_object camera,object reference" \
  "camera_object_light camera,object,light reference" "camera_object_light_object camera,object,light object"; do
  read -r name stages light <<< "$row"
  rm -f "$out/${name}_lmo-test.csv" "$out/$name.jsonl"
  target/release/gs2pose run --dataset assets/lmo --models assets/models/lmo --init gt-noise:10,10 \
    --masks mask_visib --stages "$stages" --light-schedule "$light" --iters 30 \
    --out "$out/${name}_lmo-test.csv" --log "$out/$name.jsonl"
  target/release/gs2pose eval --dataset assets/lmo --results "$out/${name}_lmo-test.csv" \
    --metrics ad,rete,mssd,mspd | tee "$out/$name.eval.txt"
done
