"""spline: exact for a cubic, graceful with little data, relaxes to the chord over long gaps."""
import numpy as np
import pytest

from core.fill import fill
from core.methods.spline import DAMP_AFTER
from core.take import Take


def _cubic(frames, rate, seed=2):
    rng = np.random.default_rng(seed)
    t = (np.arange(frames) / rate)[:, None, None]
    c = rng.normal(size=(4, 1, 2, 3)) * [[[[100.0]]], [[[50.0]]], [[[30.0]]], [[[20.0]]]]
    return c[0] + c[1] * t + c[2] * t ** 2 + c[3] * t ** 3


def _take(positions, rate):
    return Take([f"M{i}" for i in range(positions.shape[1])], positions, rate)


@pytest.mark.parametrize("window", [2, 3, 5])
def test_spline_recovers_a_cubic_exactly_on_short_gaps(window):
    rate = 100.0
    truth = _cubic(300, rate)
    positions = truth.copy()
    length = int(DAMP_AFTER * rate) - 2  # below the damping onset: the plain cubic spline
    positions[100:100 + length, 0] = np.nan
    positions[200:203, 1] = np.nan
    result = fill(_take(positions, rate), method="spline", window=window)
    assert result.filled.sum() == length + 3
    np.testing.assert_allclose(result.positions, truth, rtol=0, atol=1e-6)


def test_undamped_spline_recovers_a_cubic_exactly_on_long_gaps():
    rate = 30.0
    truth = _cubic(300, rate, seed=3)
    positions = truth.copy()
    positions[50:170, 0] = np.nan  # 4 s
    result = fill(_take(positions, rate), method="spline", damping=None)
    np.testing.assert_allclose(result.positions, truth, rtol=0, atol=1e-6)


def test_spline_with_one_sample_each_side_is_linear():
    rate = 50.0
    truth = _cubic(100, rate)
    positions = truth.copy()
    positions[:40, 0] = np.nan
    positions[41:60, 0] = np.nan  # one observed sample (40) before the gap
    positions[61:, 0] = np.nan  # one observed sample (60) after it
    result = fill(_take(positions, rate), method="spline")
    line = fill(_take(positions, rate), method="linear")
    np.testing.assert_allclose(result.positions[41:60, 0], line.positions[41:60, 0], atol=1e-9)
    assert not result.filled[:40, 0].any() and not result.filled[61:, 0].any()  # edge gaps


def test_damping_keeps_long_gap_fills_near_the_chord():
    # A fast oscillation: the undamped spline overshoots far beyond the data over a 4 s gap.
    rate = 30.0
    t = np.arange(400) / rate
    truth = np.zeros((400, 1, 3))
    truth[:, 0, 0] = 100 * np.sin(2 * np.pi * 1.3 * t)
    positions = truth.copy()
    positions[100:220, 0] = np.nan
    damped = fill(_take(positions, rate), method="spline").positions[100:220, 0, 0]
    wild = fill(_take(positions, rate), method="spline", damping=None).positions[100:220, 0, 0]
    assert np.abs(damped).max() < 150  # stays within 1.5x the data's amplitude
    assert np.abs(wild).max() > np.abs(damped).max()
    error = lambda x: np.abs(x - truth[100:220, 0, 0]).mean()  # noqa: E731
    assert error(damped) < error(wild)


def test_spline_edge_gap_reason():
    positions = _cubic(60, 30.0)
    positions[50:, 1] = np.nan
    result = fill(_take(positions, 30.0), method="spline")
    assert not result.reports[0].filled and "edge gap" in result.reports[0].reason


def test_work_per_gap_does_not_grow_with_the_take(monkeypatch):
    # Every event used to compute the whole take's missing mask: a 72,000-frame take with 1,983
    # gaps took 69 s. The spline reads only the samples near each gap.
    from core.take import Take

    t = np.arange(400) / 100.0
    positions = np.stack([t, t ** 2, np.sin(t)], axis=1)[:, None, :] + np.zeros((1, 2, 3))
    for start in range(10, 380, 12):
        positions[start:start + 4, start % 2] = np.nan
    take = Take(["A", "B"], positions, 100.0)
    calls = []
    original = Take.missing
    monkeypatch.setattr(Take, "missing", property(lambda self: calls.append(1) or original.fget(self)))
    result = fill(take, method="spline")
    assert result.n_filled_gaps == len(result.reports) > 30
    assert len(calls) <= 2
