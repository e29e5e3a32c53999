"""Bad input raises ValueError naming the argument; nothing is converted
silently."""

import numpy as np
import pytest

import gs2pose

K = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])
POSE = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2], [0, 0, 0, 1]])


def model_arrays(n=2, k=1):
    return dict(
        means=np.zeros((n, 3), np.float32),
        log_scales=np.full((n, 3), -3.0, np.float32),
        rotations=np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)),
        opacity_logits=np.zeros(n, np.float32),
        sh=np.zeros((n, k, 3), np.float32),
    )


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("means", np.zeros((2, 3)), r"means must be a float32 numpy array of shape \(N, 3\), got a float64 array"),
        ("means", np.zeros((2, 2), np.float32), r"means must be .* shape \(N, 3\), got a float32 array of shape \(2, 2\)"),
        ("means", [[0.0, 0.0, 0.0]] * 2, r"means must be .*, got an object of type list"),
        ("rotations", np.zeros((2, 3), np.float32), r"rotations must be .* \(N, 4\)"),
        ("opacity_logits", np.zeros((2, 1), np.float32), r"opacity_logits must be .* \(N,\)"),
        ("log_scales", np.zeros((3, 3), np.float32), r"log_scales has 3 Gaussians \(shape \(3, 3\)\), means has 2"),
        ("sh", np.zeros((2, 5, 3), np.float32), r"sh has K = 5 .* 1, 4, 9 or 16"),
        ("sh", np.zeros((2, 4, 3), np.int32), r"sh must be a float32"),
        ("rotations", np.zeros((2, 4), np.float32), r"`rotations` is a zero vector at index 0"),
        ("means", np.array([[0, 0, 0], [np.nan, 0, 0]], np.float32), r"Gaussian 1: `means` is not finite"),
    ],
)
def test_model_arrays_are_checked(name, value, message):
    arrays = model_arrays()
    arrays[name] = value
    with pytest.raises(ValueError, match=message):
        gs2pose.GaussianModel(**arrays)


@pytest.fixture(scope="module")
def tiny():
    return gs2pose.GaussianModel(**model_arrays())


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(K=K[:2]), r"K must be a real \(3, 3\) array .*, got a float64 array of shape \(2, 3\)"),
        (dict(K=np.array([["a"] * 3] * 3)), r"K must be a real \(3, 3\) array"),
        (dict(K=[[1, 0], [0, 1, 2]]), r"K must be a real \(3, 3\) array"),
        (dict(K=np.array([[100.0, 1, 32], [0, 100, 24], [0, 0, 1]])), r"K: .*zero-skew"),
        (dict(K=np.diag([-1.0, 1, 1])), r"K: invalid intrinsics: focal lengths must be positive"),
        (dict(cam_from_obj=POSE[:3]), r"cam_from_obj must be a real \(4, 4\) array"),
        (dict(cam_from_obj=POSE * 2), r"cam_from_obj: homogeneous matrix has last row"),
        (dict(cam_from_obj=np.diag([1.0, 1, -1, 1])), r"cam_from_obj: rotation matrix has determinant"),
        (dict(size=(0, 10)), r"zero size"),
        (dict(crop=(0, 0, 0, 5)), r"crop: .*zero size"),
        (dict(near=0.0), r"near must be finite and > 0"),
        (dict(nocs_box=((0.0, 0, 0), (-1.0, 1, 1))), r"nocs_box must be finite with max ≥ min"),
        (dict(pixel_scale=0.5), r"pixel_scale must be finite and ≥ 1"),
        (dict(pixel_scale=(2.0, float("nan"))), r"pixel_scale must be finite and ≥ 1"),
        (dict(pixel_scale="2"), r"pixel_scale must be a number or an \(x, y\) pair"),
    ],
)
def test_render_arguments_are_checked(renderer, tiny, kwargs, message):
    args = dict(K=K, cam_from_obj=POSE, size=(64, 48)) | kwargs
    with pytest.raises(ValueError, match=message):
        renderer.render(tiny, **args)


def test_integer_and_float32_matrices_are_accepted(renderer, tiny):
    a = renderer.render(tiny, K, POSE, (64, 48))
    b = renderer.render(tiny, K.astype(np.float32), POSE.astype(np.int64), (64, 48))
    np.testing.assert_array_equal(a["alpha"], b["alpha"])
