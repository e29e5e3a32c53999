"""6D object pose estimation with 3D Gaussian Splatting models.

GaussianModel: 3DGS models (INRIA PLY), Renderer: the GPU splatting renderer,
PoseNet: the Pose-Unet of the coarse stage (ONNX), Estimator: the pose of one
target, from the coarse stage (estimate: template hypotheses, a PoseNet, or both) or a given one (refine),
through GS-ICP and the GS-refiner (millimetres), NoPoseError: the coarse stage
found no pose, BopDataset: BOP frames, ground truth and targets (depth and
translations in millimetres), evaluate: BOP scores of a results CSV,
DatasetRunner: ``gs2pose run`` in this process over chosen images of a split
(``gs2pose.distributed`` runs one in each Ray worker).
"""

import os
import pathlib
from typing import Iterator, Literal, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, "os.PathLike[str]"]
_F32 = npt.NDArray[np.float32]
_F64 = npt.NDArray[np.float64]
_Vec3 = Tuple[float, float, float]

class GaussianModel:
    """A 3D Gaussian Splatting model in its own (object) frame, in model units.

    Arrays are float32, one row per Gaussian: ``means`` (N, 3), ``log_scales``
    (N, 3) natural-log standard deviations, ``rotations`` (N, 4) quaternions
    (w, x, y, z), not necessarily unit, ``opacity_logits`` (N,) with
    opacity = sigmoid(logit), and ``sh`` (N, K, 3) RGB spherical harmonics
    coefficients, K = (degree + 1)² for SH degree 0 to 3, k = 0 being the DC
    term (INRIA's ``f_dc``).

    A model is immutable: the properties return copies, and a changed model
    is built anew from arrays.
    """

    def __init__(
        self,
        means: _F32,
        log_scales: _F32,
        rotations: _F32,
        opacity_logits: _F32,
        sh: _F32,
    ) -> None:
        """Builds a model from float32 arrays and checks it: equal N everywhere,
        K one of 1, 4, 9, 16, finite values, no zero quaternion. Raises
        ValueError naming the bad argument."""
    @staticmethod
    def load(path: _Path) -> "GaussianModel":
        """Reads an INRIA 3DGS PLY file (SH degree 0 to 3)."""
    def save(self, path: _Path) -> None:
        """Writes the model as an INRIA 3DGS PLY file (binary little-endian)."""
    @property
    def means(self) -> _F32:
        """(N, 3) float32: the Gaussians' centres."""
    @property
    def log_scales(self) -> _F32:
        """(N, 3) float32: natural log of the standard deviations."""
    @property
    def rotations(self) -> _F32:
        """(N, 4) float32: quaternions (w, x, y, z)."""
    @property
    def opacity_logits(self) -> _F32:
        """(N,) float32: opacity logits, opacity = sigmoid(logit)."""
    @property
    def sh(self) -> _F32:
        """(N, K, 3) float32: SH coefficients, K = (sh_degree + 1)²."""
    @property
    def sh_degree(self) -> int:
        """SH degree, 0 to 3."""
    def __len__(self) -> int: ...

