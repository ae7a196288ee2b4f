"""The Rust extension is built and agrees with the reference on the interchange constants."""

import hsarnn

from reference.artifact import FORMAT_VERSION


def test_rust_reads_the_artifact_version_the_reference_writes():
    assert hsarnn.ARTIFACT_FORMAT_VERSION == FORMAT_VERSION


def test_native_module_version_matches_package():
    from importlib.metadata import version

    assert hsarnn.__version__ == version("hsarnn")
