"""Training crops on disk: a folder with `samples.csv` (header
`rgb,mask,nocs,obj_id`, paths relative to the folder) of square crops at the
net's input size: RGB (8-bit sRGB PNG), mask (8-bit PNG, non-zero = object),
NOCS target (8-bit RGB PNG, value/255 = normalised object coordinate, 0 off
the visible object) and the BOP object id. The mask is the net's input
only: synthetic crops get a noisy one, so the loss is taken where the NOCS
target is non-zero. Extra columns (`gs2pose nocs-data` adds `visib_fract`)
are ignored. The crops are small, so all of them are decoded once, up front.
Crops an integer factor larger than the input size are box-filtered down
to it (the NOCS target averaged over its support only, so the object's
edge does not blend with the zero outside), which lets one set of crops
train nets of several input sizes."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from torch.utils.data import Dataset

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def network_input(rgb: torch.Tensor, mask: torch.Tensor, mean=IMAGENET_MEAN, std=IMAGENET_STD) -> torch.Tensor:
    """[3,S,S] sRGB in [0,1] and [1,S,S] mask → the [4,S,S] input the Rust
    `PoseNet` builds the same way (normalised RGB, then the mask)."""
    mean_t = torch.tensor(mean).view(3, 1, 1)
    std_t = torch.tensor(std).view(3, 1, 1)
    return torch.cat([(rgb - mean_t) / std_t, mask], dim=0)


def jitter_colour(rgb: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """A random gain per channel (±20 %), brightness offset (±0.1) and pixel
    noise (σ 0.02) on [3,S,S] sRGB: the synthetic crops' shading is cleaner
    than a real camera's."""
    gain = 1.0 + 0.2 * (2.0 * torch.rand(3, 1, 1, generator=generator) - 1.0)
    offset = 0.1 * (2.0 * torch.rand(1, generator=generator) - 1.0)
    noise = 0.02 * torch.randn(rgb.shape, generator=generator)
    return (rgb * gain + offset + noise).clamp(0.0, 1.0)


def box_downsample(rgb, mask, nocs, support, factor: int):
    """[C,S,S] crops → [C,S/factor,S/factor]: colours averaged, mask and
    support kept where they cover at least half of a block, the NOCS target
    averaged over the support pixels of its block (0 where none is kept)."""
    def pool(x):
        return F.avg_pool2d(x.unsqueeze(0), factor).squeeze(0)
    support_share = pool(support)
    nocs_mean = pool(nocs * support) / support_share.clamp(min=1e-6)
    kept = (support_share >= 0.5).float()
    return pool(rgb), (pool(mask) >= 0.5).float(), nocs_mean * kept, kept


class NocsCrops(Dataset):
    """Items: (image [4,S,S], obj_index, NOCS target [3,S,S], loss mask
    [1,S,S] = the target's support); `augment` jitters the colours of every
    item drawn."""

    def __init__(self, root: Path, object_ids: list[int], size: int, augment: bool = False):
        self.root = Path(root)
        self.size = size
        self.augment = augment
        self.index_of = {obj_id: i for i, obj_id in enumerate(object_ids)}
        with open(self.root / "samples.csv", newline="") as f:
            self.rows = list(csv.DictReader(f))
        for n, row in enumerate(self.rows, start=2):
            missing = {"rgb", "mask", "nocs", "obj_id"} - row.keys()
            if missing:
                raise ValueError(f"{self.root / 'samples.csv'}: line {n} lacks {sorted(missing)}")
            if int(row["obj_id"]) not in self.index_of:
                raise ValueError(f"{self.root / 'samples.csv'}: line {n}: object {row['obj_id']} is not in {object_ids}")
        self.items = [self._load(row) for row in self.rows]

    def __len__(self) -> int:
        return len(self.rows)

    def _read(self, name: str, mode: str) -> torch.Tensor:
        path = self.root / name
        image = Image.open(path).convert(mode)
        width, height = image.size
        if width != height or width % self.size != 0:
            raise ValueError(f"{path}: {width}x{height}, expected {self.size}x{self.size} or a multiple of it")
        array = np.asarray(image, dtype=np.float32) / 255.0
        return torch.from_numpy(array if array.ndim == 3 else array[..., None]).permute(2, 0, 1)

    def _load(self, row: dict[str, str]):
        rgb = self._read(row["rgb"], "RGB")
        mask = (self._read(row["mask"], "L") > 0).float()
        nocs = self._read(row["nocs"], "RGB")
        support = (nocs.amax(dim=0, keepdim=True) > 0).float()
        factor = rgb.shape[-1] // self.size
        if factor > 1:
            rgb, mask, nocs, support = box_downsample(rgb, mask, nocs, support, factor)
        return rgb, torch.tensor(self.index_of[int(row["obj_id"])]), nocs, mask, support

    def __getitem__(self, i: int):
        rgb, obj_index, nocs, mask, support = self.items[i]
        if self.augment:
            rgb = jitter_colour(rgb)
        return network_input(rgb, mask), obj_index, nocs, support