class Renderer:
    """A GPU device with the compiled splatting kernels.

    The adapter is the one wgpu picks, as the ``WGPU_BACKEND`` and
    ``WGPU_ADAPTER_NAME`` environment variables say (on Linux without a GPU,
    set ``WGPU_BACKEND=vulkan`` and install Mesa's lavapipe). Creating one
    takes a while; reuse it for every render.
    """

    def __init__(self) -> None: ...
    @property
    def adapter(self) -> str:
        """The GPU in use: "name (backend, driver driver_info)"."""
    def render(
        self,
        model: GaussianModel,
        K: npt.ArrayLike,
        cam_from_obj: npt.ArrayLike,
        size: Tuple[int, int],
        *,
        crop: Optional[Tuple[int, int, int, int]] = None,
        background: Sequence[float] = (0.0, 0.0, 0.0),
        near: float = 0.01,
        sh_degree: Optional[int] = None,
        nocs_box: Optional[Tuple[_Vec3, _Vec3]] = None,
        pixel_scale: Union[float, Tuple[float, float], None] = None,
    ) -> Union[dict[str, _F32], list[dict[str, _F32]]]:
        """Renders ``model`` seen by a pinhole camera.

        ``K``: 3×3 intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels
        (OpenCV: x right, y down, pixel centres at integers).
        ``cam_from_obj``: 4×4 pose, p_cam = R·p_obj + t, t in model units;
        R must be a rotation to 1e-4 (max |RᵀR − I|), last row 0 0 0 1. A
        (B, 4, 4) stack of poses renders them all in one batch, each image
        equal to its pose's own render, and returns a list of B results.
        ``size``: (width, height) of the camera's image in pixels.
        ``crop``: (x0, y0, w, h), render only this window of that image (it
        may extend past the borders); the output is then h×w.
        ``background``: RGB added behind the Gaussians, in [0, 1].
        ``near``: Gaussians with camera z at or below this are dropped.
        ``sh_degree``: evaluate SH up to this degree (default: the model's).
        ``nocs_box``: (min, max) object-frame corners that NOCS colours are
        normalised to (default: the box of the model's means).
        ``pixel_scale``: native pixels per rendered pixel, a number or (x, y),
        each ≥ 1. Above 1 the render stands for an image of native pixels
        averaged down (the low-pass shrinks to 0.3/s² px², a box filter is
        added, opacities are scaled to keep each splat's integral), as when a
        frame is compared at a lower resolution: with K and size scaled by
        1/s, the result approximates the native render box-averaged, where the
        default render's silhouettes grow.

        Returns float32 arrays: ``rgb`` (H, W, 3) = colour + transmittance ·
        background, ``alpha`` (H, W) accumulated opacity, ``depth`` (H, W) the
        expected camera z of the visible surface in model units
        (Σ wᵢ·zᵢ / alpha where alpha > 0, 0 where alpha == 0), ``nocs``
        (H, W, 3) the alpha-weighted NOCS colour, no background.
        """

class NoPoseError(RuntimeError):
    """The coarse stage found no pose for a target: too few trusted NOCS
    pixels, or no RANSAC consensus among them. The input was valid; skip the
    target or give a start pose to ``Estimator.refine``."""

class PoseNet:
    """The Pose-Unet of the coarse stage: from a crop around the object's mask
    it predicts a NOCS image (each pixel's point in the object's box), which
    PnP + RANSAC turns into a pose. One net has a head per object it was
    trained on (``object_ids``).

    Load it with ``PoseNet.load(path)`` and pass it to ``Estimator.estimate``.
    ONNX Runtime is loaded on first use from ``ORT_DYLIB_PATH``, else from the
    ``onnxruntime`` package of the running interpreter, else from the one
    that ``python3`` imports (``pip install onnxruntime==1.31.1``).

    What it learned from is in ``training_data``, ``training_command``,
    ``training_source`` and ``training_frames``: a net that saw real annotated
    frames must not be scored on them. ``Estimator.estimate`` writes
    ``gs2pose run``'s line about it to stderr the first time it uses the net.
    """

    @staticmethod
    def load(path: _Path) -> "PoseNet":
        """Reads the ONNX file at ``path`` and checks its inputs, outputs and
        metadata. FileNotFoundError when there is no such file, ValueError
        when it is not a Pose-Unet export, RuntimeError when ONNX Runtime
        cannot be found or started."""
    @property
    def path(self) -> pathlib.Path:
        """The ONNX file it was loaded from."""
    @property
    def object_ids(self) -> list[int]:
        """BOP ids of the objects the net has a head for."""
    @property
    def input_size(self) -> int:
        """Side in pixels of the square crop the net reads."""
    @property
    def training_data(self) -> Optional[str]:
        """The ``gs2pose.training_data`` metadata as stored: JSON of the
        ``manifest.json`` of each crop folder the net was trained from
        (``"source": "models"`` for crops of the object models, ``"dataset"``
        for crops of real annotated frames, listed in its ``frames_used``), or
        ``"unknown"``; None for a model exported without it."""
    @property
    def training_command(self) -> Optional[str]:
        """The ``gs2pose.training_command`` metadata: the command line that
        trained the net, or ``"unknown"``; None for a model exported without
        it."""
    @property
    def training_source(self) -> Literal["models", "real_frames", "unknown"]:
        """What ``training_data`` tells: ``"models"`` (crops of the object
        models only), ``"real_frames"`` (some crops came from real annotated
        frames: scores on those frames are not valid) or ``"unknown"`` (no or
        unreadable ``training_data``, or a crop folder without a manifest: it
        may have seen real frames)."""
    @property
    def training_frames(self) -> Optional[int]:
        """How many real annotated frames the net was trained on when
        ``training_source`` is ``"real_frames"``, else None."""
    def nocs_box(self, obj_id: int) -> Optional[Tuple[_Vec3, _Vec3]]:
        """The box, (min, max) corners in the object's frame in mm, that the
        net's NOCS values of ``obj_id`` are normalised to; pass it as
        ``Renderer.render(..., nocs_box=...)`` to render what the net should
        predict. None for an object the net does not know."""
    def predict(
        self,
        rgb: npt.ArrayLike,
        mask: Union[npt.NDArray[np.bool_], npt.NDArray[np.uint8]],
        *,
        obj_id: int,
        bbox: Optional[Tuple[int, int, int, int]] = None,
    ) -> "NocsPrediction":
        """The net's raw output on one frame: what ``Estimator.estimate`` turns
        into a pose, for looking at or for a PnP of one's own.

        ``rgb`` is the frame (H, W, 3), uint8 or float32 in [0, 1]; ``mask``
        the object's (H, W) bool or uint8 (nonzero inside); ``bbox`` the
        object's box ``(x, y, width, height)`` in frame pixels, by default the
        mask's tight box as ``estimate`` uses. The net sees a square crop
        centred on the box, its metadata's ``crop_scale`` times the box's
        longer side, resampled to ``input_size``. ValueError for an unknown
        ``obj_id``, an empty mask without a ``bbox``, a box of no area, or
        arrays of the wrong shape."""

