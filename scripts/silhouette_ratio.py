#!/usr/bin/env python3
"""How many pixels a 3DGS model's silhouette covers at the ground-truth pose,
as a share of its BOP mesh's, on the frames of one BOP scene.

The silhouette is `alpha > 0.5` of `gs2pose render`; the mesh's is the
`mask/` that `gs2pose masks` writes (the full, unoccluded mask). `--scales`
renders each frame with its intrinsics and size multiplied by k, and the area
is divided by k², so a model whose edges do not depend on the pixel gives the
same ratio at every k. The pose fits (`align`, `realign`) take the
silhouette's size for a depth cue: a ratio of 0.97 puts the object about
1.5 % too near.

    target/release/gs2pose masks --dataset DATASET      # once, writes mask/
    python3 scripts/silhouette_ratio.py --dataset DATASET --scene 2 \
        --models assets/models/lmo --objects 1,5,6,8,9,10,11,12 --every 4

Needs numpy and pillow. Prints a line per instance and the median per object.
"""

import argparse
import json
import pathlib
import subprocess
import tempfile

import numpy as np
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parent.parent


def silhouette_area(binary, model, K, size, pose, window, k, out):
    """Pixels of alpha > 0.5 in `window` (x0, y0, x1, y1 in frame pixels) at scale k, over k²."""
    x0, y0, x1, y1 = (int(v * k) for v in window)
    w, h = (int(v * k) for v in size)
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    # Pixel centres at integer coordinates: scaling the image by k moves cx to (cx + 0.5)·k − 0.5.
    intrinsics = f"{K[0][0] * k} {K[1][1] * k} {(K[0][2] + 0.5) * k - 0.5} {(K[1][2] + 0.5) * k - 0.5}"
    subprocess.run(
        [str(binary), "render", "--model", str(model), "--K", intrinsics, "--size", f"{w}x{h}",
         "--cam-from-obj", pose, "--crop", f"{x0},{y0},{x1 - x0},{y1 - y0}", "--out", str(out)],
        check=True, capture_output=True)
    alpha = np.asarray(Image.open(f"{out}_alpha.png"), dtype=np.float64) / 255.0
    return (alpha > 0.5).sum() / (k * k)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", type=pathlib.Path, required=True, help="BOP dataset with mask/ written by gs2pose masks")
    parser.add_argument("--split", default="test")
    parser.add_argument("--scene", type=int, required=True)
    parser.add_argument("--models", type=pathlib.Path, required=True, help="folder of obj_NNNNNN.ply (millimetres)")
    parser.add_argument("--objects", required=True, help="comma list of object ids")
    parser.add_argument("--every", type=int, default=4, help="use every k-th frame")
    parser.add_argument("--scales", default="1", help="comma list of resolution scales k")
    parser.add_argument("--binary", type=pathlib.Path, default=ROOT / "target/release/gs2pose")
    args = parser.parse_args()

    scene = args.dataset / args.split / f"{args.scene:06d}"
    gt = json.loads((scene / "scene_gt.json").read_text())
    cameras = json.loads((scene / "scene_camera.json").read_text())
    objects = {int(o) for o in args.objects.split(",")}
    scales = [float(s) for s in args.scales.split(",")]
    ratios = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "render"
        for im_id in sorted(gt, key=int)[:: args.every]:
            K = np.array(cameras[im_id]["cam_K"]).reshape(3, 3).tolist()
            for inst, g in enumerate(gt[im_id]):
                if g["obj_id"] not in objects:
                    continue
                mesh = np.asarray(Image.open(scene / "mask" / f"{int(im_id):06d}_{inst:06d}.png")) > 127
                if mesh.sum() < 200:
                    continue
                ys, xs = np.nonzero(mesh)
                size = (mesh.shape[1], mesh.shape[0])
                window = (xs.min() - 20, ys.min() - 20, xs.max() + 21, ys.max() + 21)
                pose = " ".join(str(v) for v in g["cam_R_m2c"] + g["cam_t_m2c"])
                model = args.models / f"obj_{g['obj_id']:06d}.ply"
                row = [silhouette_area(args.binary, model, K, size, pose, window, k, out) / mesh.sum() for k in scales]
                ratios.setdefault(g["obj_id"], []).append(row)
                print(f"image {im_id} obj {g['obj_id']}: " + " ".join(f"{r:.3f}" for r in row), flush=True)
    print("median area ratio (3DGS / mesh) at scales " + ", ".join(map(str, scales)))
    for obj_id, rows in sorted(ratios.items()):
        median = np.median(np.array(rows), axis=0)
        print(f"obj {obj_id} ({len(rows)} instances): " + " ".join(f"{v:.3f}" for v in median))


if __name__ == "__main__":
    main()
