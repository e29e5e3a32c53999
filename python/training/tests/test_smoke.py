"""Smoke test: a few training steps on random tensors lower the loss, and the
export carries the contract `crates/coarse` reads: onnxruntime runs it here,
and where the `gs2pose` module is installed (as `scripts/test.sh` does), its
`PoseNet`, i.e. `crates/coarse`, loads it and predicts what torch does. The
provenance (`manifest.json` of the crops → checkpoint → ONNX metadata)
survives the trip, and a checkpoint without it is not exported silently.

python3 -m pytest python/training/tests   (or: python3 python/training/tests/test_smoke.py)
"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnxruntime
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gs2pose_training.dataset import network_input  # noqa: E402
from gs2pose_training.export import MissingProvenance, export_checkpoint, export_onnx, metadata  # noqa: E402
from gs2pose_training.model import PoseUnet, masked_l1  # noqa: E402
from gs2pose_training.train import save_checkpoint, train_steps, training_command, training_data, training_set  # noqa: E402

SIZE = 64
BOXES = {1: ([-0.04] * 3, [0.04] * 3), 5: ([-0.1] * 3, [0.1] * 3)}
NO_PROVENANCE = {"training_data": "unknown", "training_command": "unknown"}


def random_batches(count: int = 2, batch: int = 8):
    gen = torch.Generator().manual_seed(0)
    out = []
    for _ in range(count):
        image = torch.randn(batch, 4, SIZE, SIZE, generator=gen)
        obj_index = torch.randint(0, 2, (batch,), generator=gen)
        target = torch.rand(batch, 3, SIZE, SIZE, generator=gen)
        mask = (torch.rand(batch, 1, SIZE, SIZE, generator=gen) > 0.5).float()
        out.append((image, obj_index, target, mask))
    return out


def write_crops(folder: Path, obj_ids: list[int], nocs: int) -> None:
    """A `gs2pose nocs-data` folder of tiny crops, one per id."""
    from PIL import Image

    for sub in ("rgb", "mask", "nocs"):
        (folder / sub).mkdir(parents=True)
    lines = ["rgb,mask,nocs,obj_id,visib_fract"]
    for n, obj_id in enumerate(obj_ids):
        name = f"{n:06}.png"
        Image.new("RGB", (SIZE, SIZE), (n, 2 * n, 3 * n)).save(folder / "rgb" / name)
        Image.new("L", (SIZE, SIZE), 255).save(folder / "mask" / name)
        Image.new("RGB", (SIZE, SIZE), (nocs, nocs, n)).save(folder / "nocs" / name)
        lines.append(f"rgb/{name},mask/{name},nocs/{name},{obj_id},1.0")
    (folder / "samples.csv").write_text("\n".join(lines) + "\n")


def test_folders_are_drawn_from_together_as_often_as_repeat_says():
    with tempfile.TemporaryDirectory() as tmp:
        synthetic, real = Path(tmp) / "synthetic", Path(tmp) / "real"
        write_crops(synthetic, [1, 5, 5], nocs=10)
        write_crops(real, [5, 1], nocs=200)
        assert len(training_set([synthetic, real], None, [1, 5], SIZE)) == 5
        both = training_set([synthetic, real], [1, 3], [1, 5], SIZE)
        assert len(both) == 3 + 3 * 2
        # Items 3.. are the real crops, three times over (the colours are jittered on each draw, the targets are not).
        targets = [both[i][2][:, 0, 0] for i in range(len(both))]
        assert [round(float(t[0]) * 255) for t in targets] == [10] * 3 + [200] * 6
        assert [round(float(t[2]) * 255) for t in targets] == [0, 1, 2] + [0, 1] * 3
        assert [int(both[i][1]) for i in range(3, 9)] == [1, 0] * 3
        for repeat in ([1], [1, 0]):
            try:
                training_set([synthetic, real], repeat, [1, 5], SIZE)
            except SystemExit as error:
                assert "--repeat" in str(error)
            else:
                raise AssertionError(f"--repeat {repeat} accepted")


def test_training_lowers_the_loss_and_the_export_runs():
    torch.manual_seed(0)
    model = PoseUnet(num_objects=2, depth=18, width=16)
    batches = random_batches()
    nocs, confidence = model(batches[0][0], batches[0][1])
    assert nocs.shape == (8, 3, SIZE, SIZE) and confidence.shape == (8, 1, SIZE, SIZE)
    losses = train_steps(model, batches, steps=6, lr=0.05)
    assert losses[-1] < losses[0], losses

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pose_unet.onnx"
        meta = metadata(SIZE, [1, 5], BOXES, crop_scale=1.2, **NO_PROVENANCE)
        export_onnx(model, path, SIZE, meta)
        session = onnxruntime.InferenceSession(str(path))
        stored = session.get_modelmeta().custom_metadata_map
        assert stored == meta
        assert json.loads(stored["gs2pose.object_ids"]) == [1, 5]
        image = batches[0][0][:1]
        for index in (0, 1):
            onnx_nocs, onnx_conf = session.run(["nocs", "confidence"], {"image": image.numpy(), "obj_index": np.array([index], dtype=np.int64)})
            with torch.no_grad():
                torch_nocs, _ = model.eval()(image, torch.tensor([index]))
            assert onnx_nocs.shape == (1, 3, SIZE, SIZE) and onnx_conf.shape == (1, 1, SIZE, SIZE)
            assert np.abs(onnx_nocs - torch_nocs.numpy()).max() < 1e-4


def test_the_rust_posenet_predicts_what_torch_does():
    """Crop, normalisation, channel order and head choice of `crates/coarse`
    against the torch model the export came from: with `crop_scale` 1 and
    the box the whole S×S frame, the crop is the frame itself."""
    gs2pose = pytest.importorskip("gs2pose")
    torch.manual_seed(1)
    model = PoseUnet(num_objects=2, depth=18, width=16)
    train_steps(model, random_batches(count=1), steps=3, lr=0.05)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)
    mask = np.zeros((SIZE, SIZE), dtype=bool)
    mask[8:50, 12:60] = True
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pose_unet.onnx"
        export_onnx(model, path, SIZE, metadata(SIZE, [1, 5], BOXES, crop_scale=1.0, **NO_PROVENANCE))
        net = gs2pose.PoseNet.load(path)
        assert net.object_ids == [1, 5] and net.input_size == SIZE
        image = network_input(torch.from_numpy(rgb).permute(2, 0, 1).float() / 255, torch.from_numpy(mask).float()[None])
        predicted = []
        for index, obj_id in enumerate([1, 5]):
            got = net.predict(rgb, mask, obj_id=obj_id, bbox=(0, 0, SIZE, SIZE))
            predicted.append(got["nocs"])
            with torch.no_grad():
                nocs, confidence = model.eval()(image[None], torch.tensor([index]))
            assert got["crop_to_frame"] == (0.0, 0.0, 1.0)
            np.testing.assert_array_equal(got["mask"], mask)
            assert got["nocs"].shape == (SIZE, SIZE, 3) and got["nocs"].dtype == np.float32
            np.testing.assert_allclose(got["nocs"], nocs[0].permute(1, 2, 0).numpy(), atol=1e-4)
            np.testing.assert_allclose(got["confidence"], confidence[0, 0].numpy(), atol=1e-4)
        # The heads answer differently, so matching torch means the right head was picked.
        assert np.abs(predicted[0] - predicted[1]).max() > 1e-2
        with pytest.raises(ValueError, match="2"):
            net.predict(rgb, mask, obj_id=2)


def trained_checkpoint(tmp: Path, with_provenance: bool) -> Path:
    """A checkpoint as `train.py` writes it, after a few steps on two crop
    folders: one with a `nocs-data` manifest, one without."""
    synthetic, handmade = tmp / "synthetic", tmp / "handmade"
    write_crops(synthetic, [1, 5, 5], nocs=10)
    write_crops(handmade, [1], nocs=200)
    manifest = {"source": "models", "models_dir": "/lmo/models", "object_ids": [1, 5], "samples": {"1": 1, "5": 2}, "total_samples": 3,
                "seed": 7, "randomisation": {"enabled": True, "strength": 1.0, "background": "random"}, "command": "gs2pose nocs-data ..."}
    (synthetic / "manifest.json").write_text(json.dumps(manifest))
    folders, repeat = [synthetic, handmade], [1, 2]
    data = training_set(folders, repeat, [1, 5], SIZE)
    torch.manual_seed(0)
    model = PoseUnet(num_objects=2, depth=18, width=16)
    train_steps(model, random_batches(count=1), steps=1, lr=0.05)
    config = {"object_ids": [1, 5], "size": SIZE, "depth": 18, "width": 16, "crop_scale": 1.2, "boxes": BOXES}
    if with_provenance:
        argv = ["--data", str(synthetic), str(handmade), "--repeat", "1", "2", "--objects", "1,5", "--out", "a net.onnx"]
        config |= {"training_data": training_data(folders, repeat, data, [1, 5]), "training_command": training_command(argv)}
    checkpoint = tmp / "pose_unet.onnx.pt"
    save_checkpoint(checkpoint, config, model, step=1, loss=0.0)
    return checkpoint


def test_the_export_carries_the_training_data_and_command_of_the_checkpoint():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        checkpoint = trained_checkpoint(tmp, with_provenance=True)
        out = tmp / "pose_unet.onnx"
        export_checkpoint(checkpoint, out)
        stored = onnxruntime.InferenceSession(str(out)).get_modelmeta().custom_metadata_map
        data = json.loads(stored["gs2pose.training_data"])
        assert [d["source"] for d in data["data"]] == ["models", "unknown"]
        assert data["data"][0]["seed"] == 7 and data["data"][0]["path"] == str(tmp / "synthetic")
        assert data["data"][1] == {"source": "unknown", "path": str(tmp / "handmade")}
        # Distinct crops: 3 + 1, not the 3 + 2·1 an epoch draws.
        assert (data["crops_used"], data["crops_used_per_folder"], data["object_ids"]) == (4, [3, 1], [1, 5])
        assert stored["gs2pose.training_command"] == (
            f"python -m gs2pose_training.train --data {tmp / 'synthetic'} {tmp / 'handmade'} --repeat 1 2 --objects 1,5 --out 'a net.onnx'")


def test_the_export_refuses_a_checkpoint_without_provenance_unless_allowed():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        checkpoint = trained_checkpoint(tmp, with_provenance=False)
        out = tmp / "pose_unet.onnx"
        with pytest.raises(MissingProvenance) as refused:
            export_checkpoint(checkpoint, out)
        assert str(checkpoint) in str(refused.value) and "training_data" in str(refused.value), refused.value
        assert "--allow-unknown-provenance" in str(refused.value)
        assert not out.exists()
        export_checkpoint(checkpoint, out, allow_unknown_provenance=True)
        stored = onnxruntime.InferenceSession(str(out)).get_modelmeta().custom_metadata_map
        assert (stored["gs2pose.training_data"], stored["gs2pose.training_command"]) == ("unknown", "unknown")


def test_training_on_real_frames_warns_at_the_start(tmp_path, monkeypatch, capsys):
    """A `--data` folder of crops of real annotated frames (`"source":
    "dataset"`) is named on stderr, before the first step, with the count of
    its frames; a folder of model crops beside it is not."""
    from gs2pose_training import train

    synthetic, real = tmp_path / "synthetic", tmp_path / "real"
    write_crops(synthetic, [1, 5], nocs=10)
    write_crops(real, [5, 1], nocs=200)
    (synthetic / "manifest.json").write_text(json.dumps({"source": "models", "object_ids": [1, 5]}))
    frames = [{"scene_id": 2, "im_id": i} for i in (3, 4, 9)]
    (real / "manifest.json").write_text(json.dumps({"source": "dataset", "dataset_dir": "/bop/lmo", "split": "test", "frames_used": frames}))
    info = {str(i): {"min_x": -40, "min_y": -40, "min_z": -40, "size_x": 80, "size_y": 80, "size_z": 80} for i in (1, 5)}
    (tmp_path / "models_info.json").write_text(json.dumps(info))
    argv = ["--data", str(synthetic), str(real), "--objects", "1,5", "--boxes", str(tmp_path / "models_info.json"),
            "--out", str(tmp_path / "net.onnx"), "--steps", "1", "--batch", "2", "--width", "8", "--device", "cpu"]
    monkeypatch.setattr(sys, "argv", ["train.py", *argv])
    before_steps = []
    loss_of = train.loss_of

    def first_seeing_stderr(*args):
        before_steps.append(capsys.readouterr().err)
        return loss_of(*args)

    monkeypatch.setattr(train, "loss_of", first_seeing_stderr)
    train.main()
    err = before_steps[0]
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1, err
    assert warnings[0].startswith(f"warning: {real}: crops of 3 real annotated frames (/bop/lmo, test)"), warnings[0]
    assert "must not be scored on them" in warnings[0]
    # Without a dataset manifest, nothing is said.
    train.warn_of_real_frames([{"source": "models", "path": str(synthetic)}, {"source": "unknown", "path": str(real)}])
    assert capsys.readouterr().err == ""


def test_masked_l1_ignores_pixels_outside_the_mask():
    nocs = torch.zeros(1, 3, 4, 4)
    target = torch.ones(1, 3, 4, 4)
    mask = torch.zeros(1, 1, 4, 4)
    mask[..., :2, :] = 1
    target[..., 2:, :] = 100.0  # outside the mask: must not count
    assert masked_l1(nocs, target, mask).item() == 1.0


if __name__ == "__main__":
    test_folders_are_drawn_from_together_as_often_as_repeat_says()
    test_training_lowers_the_loss_and_the_export_runs()
    test_the_rust_posenet_predicts_what_torch_does()
    test_the_export_carries_the_training_data_and_command_of_the_checkpoint()
    test_the_export_refuses_a_checkpoint_without_provenance_unless_allowed()
    test_masked_l1_ignores_pixels_outside_the_mask()
    print("ok")


def test_crops_twice_the_input_size_are_box_filtered_down_with_the_nocs_averaged_on_its_support(tmp_path):
    from PIL import Image

    from gs2pose_training.dataset import NocsCrops

    for sub in ("rgb", "mask", "nocs"):
        (tmp_path / sub).mkdir()
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[:2, :2] = 200  # the top-left block averages to 200, the one right of it to 50
    rgb[0, 2] = 200
    nocs = np.zeros((4, 4, 3), np.uint8)
    nocs[0, 0], nocs[0, 1], nocs[1, 0] = 30, 60, 90  # three of four support pixels: kept, mean 60
    nocs[2, 2] = 255  # one of four: the block is off the support
    mask = np.zeros((4, 4), np.uint8)
    mask[:2, :] = 255
    mask[2:, 0] = 255  # half of the bottom-left block
    Image.fromarray(rgb).save(tmp_path / "rgb" / "0.png")
    Image.fromarray(mask).save(tmp_path / "mask" / "0.png")
    Image.fromarray(nocs).save(tmp_path / "nocs" / "0.png")
    (tmp_path / "samples.csv").write_text("rgb,mask,nocs,obj_id\nrgb/0.png,mask/0.png,nocs/0.png,1\n")
    image, _, target, support = NocsCrops(tmp_path, [1], size=2)[0]
    assert image.shape == (4, 2, 2) and target.shape == (3, 2, 2)
    assert image[3].tolist() == [[1.0, 1.0], [1.0, 0.0]], "the mask kept where it covers half a block or more"
    raw = network_input(torch.full((3, 2, 2), 0.0), torch.zeros(1, 2, 2))[:3]
    rgb_back = image[:3] - raw  # undo the normalisation's offset, then its scale
    rgb_back = rgb_back * torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
    assert torch.allclose(rgb_back[:, 0, 0], torch.full((3,), 200 / 255), atol=1e-5)
    assert torch.allclose(rgb_back[:, 0, 1], torch.full((3,), 50 / 255), atol=1e-5)
    assert support[0].tolist() == [[1.0, 0.0], [0.0, 0.0]]
    assert torch.allclose(target[:, 0, 0], torch.full((3,), 60 / 255), atol=1e-6)
    assert target[:, 1, 1].abs().max() == 0.0, "a block off the support has no target"
    with pytest.raises(ValueError, match="expected 3x3 or a multiple"):
        NocsCrops(tmp_path, [1], size=3)
