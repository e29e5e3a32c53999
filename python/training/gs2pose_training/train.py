"""Trains Pose-Unet on folders of NOCS crops (see `dataset.py`, written by
`gs2pose nocs-data`) and exports it to ONNX.

Several `--data` folders are drawn from together; `--repeat` lists how many
times each one counts per epoch (e.g. a few hundred real crops next to
thousands of synthetic ones: `--data synth real --repeat 1 4`).

The reference settings are SGD lr 5e-4, momentum 0.9, weight decay 1e-4,
batch 8 (`--optimizer sgd --lr 5e-4 --batch 8`). With a CPU budget of under
an hour Adam at 1e-3 learns far more per step, so it is the default; the
learning rate follows a cosine over the run (over `--steps`, or over
`--minutes` when a time budget is given). A checkpoint (`<out>.pt`) is
written every `--checkpoint-every` steps and at the end, so an interrupted
run still leaves a model that `python -m gs2pose_training.export` turns
into ONNX.

The checkpoint, and so the ONNX export, records what the net learned from:
`training_data` (the `manifest.json` that `gs2pose nocs-data` wrote in
each `--data` folder, or `{"source": "unknown", "path": ...}` where there
is none, the crops used and the object ids) and `training_command`. A
folder whose manifest says `"source": "dataset"` (crops of real annotated
frames) is named on stderr at the start, with the count of its frames: the
net must not be scored on them.

python -m gs2pose_training.train --data DIR [DIR ...] --objects 1,5,6 --boxes models_info.json --out pose_unet.onnx
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import shlex
import sys
import time
from pathlib import Path

import torch
from torch.utils.data import ConcatDataset, DataLoader

from .dataset import NocsCrops
from .export import export_checkpoint
from .model import PoseUnet, confidence_loss, masked_l1


def make_optimizer(model: PoseUnet, name: str, lr: float) -> torch.optim.Optimizer:
    if name == "sgd":
        return torch.optim.SGD(model.parameters(), lr=lr, momentum=0.9, weight_decay=1e-4)
    if name == "adam":
        return torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    raise ValueError(f"optimizer must be sgd or adam, got {name!r}")


def loss_of(model: PoseUnet, batch, device: str) -> torch.Tensor:
    image, obj_index, target, mask = (t.to(device) for t in batch)
    nocs, confidence = model(image, obj_index)
    return masked_l1(nocs, target, mask) + 0.1 * confidence_loss(confidence, nocs, target, mask)


def train_steps(model: PoseUnet, batches, steps: int, device: str = "cpu", lr: float = 5e-4, optimizer: str = "sgd") -> list[float]:
    """Runs `steps` optimizer steps over `batches` (cycled) at a constant
    learning rate; returns the losses."""
    opt = make_optimizer(model, optimizer, lr)
    model.to(device).train()
    losses = []
    while len(losses) < steps:
        for batch in batches:
            loss = loss_of(model, batch, device)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
            if len(losses) == steps:
                break
    return losses


def cycle(loader):
    """The loader's batches, epoch after epoch (reshuffled each time)."""
    while True:
        yield from loader


def boxes_from_models_info(path: Path, object_ids: list[int]) -> dict[int, tuple[list[float], list[float]]]:
    """BOP `models_info.json` (millimetres) → NOCS boxes in metres."""
    info = json.loads(Path(path).read_text())
    boxes = {}
    for obj_id in object_ids:
        entry = info[str(obj_id)]
        lo = [entry[f"min_{a}"] / 1000.0 for a in "xyz"]
        hi = [lo[i] + entry[f"size_{a}"] / 1000.0 for i, a in enumerate("xyz")]
        boxes[obj_id] = (lo, hi)
    return boxes


def training_set(folders: list[Path], repeat: list[int] | None, object_ids: list[int], size: int) -> ConcatDataset:
    """The crops of every folder, each folder `repeat[i]` times over."""
    repeat = repeat or [1] * len(folders)
    if len(repeat) != len(folders) or min(repeat) < 1:
        raise SystemExit(f"--repeat needs one count ≥ 1 per --data folder, got {repeat} for {len(folders)} folders")
    parts = []
    for folder, times in zip(folders, repeat):
        crops = NocsCrops(folder, object_ids, size, augment=True)
        parts.extend([crops] * times)
    return ConcatDataset(parts)


def data_manifest(folder: Path) -> dict:
    """`folder/manifest.json` with the folder's path added; a folder without
    one (crops made by hand, or before `nocs-data` wrote manifests) is
    recorded as of unknown source rather than refused."""
    path = Path(folder) / "manifest.json"
    if not path.is_file():
        return {"source": "unknown", "path": str(folder)}
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise SystemExit(f"{path}: cannot read the crops' manifest: {error}") from error
    if not isinstance(manifest, dict):
        raise SystemExit(f"{path}: the crops' manifest is not a JSON object")
    return {**manifest, "path": str(folder)}