class NocsPrediction(TypedDict):
    """What ``PoseNet.predict`` returns; S is the net's ``input_size``."""

    nocs: _F32
    """(S, S, 3), each pixel's point in the object's ``nocs_box`` normalised
    to [0, 1]³ (meaningless off the object)."""
    confidence: Optional[_F32]
    """(S, S) in [0, 1], or None when the export has no confidence output."""
    mask: npt.NDArray[np.bool_]
    """(S, S), the frame's mask resampled onto the crop (nearest pixel)."""
    crop_to_frame: Tuple[float, float, float]
    """(x0, y0, scale): crop pixel (i, j)'s centre is frame pixel
    (x0 + scale·i, y0 + scale·j)."""

class StageRecord(TypedDict):
    """What one stage of ``Estimator.refine`` or ``Estimator.estimate`` did."""

    stage: str
    """``init``, ``align``, ``icp``, ``camera``, ``object``, ``light`` or ``realign``."""
    cam_from_obj: _F64
    """(4, 4) float64, the pose after the stage, t in mm."""
    loss: Optional[float]
    """ICP: RMSE in mm; align, realign: 1 − the fit score (the silhouette IoU; with depth,
    realign counts only pixels whose depth agrees); refiner stages: the lowest loss of the stage."""
    iterations: int
    """ICP: Gauss-Newton steps; refiner stages: iterations."""
    seconds: Optional[float]
    """Wall time: ICP's, or the sum of a refiner stage's iterations (the
    refiner's set-up and outlier passes are only in ``refine_seconds``);
    None for the initial pose."""
    note: Optional[str]
    """Why a stage was skipped or its result rejected."""

class StartRecord(TypedDict):
    """One of the coarse hypotheses of ``Estimator.estimate(starts=N)``."""

    init: _F64
    """(4, 4) float64, the coarse hypothesis, t in mm."""
    aligned: _F64
    """(4, 4) float64, after the align stage (``init`` without one)."""
    fit: float
    """The silhouette IoU of ``aligned`` with the mask."""
    colour: float
    """How unlike the observed colours the model's are at ``aligned``:
    the mean absolute difference of the normalised colours, in standard
    deviations, over the pixels of both the mask and the silhouette."""
    rank: float
    """``fit`` − 0.1 · ``colour``: the start of highest rank goes on."""
    race_fit: Optional[float]
    """Its fit after ``race_iterations`` refiner iterations, if it was in
    the race; None otherwise."""
    refined: Optional[RefinedRecord]
    """Where the stages after ``align`` took it, if it was one of the
    refined starts and ran to the end; None otherwise."""

class RefinedRecord(TypedDict):
    """The answer of the stages after ``align`` from one start."""

    cam_from_obj: _F64
    """(4, 4) float64, t in mm."""
    fit: float
    """Its ``score``: the estimate is the refined start of best fit."""
    seconds: float
    """Wall time of those stages."""

