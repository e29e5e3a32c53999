"""The native module; ``gs2pose`` re-exports its classes (see ``__init__.pyi``).
The functions below serve ``gs2pose.distributed``."""

from typing import Optional, Sequence, Tuple, TypedDict

from . import (
    BopDataset as BopDataset,
    DatasetRunner as DatasetRunner,
    Estimator as Estimator,
    Frame as Frame,
    FrameIterator as FrameIterator,
    GaussianModel as GaussianModel,
    GtInstance as GtInstance,
    NoPoseError as NoPoseError,
    PoseNet as PoseNet,
    Renderer as Renderer,
    Target as Target,
    evaluate as evaluate,
)

__version__: str

class RunPlan(TypedDict):
    out: str
    log: Optional[str]
    images: list[Tuple[int, int]]

def run_plan(args: Sequence[str]) -> RunPlan:
    """The ``--out``, ``--log`` and images (``(scene_id, im_id)``, scene/image
    order) of a ``gs2pose run`` command line (without ``run``); no GPU.
    ValueError for a bad command line, with ``gs2pose run``'s message."""

def run_flags(**options: object) -> list[str]:
    """``gs2pose run``'s flags for keyword options: ``crop_side=32`` becomes
    ``--crop-side 32``, True a bare flag (False and None none), a list or
    tuple a comma list."""

def run_help() -> str:
    """``gs2pose run``'s help."""
