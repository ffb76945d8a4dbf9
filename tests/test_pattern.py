"""pattern: the missing marker follows its donors' trajectory, the offset interpolated across the gap."""
import numpy as np
import pytest

from core.fill import fill
from core.take import Take


def _take(frames=200, rate=100.0, seed=3):
    """M0 follows M1 at an offset drifting linearly in time; M2 wanders independently."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / rate
    donor = np.stack([300 * np.sin(2 * t), 200 * np.cos(3 * t), 900 + 50 * t], axis=1)
    follower = donor + np.array([40.0, -10.0, 5.0]) + t[:, None] * np.array([20.0, 0.0, -10.0])
    wanderer = np.cumsum(rng.normal(size=(frames, 3)) * 20.0, axis=0)
    return Take(["M0", "M1", "M2"], np.stack([follower, donor, wanderer], axis=1), rate)


def test_follower_of_a_donor_reproduced_exactly_and_observed_untouched():
    take = _take()
    truth = take.positions.copy()
    positions = truth.copy()
    positions[50:130, 0] = np.nan
    result = fill(take.with_positions(positions), method="pattern")
    assert result.filled[50:130, 0].all() and result.filled.sum() == 80
    assert np.abs(result.positions - truth).max() < 1e-9
    observed = ~np.isnan(positions)
    assert np.array_equal(result.positions[observed], positions[observed])
    assert {r.method for r in result.reports} == {"pattern"}


def test_donor_chosen_by_hand_and_two_donors_averaged():
    take = _take()
    positions = take.positions.copy()
    positions[50:130, 0] = np.nan
    gapped = take.with_positions(positions)
    by_hand = fill(gapped, method="pattern", donor_labels=("M2",)).positions[50:130, 0]
    wanderer = take.positions[50:130, 2]
    offsets = take.positions[[49, 130], 0] - take.positions[[49, 130], 2]
    w = (np.arange(1, 81) / 81)[:, None]
    assert np.allclose(by_hand, wanderer + (1 - w) * offsets[0] + w * offsets[1])
    both = fill(gapped, method="pattern", donors=2).positions[50:130, 0]
    best = fill(gapped, method="pattern").positions[50:130, 0]
    assert np.allclose(both, 0.5 * (best + by_hand))


def test_no_visible_donor_gets_a_reason_and_bad_options_are_refused():
    take = _take()
    positions = take.positions.copy()
    positions[50:130, :] = np.nan
    positions[50:130, 2] = take.positions[50:130, 2]
    positions[60:70, 2] = np.nan  # the only other marker is not seen throughout
    result = fill(take.with_positions(positions), method="pattern", donor_labels=("M2",))
    assert not result.filled[50:130, 0].any()
    assert any("donor" in r.reason for r in result.reports if r.marker == "M0")
    with pytest.raises(ValueError, match=r"option .donors. must be an int in the range \[1, 2\]"):
        fill(take, method="pattern", donors=3)
    with pytest.raises(ValueError, match="not in the take"):
        fill(take.with_positions(positions), method="pattern", donor_labels=("XX",))
