import pytest

from reference.data import synthetic_dataset


@pytest.fixture(scope="session")
def tiny_data():
    """2 sequences of 20 steps at 24x24, 8 joints: small enough to overfit in seconds."""
    return synthetic_dataset(sequences=2, steps=20, image_size=24, joint_dim=8, seed=3)