class EstimateResult(TypedDict):
    cam_from_obj: _F64
    """(4, 4) float64, the estimated pose, t in mm."""
    score: float
    """The fit of the answer to the mask, 0 to 1: the IoU of its silhouette
    (alpha > 0.5) with the mask, a pixel of both counting only where the
    rendered depth is within 1 cm of the given depth (if any)."""
    stages: list[StageRecord]
    """The stages in order, the initial pose first."""
    refine_seconds: Optional[float]
    """The refiner's wall time; None when it did not run."""
    starts: list[StartRecord]
    """``estimate`` with several hypotheses: every one, the templates' best
    match first, then the net's; otherwise empty."""

class Estimator:
    """The GPU context and the refiner's kernels, made once; reuse one
    Estimator for every target. The adapter is chosen as for ``Renderer``."""

    def __init__(self) -> None: ...
    @property
    def adapter(self) -> str:
        """The GPU in use: "name (backend, driver driver_info)"."""
    def refine(
        self,
        model: GaussianModel,
        rgb: Union[npt.NDArray[np.uint8], _F32],
        mask: Union[npt.NDArray[np.bool_], npt.NDArray[np.uint8]],
        K: npt.ArrayLike,
        init: npt.ArrayLike,
        depth: Optional[_F32] = None,
        *,
        occluders: Optional[Union[npt.NDArray[np.bool_], npt.NDArray[np.uint8]]] = None,
        refine_occluders: bool = False,
        stages: str = "icp,camera,object,light",
        iters: Optional[int] = None,
        crop_side: int = 128,
        filter_downscale: bool = True,
        native_render_side: int = 512,
        silhouette_weight: float = 8.0,
        obj_id: int = 0,
    ) -> EstimateResult:
        """Refines the pose of ``model`` in one image, starting from ``init``.

        ``model``: the object's 3DGS model in millimetres (as BOP and
        ``gs2pose reconstruct`` write them).
        ``rgb``: (H, W, 3) uint8, or float32 in [0, 1], in the model's colour
        space (sRGB for models reconstructed from BOP images).
        ``mask``: (H, W) bool, or uint8 with nonzero inside: the object's
        pixels; must not be empty.
        ``K``: 3×3 intrinsics in pixels (OpenCV convention).
        ``init``: 4×4 start pose, p_cam = R·p_obj + t, t in mm.
        ``depth``: (H, W) float32 in mm, 0 where there is no measurement;
        None for RGB only (GS-ICP is then skipped).
        ``occluders``: (H, W) bool or uint8, the other objects' masks in the
        image: the object may be hidden behind them, so the silhouette fits
        (``align``, the choice between ICP starts) and the refiner's
        silhouette term do not count them.
        ``refine_occluders``: also leave the occluders' pixels out of the
        refiner's loss (what ``gs2pose run --refine-occluders`` does). Off by
        default: on the demo's 16 real targets it lowered R<5° (0.50 → 0.38).
        ``stages``: "none" or a comma list of ``align`` (fit the start's
        translation to the mask's silhouette), ``icp``, ``camera``, ``object``,
        ``light``, ``realign`` (``align`` after the refiner).
        ``iters``: the refiner's whole schedule (60 iterations by default, as ``gs2pose run``)
        scaled to this many, each phase keeping its share; phases of stages
        that are off do not run.
        ``crop_side``: the longer side in pixels of the crop the refiner
        renders (larger crops are downscaled).
        ``filter_downscale``: render a downscaled crop as the frame's pixels
        averaged down (``Renderer.render``'s ``pixel_scale``), as ``gs2pose run
        --filter-downscale true`` does; on by default.
        ``native_render_side``: a downscaled crop whose window is at most this
        many pixels on its longer side is rendered at the frame's resolution
        and binned into the crop as the observation is (``gs2pose run
        --native-render-side``; 0: never).
        ``silhouette_weight``: weight of the refiner's silhouette term, the
        render's alpha sharpened about ½ against each crop pixel's share of
        the mask (``gs2pose run --silhouette-weight``; 8 by default, 0: none;
        ``occluders`` are left out of it).
        ``obj_id``: names the object in error messages.

        Raises ValueError for bad input (shapes, dtypes, an empty mask, a
        non-finite or non-rigid pose, an unknown stage). The GIL is released
        while it runs.
        """
    def estimate(
        self,
        model: GaussianModel,
        rgb: Union[npt.NDArray[np.uint8], _F32],
        mask: Union[npt.NDArray[np.bool_], npt.NDArray[np.uint8]],
        K: npt.ArrayLike,
        depth: Optional[_F32] = None,
        *,
        obj_id: int,
        coarse: Literal["templates", "posenet", "both"] = "templates",
        posenet: Optional[PoseNet] = None,
        occluders: Optional[Union[npt.NDArray[np.bool_], npt.NDArray[np.uint8]]] = None,
        refine_occluders: bool = False,
        stages: str = "align,icp,camera,object,light,realign",
        iters: Optional[int] = None,
        crop_side: int = 128,
        filter_downscale: bool = True,
        native_render_side: int = 512,
        silhouette_weight: float = 8.0,
        starts: int = 8,
        refined_starts: int = 3,
        confident_lead: Optional[float] = 0.03,
        race_iterations: Optional[int] = None,
        race_margin: float = 0.03,
    ) -> EstimateResult:
        """Estimates the pose of object ``obj_id`` (its ``model``) in one
        image: the coarse stage's hypotheses, aligned to ``mask`` and scored
        by their silhouette fit, then the stages of ``refine`` from the
        ``refined_starts`` best, keeping the best final fit.

        ``coarse``: ``"templates"`` (views rendered from ``model``, no
        trained net; the bank is built at the first call for an object and
        cached beside the model's file as ``obj_XXXXXX.templates`` when the
        model was loaded from one), ``"posenet"`` (``posenet``'s NOCS image
        + PnP/RANSAC), or ``"both"``. Each source gives up to ``starts``
        (1 to 64) distinct hypotheses; the stages after ``align`` run from
        the ``refined_starts`` best-fitting of them (1 to 64), and the
        answer is the one whose final pose fits the mask best; where the
        best ranked leads the second by ``confident_lead`` or more
        (``None``: never) it is refined alone. With ``race_iterations`` the
        refined starts race: each runs that many refiner iterations, then
        only those that fit within ``race_margin`` of the best run on
        (``None``, the default: each runs to the end). The other arguments are those of ``refine``. By default the coarse translation is first fitted to
        the mask's silhouette (``align``), and again after the refiner
        (``realign``); ``stages="none"`` returns the best-fitting
        hypothesis.

        Raises NoPoseError when no source yields a pose, ValueError for bad
        input or an object the net does not know. The GIL is released while
        it runs.
        """

