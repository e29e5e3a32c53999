"""6D object pose estimation with 3D Gaussian Splatting models.

The classes and functions are the native module's (``gs2pose._gs2pose``,
Rust); ``gs2pose.distributed`` runs a BOP split over Ray workers
(``pip install gs2pose[ray]``). Signatures and documentation:
``__init__.pyi`` beside this file.
"""

from ._gs2pose import (
    BopDataset,
    DatasetRunner,
    Estimator,
    Frame,
    FrameIterator,
    GaussianModel,
    GtInstance,
    NoPoseError,
    PoseNet,
    Renderer,
    Target,
    __version__,
    evaluate,
)
from ._gs2pose import __doc__ as __doc__  # noqa: F401  (the native module's summary)

__all__ = [
    "BopDataset",
    "DatasetRunner",
    "Estimator",
    "Frame",
    "FrameIterator",
    "GaussianModel",
    "GtInstance",
    "NoPoseError",
    "PoseNet",
    "Renderer",
    "Target",
    "evaluate",
]
