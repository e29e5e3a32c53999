"""ONNX export with the metadata `crates/coarse/src/posenet.rs` reads (keys
and meanings documented there; kept in sync by hand).

python -m gs2pose_training.export --checkpoint pose_unet.onnx.pt --out pose_unet.onnx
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


def metadata(size: int, object_ids: list[int], nocs_boxes_m: dict[int, tuple[list[float], list[float]]], crop_scale: float,
             mean=IMAGENET_MEAN, std=IMAGENET_STD) -> dict[str, str]:
    return {
        "gs2pose.format": FORMAT_VERSION,
        "gs2pose.input_size": str(size),
        "gs2pose.object_ids": json.dumps(list(object_ids)),
        "gs2pose.rgb_mean": json.dumps(list(mean)),
        "gs2pose.rgb_std": json.dumps(list(std)),
        "gs2pose.crop_scale": repr(float(crop_scale)),
        "gs2pose.nocs_boxes_m": json.dumps({str(k): [list(lo), list(hi)] for k, (lo, hi) in nocs_boxes_m.items()}),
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


def export_checkpoint(checkpoint: Path, out: Path) -> None:
    """The ONNX file of a checkpoint written by `train.py`."""
    saved = torch.load(checkpoint, map_location="cpu", weights_only=False)
    config = saved["config"]
    model = PoseUnet(len(config["object_ids"]), depth=config["depth"], width=config["width"])
    model.load_state_dict(saved["state_dict"])
    boxes = {int(k): v for k, v in config["boxes"].items()}
    export_onnx(model, out, config["size"], metadata(config["size"], config["object_ids"], boxes, config["crop_scale"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, required=True, help="a checkpoint of train.py (<out>.pt)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    export_checkpoint(args.checkpoint, args.out)
    print(f"{args.out}: {args.out.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
