#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
# Incremental caches only help rebuilds; on a one-shot run they cost gigabytes.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
cargo test --workspace --locked

# The Python tests drive the CLI too: they get the binary this cargo test just
# built (a plain `cargo build -p cli` would rebuild it, since the workspace's
# features differ from the cli crate's alone).
rm -rf target/python
mkdir -p target/python
cp "${CARGO_TARGET_DIR:-target}/debug/gs2pose" target/python/gs2pose
export GS2POSE_CLI="$PWD/target/python/gs2pose"
# The wheel's build shares little with the test build (other features): on CI,
# or where the disk is short (< 16 GiB free), free the test build first.
free_kib=$(df -Pk . | awk 'NR==2 {print $4}')
if [ -n "${CI:-}" ] || [ "$free_kib" -lt $((16 * 1024 * 1024)) ]; then
  echo "test.sh: removing the test build before the wheel's ($((free_kib / 1024 / 1024)) GiB free)"
  rm -rf "${CARGO_TARGET_DIR:-target}/debug"
fi

# The Python module: its abi3 wheel, installed into a fresh virtualenv (which
# sees setup.sh's numpy and pytest), then its tests.
python3 -m maturin build --locked --strip --manifest-path python/Cargo.toml --interpreter python3 --out target/python/wheels
python3 -m venv --system-site-packages target/python/venv
target/python/venv/bin/python -m pip install -q --no-index --find-links target/python/wheels gs2pose
# Ray for gs2pose.distributed's tests: the wheel's `ray` extra (about 80 MB),
# in this venv only; gs2pose itself is the wheel just installed.
target/python/venv/bin/python -m pip install -q --find-links target/python/wheels "gs2pose[ray]"
# The Pose-Unet's training code (python/training) needs torch, in this venv
# only: setup.sh leaves it out, so the demo never waits for it. PyPI's Linux
# torch is the CUDA build (about 5 GiB installed with its nvidia-* wheels,
# 2 minutes here); it runs on the CPU when there is no GPU.
target/python/venv/bin/python -m pip install -q --no-cache-dir "torch==2.15.*" "torchvision==0.29.*" pillow
target/python/venv/bin/python -m pytest -q python/tests python/training/tests
