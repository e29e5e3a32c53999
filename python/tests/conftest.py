"""Shared fixtures: the real data next to the repository, one GPU renderer
for the whole session, and the gs2pose CLI built by cargo."""

import json
import os
import subprocess
from pathlib import Path

import pytest

import gs2pose

REPO = Path(__file__).resolve().parents[2]
# The project's real test data lives beside the repository (../shared/data).
DATA = REPO.parent / "shared" / "data"
PLANE_PLY = DATA / "3dgs" / "plane_sh3.ply"
LMO = DATA / "lmo"


@pytest.fixture(scope="session")
def renderer() -> gs2pose.Renderer:
    return gs2pose.Renderer()


@pytest.fixture(scope="session")
def plane() -> gs2pose.GaussianModel:
    return gs2pose.GaussianModel.load(PLANE_PLY)


@pytest.fixture(scope="session")
def lmo() -> gs2pose.BopDataset:
    return gs2pose.BopDataset(LMO)


@pytest.fixture(scope="session")
def cli() -> Path:
    """The `gs2pose` binary: $GS2POSE_CLI when set (scripts/test.sh passes the
    one `cargo test` built), else built (or found up to date) with cargo, whose
    JSON messages say where it is, whatever CARGO_TARGET_DIR is."""
    given = os.environ.get("GS2POSE_CLI")
    if given:
        path = Path(given)
        if not path.is_file():
            raise RuntimeError(f"GS2POSE_CLI={given} is not a file")
        return path
    build = subprocess.run(
        ["cargo", "build", "-p", "cli", "--message-format=json-render-diagnostics"],
        cwd=REPO,
        check=True,
        stdout=subprocess.PIPE,
        text=True,
    )
    for line in build.stdout.splitlines():
        message = json.loads(line)
        if message.get("reason") == "compiler-artifact" and message["target"]["name"] == "gs2pose":
            if message.get("executable"):
                return Path(message["executable"])
    raise RuntimeError("cargo build -p cli produced no gs2pose executable")


def pytest_report_header(config):
    return f"gs2pose {gs2pose.__version__}; WGPU_BACKEND={os.environ.get('WGPU_BACKEND')}"
