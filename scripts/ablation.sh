#!/usr/bin/env bash
# The refiner's stage ablation on the two shipped LM-O frames (16 targets):
# start GT + exactly 10°/10 mm, 30 iterations at 64², one `gs2pose run` per
# stage set, each evaluated with `gs2pose eval`. Writes out/ablation/.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo build --release --locked -p cli
out=out/ablation
mkdir -p "$out"
for stages in none camera camera,object camera,object,light; do
  name=${stages//,/_}
  rm -f "$out/${name}_lmo-test.csv" "$out/$name.jsonl"
  target/release/gs2pose run --dataset assets/lmo --models assets/models/lmo --init gt-noise:10,10 \
    --masks mask_visib --stages "$stages" --iters 30 --crop-side 64 \
    --out "$out/${name}_lmo-test.csv" --log "$out/$name.jsonl"
  target/release/gs2pose eval --dataset assets/lmo --results "$out/${name}_lmo-test.csv" \
    --metrics ad,rete,mssd,mspd | tee "$out/$name.eval.txt"
done
