#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine and runs the main job on the data in
# assets/: GS2POSE on two real LM-O frames (16 targets), from the shipped
# template hypotheses (the coarse pose from the models alone) and from
# GT + 10°/10 mm, scored with the BOP metrics.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo run --release --locked -p cli -- demo --out out/demo
echo "demo: results, logs, scores and overlay PNGs are in out/demo/"
