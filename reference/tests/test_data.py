import dataclasses
import json

import numpy as np
import pytest

from reference.data import DatasetError, load_dataset, normalize_joints, denormalize_joints, save_dataset, synthetic_dataset


@pytest.fixture
def dataset_dir(tmp_path, tiny_data):
    save_dataset(tiny_data, tmp_path / "data")
    return tmp_path / "data"


def test_round_trip_and_normalisation(dataset_dir, tiny_data):
    data = load_dataset(dataset_dir)
    np.testing.assert_array_equal(data.images, tiny_data.images)
    np.testing.assert_array_equal(data.joints, tiny_data.joints)
    assert data.meta["rate_hz"] == 10.0 and data.meta["positions"] == ["A", "C"]
    joints = data.joint_tensor().numpy()
    assert joints.min() >= 0.0 and joints.max() <= 1.0
    np.testing.assert_allclose(denormalize_joints(joints, data.joint_bounds), data.joints, atol=1e-6)
    images = data.image_tensor()
    assert images.shape == (2, 20, 3, 24, 24) and float(images.max()) <= 1.0
    np.testing.assert_array_equal((images[1, 5].permute(1, 2, 0) * 255).round().byte().numpy(), data.images[1, 5])


def _edit(name, fn):
    def apply(root):
        arr = np.load(root / name)
        np.save(root / name, fn(arr))
    return apply


def _nan(arr):
    arr = arr.copy()
    arr[1, 4, 2] = np.nan
    return arr


def _outside(arr):
    arr = arr.copy()
    arr[0, 3, 5] = 9.0
    return arr


