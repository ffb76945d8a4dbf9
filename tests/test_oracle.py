"""oracle: the best candidate in hindsight per event and per marker, from per-marker error sums."""
import numpy as np
import pytest

from core.oracle import EventErrors, headroom, merged


def _event(sums, filled=None, samples=(10, 10), scenario="left_arm", length=1.0):
    samples = np.array(samples)
    sums = {k: np.array(v, float) for k, v in sums.items()}
    filled = {k: np.array(filled.get(k, samples) if filled else samples) for k in sums}
    return EventErrors("take", scenario, length, ("A", "B"), samples, sums, filled)


def test_event_and_marker_oracles_and_auto_over_them():
    # spline best on marker A, pca on marker B; pca best over the event; auto in between.
    event = _event({"spline": [100, 900], "pca": [400, 200], "auto": [300, 300]})
    row = headroom([event], ("spline", "pca"))[0]
    assert row["oracle_event"] == pytest.approx(600 / 20 / 10)  # pca: 400 + 200 mm over 20 samples
    assert row["oracle_marker"] == pytest.approx(300 / 20 / 10)  # spline's A + pca's B
    assert row["auto"] == pytest.approx(3.0)
    assert row["auto_over_oracle"] == pytest.approx(2.0)
    assert row["best_counts"] == {"spline": 0, "pca": 1}
    assert row["auto_near_oracle"] == 1.0  # 600 <= 1.05 x 600


def test_a_candidate_that_left_samples_unfilled_is_not_eligible_for_that_marker():
    event = _event({"rigid": [10, 10], "spline": [500, 500], "auto": [400, 400]},
                   filled={"rigid": [4, 10]})
    row = headroom([event], ("rigid", "spline"))[0]
    assert row["oracle_marker"] == pytest.approx((500 + 10) / 20 / 10)
    assert row["oracle_event"] == pytest.approx(1000 / 20 / 10)  # rigid cannot be the event's pick
    assert row["rigid_filled"] == pytest.approx(14 / 20)
    assert row["rigid"] == pytest.approx(20 / 14 / 10)  # over what it filled, as the evaluation


def test_runs_over_the_same_placements_merge_and_others_do_not():
    a = [_event({"spline": [1, 1], "auto": [1, 1]})]
    b = [_event({"kinematic": [0, 0]})]
    assert set(merged([a, b])[0].sums) == {"spline", "auto", "kinematic"}
    with pytest.raises(ValueError, match="different placements"):
        merged([a, [_event({"kinematic": [0, 0]}, length=2.0)]])