def training_data(folders: list[Path], repeat: list[int] | None, data: ConcatDataset, object_ids: list[int]) -> dict:
    """What the net learns from, for the checkpoint's config and the ONNX
    key `gs2pose.training_data`: each folder's manifest and the crops of it
    used (`data` is `training_set` of the same folders and `repeat`)."""
    repeat = repeat or [1] * len(folders)
    firsts = itertools.accumulate([0] + repeat[:-1])
    used = [len(data.datasets[i]) for i in firsts]
    return {
        "data": [data_manifest(folder) for folder in folders],
        "crops_used": sum(used),
        "crops_used_per_folder": used,
        "repeat": repeat,
        "object_ids": list(object_ids),
    }


def warn_of_real_frames(manifests: list[dict]) -> None:
    """On stderr, before any step: each folder whose manifest says
    `"source": "dataset"` holds crops of real annotated frames, and a score
    of the net on any of them would be a score on its training data."""
    for manifest in manifests:
        if manifest.get("source") != "dataset":
            continue
        frames = len(manifest.get("frames_used") or [])
        origin = ", ".join(str(manifest[key]) for key in ("dataset_dir", "split") if manifest.get(key) is not None)
        print(f"warning: {manifest['path']}: crops of {frames} real annotated frames"
              f"{f' ({origin})' if origin else ''}, its manifest.json's frames_used: the net will have seen them"
              " and must not be scored on them", file=sys.stderr, flush=True)


def training_command(argv: list[str]) -> str:
    """The command line of this module with the arguments `argv`, quoted
    so that a shell runs it again."""
    return shlex.join(["python", "-m", "gs2pose_training.train", *argv])


def save_checkpoint(path: Path, config: dict, model: PoseUnet, step: int, loss: float) -> None:
    torch.save({"config": config, "state_dict": model.state_dict(), "step": step, "loss": loss}, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="folders of crops with a samples.csv each")
    parser.add_argument("--repeat", type=int, nargs="+", default=None,
                        help="times each --data folder counts per epoch (default 1 each)")
    parser.add_argument("--objects", required=True, help="comma-separated BOP object ids")
    parser.add_argument("--boxes", type=Path, required=True, help="BOP models_info.json giving each object's NOCS box")
    parser.add_argument("--out", type=Path, required=True, help="the ONNX file; the checkpoint goes next to it as <out>.pt")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--depth", type=int, default=18, choices=[18, 34, 50])
    parser.add_argument("--width", type=int, default=32, help="channels of the MFEM levels and the decoder")
    parser.add_argument("--crop-scale", type=float, default=1.2, help="crop side / larger side of the object box, as the crops were made")
    parser.add_argument("--steps", type=int, default=20000, help="most optimizer steps")
    parser.add_argument("--minutes", type=float, default=None, help="wall-time budget; the run stops (and exports) when it is spent")
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--optimizer", default="adam", choices=["adam", "sgd"])
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--checkpoint-every", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    object_ids = [int(s) for s in args.objects.split(",")]
    data = training_set(args.data, args.repeat, object_ids, args.size)
    loader = DataLoader(data, batch_size=args.batch, shuffle=True, drop_last=True, num_workers=0)
    model = PoseUnet(len(object_ids), depth=args.depth, width=args.width).to(args.device).train()
    optimizer = make_optimizer(model, args.optimizer, args.lr)
    config = {"object_ids": object_ids, "size": args.size, "depth": args.depth, "width": args.width, "crop_scale": args.crop_scale,
              "boxes": boxes_from_models_info(args.boxes, object_ids),
              "training_data": training_data(args.data, args.repeat, data, object_ids),
              "training_command": training_command(sys.argv[1:])}
    warn_of_real_frames(config["training_data"]["data"])
    checkpoint = args.out.with_suffix(args.out.suffix + ".pt")

    def save(step: int, recent: float) -> None:
        save_checkpoint(checkpoint, config, model, step, recent)

    start = time.monotonic()
    budget_s = None if args.minutes is None else 60.0 * args.minutes
    step, window = 0, []
    for batch in cycle(loader):
        elapsed = time.monotonic() - start
        progress = step / args.steps if budget_s is None else max(step / args.steps, elapsed / budget_s)
        if progress >= 1.0:
            break
        for group in optimizer.param_groups:
            group["lr"] = args.lr * 0.5 * (1.0 + math.cos(math.pi * progress))
        loss = loss_of(model, batch, args.device)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        window.append(loss.item())
        if step % args.checkpoint_every == 0:
            recent = sum(window) / len(window)
            print(f"step {step} loss {recent:.4f} lr {optimizer.param_groups[0]['lr']:.2e} {elapsed / 60:.1f} min", flush=True)
            save(step, recent)
            window = []
    save(step, sum(window) / len(window) if window else float("nan"))
    print(f"stopped after {step} steps, {(time.monotonic() - start) / 60:.1f} min; checkpoint {checkpoint}", flush=True)
    export_checkpoint(checkpoint, args.out)


if __name__ == "__main__":
    main()