class GtInstance:
    """One annotated object of a frame."""

    @property
    def obj_id(self) -> int: ...
    @property
    def cam_from_obj(self) -> _F64:
        """(4, 4) float64 pose ``cam_R_m2c`` / ``cam_t_m2c``, t in millimetres."""
    @property
    def visib_fract(self) -> Optional[float]:
        """``visib_fract`` of ``scene_gt_info.json``, None without that file."""

class Target:
    """One BOP19 target: find ``inst_count`` instances of object ``obj_id`` in
    image ``im_id`` of scene ``scene_id``."""

    @property
    def scene_id(self) -> int: ...
    @property
    def im_id(self) -> int: ...
    @property
    def obj_id(self) -> int: ...
    @property
    def inst_count(self) -> int: ...

class Frame:
    """One image of a BOP scene: its camera and ground truth; the images are
    read from disk by ``rgb()`` and ``depth()``."""

    @property
    def scene_id(self) -> int: ...
    @property
    def im_id(self) -> int: ...
    @property
    def K(self) -> _F64:
        """(3, 3) float64 intrinsics ``cam_K`` in pixels."""
    @property
    def size(self) -> Tuple[int, int]:
        """(width, height) of the images in pixels."""
    @property
    def gt(self) -> list[GtInstance]:
        """The ground-truth instances, in ``scene_gt.json`` order."""
    def rgb(self) -> npt.NDArray[np.uint8]:
        """The colour image, (H, W, 3) uint8 sRGB."""
    def depth(self) -> _F32:
        """The depth image, (H, W) float32 in millimetres; 0 where there is no
        measurement. FileNotFoundError when the split has no ``depth/``."""

class FrameIterator:
    """Iterator over the frames of a BopDataset, scene by scene."""

    def __iter__(self) -> "FrameIterator": ...
    def __next__(self) -> Frame: ...

