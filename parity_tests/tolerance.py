"""Comparison helper of the parity suite: on failure it names the first offending indices."""

from __future__ import annotations

import numpy as np


def max_error(actual, expected) -> float:
    actual, expected = np.asarray(actual, dtype=np.float64), np.asarray(expected, dtype=np.float64)
    if actual.shape != expected.shape:
        raise AssertionError(f"shape {actual.shape} != expected {expected.shape}")
    return float(np.abs(actual - expected).max()) if actual.size else 0.0


def assert_close(actual, expected, atol: float, what: str) -> float:
    """Max |actual - expected| <= atol, else an error listing the first five offending indices; returns the max error."""
    err = max_error(actual, expected)
    if not err <= atol:
        a, e = np.asarray(actual, dtype=np.float64), np.asarray(expected, dtype=np.float64)
        bad = np.argwhere(~(np.abs(a - e) <= atol))
        first = ", ".join(f"{tuple(int(i) for i in idx)}: {a[tuple(idx)]:.10g} vs {e[tuple(idx)]:.10g}" for idx in bad[:5])
        raise AssertionError(f"{what}: max error {err:.3g} > {atol:.3g} at {len(bad)} of {a.size} elements; first {first}")
    return err
