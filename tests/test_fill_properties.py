"""Property test over random gap patterns for every registered method (hypothesis)."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.fill import METHODS, fill
from core.take import Take

FRAMES, MARKERS = 40, 6


def _motion(seed: int) -> np.ndarray:
    """Smooth, partly rigid motion so that every method has something to work with."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2, FRAMES)[:, None, None]
    base = rng.normal(size=(1, MARKERS, 3)) * 100
    return base + 50 * np.sin(2 * np.pi * (t * rng.uniform(0.3, 1.0, size=(1, MARKERS, 3)))) + 30 * t


@st.composite
def gap_patterns(draw):
    seed = draw(st.integers(0, 10_000))
    n = draw(st.integers(1, 8))
    missing = np.zeros((FRAMES, MARKERS), dtype=bool)
    for _ in range(n):
        marker = draw(st.integers(0, MARKERS - 1))
        start = draw(st.integers(0, FRAMES - 1))
        length = draw(st.integers(1, FRAMES // 2))
        missing[start:start + length, marker] = True
    return seed, missing


def _methods():
    # datadriven/auto may need a prior or be slow; they are exercised with the take's own frames.
    return sorted(METHODS)


@pytest.mark.parametrize("method", _methods())
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pattern=gap_patterns())
def test_fill_never_alters_observed_samples(method, pattern):
    seed, missing = pattern
    positions = _motion(seed)
    positions[missing] = np.nan
    take = Take([f"M{i}" for i in range(MARKERS)], positions, 20.0)
    result = fill(take, method=method)
    observed = ~missing
    # Observed samples bit-identical (compare the bytes, NaN-safe).
    assert np.array_equal(result.positions[observed].view(np.uint64), positions[observed].view(np.uint64))
    got_value = np.isfinite(result.positions).all(axis=2)
    assert np.array_equal(result.filled, missing & got_value)
    assert not np.isnan(result.positions[result.filled]).any()
    assert np.isnan(result.positions[missing & ~result.filled]).all()
    assert ((result.confidence >= 0) & (result.confidence <= 1)).all()
    assert (result.confidence[observed] == 1).all() and (result.confidence[missing & ~result.filled] == 0).all()
    # Every gap is reported once; unfilled ones say why.
    assert sum(r.stop - r.start for r in result.reports) == missing.sum()
    assert all(r.filled or r.reason for r in result.reports)
