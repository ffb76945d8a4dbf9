"""linear: exact for linear motion; edge gaps stay missing with a reason."""
import numpy as np

from core.fill import fill
from core.take import Take


def _take(positions, rate=100.0):
    return Take([f"M{i}" for i in range(positions.shape[1])], positions, rate)


def test_linear_recovers_linear_motion_exactly():
    rng = np.random.default_rng(1)
    t = np.arange(200, dtype=float)[:, None, None]
    truth = rng.normal(size=(1, 3, 3)) * 100 + t * rng.normal(size=(1, 3, 3))
    positions = truth.copy()
    positions[40:90, 0] = np.nan
    positions[100:101, 1] = np.nan
    positions[150:190, 2] = np.nan
    result = fill(_take(positions), method="linear")
    assert result.filled.sum() == 50 + 1 + 40
    np.testing.assert_allclose(result.positions, truth, rtol=0, atol=1e-9)
    assert all(r.filled and r.method == "linear" for r in result.reports)


def test_linear_leaves_edge_gaps_missing_with_reason():
    positions = np.cumsum(np.ones((50, 2, 3)), axis=0)
    positions[:10, 0] = np.nan
    positions[45:, 1] = np.nan
    result = fill(_take(positions), method="linear")
    assert not result.filled.any()
    assert np.isnan(result.positions[:10, 0]).all() and np.isnan(result.positions[45:, 1]).all()
    assert [r.filled for r in result.reports] == [False, False]
    assert all("edge gap" in r.reason for r in result.reports)


def test_linear_two_gaps_of_one_marker_in_one_event():
    # Marker 1's long gap overlaps both of marker 0's gaps, so all three form one event.
    t = np.arange(60, dtype=float)
    positions = np.stack([np.stack([t, 2 * t, -t], axis=1)] * 2, axis=1)
    truth = positions.copy()
    positions[10:20, 0] = np.nan
    positions[30:40, 0] = np.nan
    positions[15:35, 1] = np.nan
    result = fill(_take(positions), method="linear")
    assert result.filled.sum() == 40
    np.testing.assert_allclose(result.positions, truth, atol=1e-9)