CORRUPTIONS = {
    "images dtype": (_edit("images.npy", lambda a: a.astype(np.float32)), "images.npy", "dtype float32, expected uint8"),
    "images channels": (_edit("images.npy", lambda a: a[..., :2]), "images.npy", "expected (N, T, H, W, 3)"),
    "joints dtype": (_edit("joints.npy", lambda a: a.astype(np.float64)), "joints.npy", "dtype float64, expected float32"),
    "joints NaN": (_edit("joints.npy", _nan), "joints.npy", "NaN or infinite value at sequence 1, step 4, joint 2"),
    "joints outside bounds": (_edit("joints.npy", _outside), "joints.npy", "sequence 0, step 3, joint 5"),
    "mismatched N": (_edit("joints.npy", lambda a: a[:1]), "joints.npy", "does not match images.npy"),
    "mismatched T": (_edit("joints.npy", lambda a: a[:, :10]), "joints.npy", "does not match images.npy"),
    "bounds max <= min": (_edit("joint_bounds.npy", lambda a: a[::-1].copy()), "joint_bounds.npy", "max <= min for joint(s)"),
    "bounds shape": (_edit("joint_bounds.npy", lambda a: a[:, :4]), "joint_bounds.npy", "expected (2, 8)"),
    "missing file": (lambda root: (root / "joints.npy").unlink(), "joints.npy", "missing"),
    "corrupt npy": (lambda root: (root / "images.npy").write_bytes(b"\x93NUMPY garbage"), "images.npy", "not a readable .npy"),
    "bad json": (lambda root: (root / "dataset.json").write_text("{rate"), "dataset.json", "not valid JSON"),
    "rate missing": (lambda root: (root / "dataset.json").write_text(json.dumps({"positions": ["A", "C"]})), "dataset.json", "rate_hz"),
    "positions count": (lambda root: (root / "dataset.json").write_text(json.dumps({"rate_hz": 10, "positions": ["A"]})),
                        "dataset.json", "one entry per sequence"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_bad_datasets_are_refused_naming_file_and_problem(dataset_dir, case):
    corrupt, filename, problem = CORRUPTIONS[case]
    corrupt(dataset_dir)
    with pytest.raises(DatasetError) as err:
        load_dataset(dataset_dir)
    assert filename in str(err.value) and problem in str(err.value)


def test_save_refuses_bad_data(tmp_path, tiny_data):
    bad = synthetic_dataset(2, 5, 16, 3)
    bad.joint_bounds = bad.joint_bounds[::-1].copy()
    with pytest.raises(DatasetError, match="max <= min"):
        save_dataset(bad, tmp_path / "bad")
    assert not (tmp_path / "bad").exists()


def test_normalize_inverts_denormalize():
    bounds = np.array([[-1.0, 0.0, 2.0], [1.0, 5.0, 3.0]])
    raw = np.array([[0.0, 5.0, 2.5]])
    np.testing.assert_allclose(normalize_joints(raw, bounds), [[0.5, 1.0, 0.5]])
    np.testing.assert_allclose(denormalize_joints(normalize_joints(raw, bounds), bounds), raw)


def test_eipl_tutorial_layout_loads_without_dataset_json(eipl_dir, tiny_data):
    from reference.data import load_validation

    tmp_path = eipl_dir
    train, test = load_dataset(tmp_path), load_validation(tmp_path)
    np.testing.assert_array_equal(train.joints, tiny_data.joints[[0]])
    np.testing.assert_array_equal(test.images, tiny_data.images[[1]])
    np.testing.assert_array_equal(test.joint_bounds, tiny_data.joint_bounds)
    assert train.meta["rate_hz"] == 10.0 and "rate_hz" in train.meta["assumed"]
    assert load_validation(tmp_path / "test") is None  # a flat dataset has no validation split
    np.save(tmp_path / "test" / "joints.npy", tiny_data.joints[[1]].astype(np.float64))
    with pytest.raises(DatasetError, match=r"test/joints.npy: dtype float64"):
        load_validation(tmp_path)


def _relabelled(data):
    """`data` with targets: its own joints one step on, the last step and sequence 1's step 3 not taught (NaN)."""
    targets = np.concatenate([data.joints[:, 1:], np.full_like(data.joints[:, :1], np.nan)], axis=1)
    targets[1, 3] = np.nan
    return dataclasses.replace(data, targets=targets)


def test_targets_round_trip_with_untaught_steps_and_default_to_the_joints(tmp_path, tiny_data):
    assert tiny_data.targets is None
    np.testing.assert_array_equal(tiny_data.target_tensor().numpy(), tiny_data.joint_tensor().numpy())
    save_dataset(_relabelled(tiny_data), tmp_path / "data")
    data = load_dataset(tmp_path / "data")
    np.testing.assert_array_equal(data.targets, _relabelled(tiny_data).targets)
    targets = data.target_tensor().numpy()
    np.testing.assert_allclose(targets[:, :-1], data.joint_tensor().numpy()[:, 1:] * np.where(np.isnan(targets[:, :-1]), np.nan, 1))
    assert np.isnan(targets[1, 3]).all() and np.isnan(targets[:, -1]).all()
    # data written again without targets drops the old file instead of keeping it beside the new joints
    save_dataset(tiny_data, tmp_path / "data")
    assert load_dataset(tmp_path / "data").targets is None


def _partly_nan(arr):
    arr = arr.copy()
    arr[0, 2, 1] = np.nan
    return arr


@pytest.mark.parametrize("corrupt, problem", [
    (lambda a: a[:, :10], "does not match joints.npy"),
    (lambda a: a.astype(np.float64), "dtype float64, expected float32"),
    (_outside, "sequence 0, step 3, joint 5"),
    (_partly_nan, "NaN or infinite value at sequence 0, step 2, joint 1"),
], ids=["shape", "dtype", "outside bounds", "part of a step NaN"])
def test_bad_targets_are_refused_naming_the_file(tmp_path, tiny_data, corrupt, problem):
    save_dataset(_relabelled(tiny_data), tmp_path / "data")
    _edit("targets.npy", corrupt)(tmp_path / "data")
    with pytest.raises(DatasetError) as err:
        load_dataset(tmp_path / "data")
    assert "targets.npy" in str(err.value) and problem in str(err.value)