class BopDataset:
    """One split (e.g. ``test``) of a BOP dataset folder.

    Iterating yields every Frame of the split, scene by scene in id order.
    Units are BOP's: depth and translations in millimetres.
    """

    def __init__(self, path: _Path, split: str = "test") -> None:
        """Opens ``path`` (it must hold ``models/``) and its split folder."""
    @property
    def path(self) -> pathlib.Path:
        """The dataset folder."""
    @property
    def split(self) -> str:
        """The split's folder name."""
    @property
    def scene_ids(self) -> list[int]:
        """The split's scene ids, ascending."""
    def targets(self) -> list[Target]:
        """The BOP19 targets of ``test_targets_bop19.json``."""
    def frame(self, scene_id: int, im_id: int) -> Frame:
        """The frame ``im_id`` of scene ``scene_id`` (reads the scene's JSON
        files on each call; iterate for many frames)."""
    def __iter__(self) -> Iterator[Frame]: ...

def evaluate(
    dataset_path: _Path,
    csv_path: _Path,
    *,
    metrics: Sequence[str] = ("ad", "rete", "mssd", "mspd", "vsd"),
    split: str = "test",
    targets_path: Optional[_Path] = None,
) -> dict:
    """Scores the BOP results CSV ``csv_path`` on the targets of the dataset at
    ``dataset_path`` (its ``test_targets_bop19.json``, or ``targets_path``).

    The CSV is bop_toolkit's: ``scene_id,im_id,obj_id,score,R,t,time``, R nine
    row-major numbers and t three, in millimetres, separated by spaces.
    ``metrics``: any of ``ad`` (ADD(-S) at 0.1·d), ``rete`` (``re5``,
    ``re5_te1cm``), ``mssd`` (``mssd`` at 0.2·d, ``ar_mssd``), ``mspd``
    (``mspd`` at 10 px, ``ar_mspd``), ``vsd`` (``ar_vsd``; skipped where the
    split has no depth images); ``ar`` is filled when ``ar_vsd``, ``ar_mssd``
    and ``ar_mspd`` all are.

    Returns what ``gs2pose eval --json`` writes, with integer object ids:
    ``{"overall": scores, "objects": {obj_id: scores}}``, scores being
    ``{"n": ground-truth instances, name: recall in [0, 1], ...}``.
    """

class RunSummary(TypedDict):
    images: int
    images_resumed: int
    instances_ok: int
    instances_failed: int
    failures: list[Tuple[int, int, int, int, str]]
    seconds: float

class DatasetRunner:
    """``gs2pose run`` over chosen images of a BOP split, in this process.

    Made once, it keeps the GPU context, the loaded models and the template
    banks, and each ``run`` goes through the images it is given.
    """

    def __init__(self, dataset: _Path, models: _Path, **options: object) -> None:
        """``options`` are ``gs2pose run``'s flags as keywords (``crop_side=32``
        for ``--crop-side 32``, ``no_depth=True`` for ``--no-depth``, a list
        for a comma list), but ``out`` and ``log``, which each ``run`` gets.
        ValueError for a bad option, with ``gs2pose run``'s message. With a
        Pose-Unet (``coarse="posenet"`` or ``"both"``, ``coarse_model=FILE``)
        it writes ``gs2pose run``'s line on the net's training data to
        stderr."""
    @staticmethod
    def from_args(args: Sequence[str]) -> "DatasetRunner":
        """A runner from a ``gs2pose run`` command line (without ``run``); its
        ``--out`` and ``--log`` are left to each ``run``."""
    def run(self, images: Sequence[Tuple[int, int]], out: _Path, log: Optional[_Path] = None) -> RunSummary:
        """Runs the targets of ``images`` (``(scene_id, im_id)`` tuples, each an
        image of the options' targets), appending to the results CSV ``out``
        and the log ``log`` as ``gs2pose run --out OUT --log LOG`` does: image
        by image, synced, skipping images ``out`` already has, holding
        ``out``'s lock while it runs. ``failures``: ``(scene_id, im_id,
        obj_id, instance, reason)``. The GIL is released while it runs."""
    @property
    def images(self) -> list[Tuple[int, int]]:
        """Every image of the options' targets, in scene/image order."""
    @property
    def adapter(self) -> str:
        """The GPU in use."""
