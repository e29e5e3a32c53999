"""ONNX export with the metadata `crates/coarse/src/posenet.rs` reads (keys
and meanings documented there; kept in sync by hand).

Besides the keys the net is run with, two record its provenance, so that a
shipped net can show it was made from object models alone:
- `gs2pose.training_data`: JSON, the checkpoint's `training_data` (see
  `train.py`): each `--data` folder's `manifest.json` (`"source": "models"`
  or `"dataset"`, the latter with the real frames used) or `{"source":
  "unknown", "path": ...}`, the crops used and the object ids;
- `gs2pose.training_command`: the training command line.
A checkpoint without them (written before they were recorded) is refused
unless `--allow-unknown-provenance` is given, which writes "unknown".

python -m gs2pose_training.export --checkpoint pose_unet.onnx.pt --out pose_unet.onnx [--allow-unknown-provenance]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import onnx
import torch

from .dataset import IMAGENET_MEAN, IMAGENET_STD
from .model import PoseUnet

FORMAT_VERSION = "pose-unet-nocs/1"
PROVENANCE_KEYS = ("training_data", "training_command")
UNKNOWN = "unknown"


class MissingProvenance(ValueError):
    """A checkpoint whose config lacks `training_data` or `training_command`."""


def metadata(size: int, object_ids: list[int], nocs_boxes_m: dict[int, tuple[list[float], list[float]]], crop_scale: float, *,
             training_data: dict | str, training_command: str, mean=IMAGENET_MEAN, std=IMAGENET_STD) -> dict[str, str]:
    """The ONNX metadata; `training_data` is a dict (stored as JSON) or "unknown"."""
    return {
        "gs2pose.format": FORMAT_VERSION,
        "gs2pose.input_size": str(size),
        "gs2pose.object_ids": json.dumps(list(object_ids)),
        "gs2pose.rgb_mean": json.dumps(list(mean)),
        "gs2pose.rgb_std": json.dumps(list(std)),
        "gs2pose.crop_scale": repr(float(crop_scale)),
        "gs2pose.nocs_boxes_m": json.dumps({str(k): [list(lo), list(hi)] for k, (lo, hi) in nocs_boxes_m.items()}),
        "gs2pose.training_data": training_data if isinstance(training_data, str) else json.dumps(training_data),
        "gs2pose.training_command": training_command,
    }


def export_onnx(model: PoseUnet, path: Path, size: int, meta: dict[str, str], opset: int = 17) -> None:
    """Writes `model` for batch 1 at input `size`, inputs `image` and
    `obj_index`, outputs `nocs` and `confidence`, with `meta` as metadata.
    Weights stay f32: the models trained here are a few MB, and ONNX
    Runtime's CPU kernels would upcast f16 weights anyway."""
    model.eval()
    image = torch.zeros(1, 4, size, size)
    obj_index = torch.zeros(1, dtype=torch.int64)
    torch.onnx.export(model, (image, obj_index), str(path), input_names=["image", "obj_index"],
                      output_names=["nocs", "confidence"], opset_version=opset, dynamo=False)
    proto = onnx.load(str(path))
    onnx.helper.set_model_props(proto, meta)
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))


def export_checkpoint(checkpoint: Path, out: Path, allow_unknown_provenance: bool = False) -> None:
    """The ONNX file of a checkpoint written by `train.py`. MissingProvenance
    when the checkpoint does not say what it was trained on, unless
    `allow_unknown_provenance` (the keys then say "unknown")."""
    saved = torch.load(checkpoint, map_location="cpu", weights_only=False)
    config = saved["config"]
    missing = [key for key in PROVENANCE_KEYS if key not in config]
    if missing and not allow_unknown_provenance:
        raise MissingProvenance(
            f"{checkpoint}: the checkpoint's config has no {' and no '.join(missing)}, so the export could not say what the net "
            f"was trained on; retrain with this train.py, or pass --allow-unknown-provenance to write \"{UNKNOWN}\"")
    provenance = {key: config.get(key, UNKNOWN) for key in PROVENANCE_KEYS}
    model = PoseUnet(len(config["object_ids"]), depth=config["depth"], width=config["width"])
    model.load_state_dict(saved["state_dict"])
    boxes = {int(k): v for k, v in config["boxes"].items()}
    export_onnx(model, out, config["size"], metadata(config["size"], config["object_ids"], boxes, config["crop_scale"], **provenance))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, required=True, help="a checkpoint of train.py (<out>.pt)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--allow-unknown-provenance", action="store_true",
                        help="export a checkpoint that lacks training_data or training_command, writing \"unknown\"")
    args = parser.parse_args()
    try:
        export_checkpoint(args.checkpoint, args.out, args.allow_unknown_provenance)
    except MissingProvenance as error:
        parser.error(str(error))
    print(f"{args.out}: {args.out.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
