"""Shared fixtures: the real test data, one GPU renderer for the whole
session, and the gs2pose CLI built by cargo."""

import json
import os
import subprocess
from pathlib import Path
from typing import Optional

import pytest

import gs2pose

REPO = Path(__file__).resolve().parents[2]


def data_dir() -> Optional[Path]:
    """The real test data (lmo/, 3dgs/, ycbv_real/), which no clone carries:
    $GS2POSE_DATA (relative to the repository, as for the Rust tests), else
    ../shared/data beside the repository when it exists. The Rust crate
    `testdata` applies the same rule."""
    given = os.environ.get("GS2POSE_DATA")
    if given:
        return REPO / given
    default = REPO.parent / "shared" / "data"
    return default if default.is_dir() else None


DATA = data_dir()
# Paths only: a test reaches them through the `lmo` and `plane` fixtures,
# which skip (or fail, under GS2POSE_REQUIRE_DATA=1) where they are missing.
PLANE_PLY = (DATA or REPO.parent / "shared" / "data") / "3dgs" / "plane_sh3.ply"
LMO = (DATA or REPO.parent / "shared" / "data") / "lmo"


def require(sub: str) -> Path:
    """`sub` of the data folder; where it is missing, skips the calling test,
    or fails it when GS2POSE_REQUIRE_DATA=1 (CI), saying what to set."""
    path = DATA / sub if DATA is not None else None
    if path is not None and path.exists():
        return path
    if path is not None:
        wanted = str(path)
    else:
        wanted = f"{sub} (GS2POSE_DATA is unset and {REPO.parent / 'shared' / 'data'} does not exist)"
    advice = "set GS2POSE_DATA to the folder holding lmo/, 3dgs/, ycbv_real/ (see scripts/get_data.sh)"
    if os.environ.get("GS2POSE_REQUIRE_DATA", "").strip() == "1":
        pytest.fail(f"GS2POSE_REQUIRE_DATA=1 and the test needs {wanted}, which is missing; {advice}", pytrace=False)
    pytest.skip(f"needs {wanted}; {advice}")


def pytest_configure(config):
    # A skip for missing data must say so in the summary, not only count.
    if not set("saA") & set(config.option.reportchars):
        config.option.reportchars += "s"


@pytest.fixture(scope="session")
def renderer() -> gs2pose.Renderer:
    return gs2pose.Renderer()


@pytest.fixture(scope="session")
def plane() -> gs2pose.GaussianModel:
    return gs2pose.GaussianModel.load(require("3dgs/plane_sh3.ply"))


@pytest.fixture(scope="session")
def lmo() -> gs2pose.BopDataset:
    return gs2pose.BopDataset(require("lmo"))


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
