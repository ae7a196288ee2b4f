"""Every op of the Rust engine against its PyTorch counterpart, on random inputs, in f32 and f64."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import hsarnn
from reference.layers import InverseSpatialSoftmax, SpatialSoftmax
from reference.softmax_transform import SoftmaxTransform
from parity_tests.tolerance import assert_close

DTYPES = {"f32": torch.float32, "f64": torch.float64}


def tolerance(dtype: str, expected) -> float:
    # f64: any difference beyond rounding (about 1e-15 here) is a bug; 1e-10 is the suite's floor.
    # f32: summation order differs from PyTorch's kernels, so allow 1e-5 of the output's scale.
    if dtype == "f64":
        return 1e-10
    return 1e-5 * max(1.0, float(np.abs(np.asarray(expected)).max()))


def rand(*shape, dtype="f64", seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=g, dtype=DTYPES[dtype])


CONV_SHAPES = [(1, 3, 64, 64, 16), (2, 16, 12, 10, 32), (3, 32, 9, 7, 5), (1, 1, 3, 3, 1)]


CONVS = {  # name: (PyTorch op, engine op, weight shape from (in, out))
    "conv2d": (F.conv2d, hsarnn.conv2d, lambda c, o: (o, c, 3, 3)),
    "conv_transpose2d": (F.conv_transpose2d, hsarnn.conv_transpose2d, lambda c, o: (c, o, 3, 3)),
}


@pytest.mark.parametrize("op", CONVS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("n,c,h,w,o", CONV_SHAPES)
def test_convolutions(op, dtype, n, c, h, w, o, record):
    torch_op, engine_op, weight_shape = CONVS[op]
    x, weight, bias = rand(n, c, h, w, dtype=dtype), rand(*weight_shape(c, o), dtype=dtype, seed=1), rand(o, dtype=dtype, seed=2)
    expected = torch_op(x, weight, bias).numpy()
    actual = engine_op(x.numpy(), weight.numpy(), bias.numpy())
    assert actual.dtype == expected.dtype
    tol = tolerance(dtype, expected)
    record("op", op, dtype, f"{c}->{o} @ {h}x{w}", assert_close(actual, expected, tol, op), tol)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", [(7,), (2, 3, 5, 5), (4, 16000)])
def test_leaky_relu(dtype, shape, record):
    x = rand(*shape, dtype=dtype)
    expected = F.leaky_relu(x, 0.3).numpy()
    actual = hsarnn.leaky_relu(x.numpy(), 0.3)
    # a multiply or a copy per element: exact in both types
    record("op", "leaky_relu", dtype, str(shape), assert_close(actual, expected, 0.0, "leaky_relu"), 0.0)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("n,i,o", [(1, 50, 8), (3, 50, 16000), (5, 20, 50), (2, 1, 1)])
def test_linear(dtype, n, i, o, record):
    x, weight, bias = rand(n, i, dtype=dtype), rand(o, i, dtype=dtype, seed=1), rand(o, dtype=dtype, seed=2)
    expected = F.linear(x, weight, bias).numpy()
    actual = hsarnn.linear(x.numpy(), weight.numpy(), bias.numpy())
    tol = tolerance(dtype, expected)
    record("op", "linear", dtype, f"{i}->{o}", assert_close(actual, expected, tol, "linear"), tol)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("n,i,h", [(1, 18, 50), (3, 10, 50), (2, 100, 20)])
def test_lstm_cell(dtype, n, i, h, record):
    torch.manual_seed(0)
    cell = torch.nn.LSTMCell(i, h).to(DTYPES[dtype])
    x, h0, c0 = rand(n, i, dtype=dtype), rand(n, h, dtype=dtype, seed=1), rand(n, h, dtype=dtype, seed=2)
    with torch.no_grad():
        eh, ec = cell(x, (h0, c0))
    p = {k: v.detach().numpy() for k, v in cell.state_dict().items()}
    ah, ac = hsarnn.lstm_cell(x.numpy(), h0.numpy(), c0.numpy(), p["weight_ih"], p["weight_hh"], p["bias_ih"], p["bias_hh"])
    tol = tolerance(dtype, 1.0)
    record("op", "lstm_cell h", dtype, f"{i}->{h}", assert_close(ah, eh.numpy(), tol, "lstm_cell h"), tol)
    record("op", "lstm_cell c", dtype, f"{i}->{h}", assert_close(ac, ec.numpy(), tol, "lstm_cell c"), tol)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("shape", [(1, 5, 58, 58), (2, 3, 10, 17)])
def test_spatial_softmax(dtype, shape, record):
    # conv outputs of a trained encoder are O(0.1-1); at temperature 1e-4 the softmax is nearly an argmax
    x = 0.3 * rand(*shape, dtype=dtype)
    expected = SpatialSoftmax(1e-4)(x).numpy()
    actual = hsarnn.spatial_softmax(x.numpy(), 1e-4)
    # f32: keypoints are expectations over near-hard maxima; 1e-4 is the suite's keypoint floor
    tol = 1e-10 if dtype == "f64" else 1e-4
    record("op", "spatial_softmax", dtype, str(shape), assert_close(actual, expected, tol, "spatial_softmax"), tol)
    # a gentler temperature makes every pixel count
    expected = SpatialSoftmax(1.0)(x).numpy()
    tol = tolerance(dtype, expected)
    record("op", "spatial_softmax T=1", dtype, str(shape),
           assert_close(hsarnn.spatial_softmax(x.numpy(), 1.0), expected, tol, "spatial_softmax T=1"), tol)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("n,c,h,w", [(1, 5, 58, 58), (3, 2, 7, 11)])
def test_heatmap(dtype, n, c, h, w, record):
    points = torch.rand(n, c, 2, generator=torch.Generator().manual_seed(4), dtype=DTYPES[dtype])
    expected = InverseSpatialSoftmax(h, w, 0.1)(points).numpy()
    actual = hsarnn.heatmap(points.numpy(), h, w, 0.1)
    tol = tolerance(dtype, expected)
    record("op", "heatmap", dtype, f"{c}x{h}x{w}", assert_close(actual, expected, tol, "heatmap"), tol)


@pytest.mark.parametrize("dtype", DTYPES)
def test_softmax_transform_decode(dtype, record):
    st = SoftmaxTransform(bins=2000, margin=0.05, sigma=0.01)
    logits = 3.0 * rand(4, 8, 2000, dtype=dtype)
    expected = st.decode(logits, "argmax").numpy()
    actual = hsarnn.st_decode(logits.numpy(), 0.05, "argmax")
    # the same bin chosen, and its centre computed the same way: exact
    record("op", "st_decode argmax", dtype, "8x2000", assert_close(actual, expected, 0.0, "st argmax"), 0.0)
    expected = st.decode(logits, "expectation").numpy()
    tol = tolerance(dtype, expected)
    record("op", "st_decode expectation", dtype, "8x2000",
           assert_close(hsarnn.st_decode(logits.numpy(), 0.05, "expectation"), expected, tol, "st expectation"), tol)


def test_bad_arguments_raise_python_errors():
    with pytest.raises(ValueError, match="weight: shape"):
        hsarnn.conv2d(np.zeros((1, 3, 8, 8)), np.zeros((4, 2, 3, 3)), np.zeros(4))
    with pytest.raises(TypeError, match="expected a numpy array"):
        hsarnn.linear(np.zeros((1, 3)), [[1.0, 2.0, 3.0]], np.zeros(1))
    with pytest.raises(ValueError, match="unknown decode"):
        hsarnn.st_decode(np.zeros((1, 1, 4)), 0.05, "median")
    with pytest.raises(ValueError, match="smaller than the 3x3 kernel"):
        hsarnn.conv2d(np.zeros((1, 1, 2, 2)), np.zeros((1, 1, 3, 3)), np.zeros(1))
