"""rigid: exact for a rigid cluster under arbitrary motion; donors by segment or distance variance."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.fill import fill
from core.methods.rigid import choose_donors, rank_donors
from core.gaps import Gap
from core.take import Take


def _rigid_take(frames=120, seed=4, labels=None, extra_wobbly=0):
    """A 5-marker rigid cluster under random rotations and translations, plus wobbly distractors."""
    rng = np.random.default_rng(seed)
    body = rng.normal(size=(5, 3)) * 80.0
    rotations = Rotation.random(frames, random_state=seed).as_matrix()
    translations = np.cumsum(rng.normal(size=(frames, 3)) * 30.0, axis=0)
    positions = body @ np.swapaxes(rotations, 1, 2) + translations[:, None, :]
    if extra_wobbly:
        wobble = translations[:, None, :] + rng.normal(size=(frames, extra_wobbly, 3)) * 60.0
        positions = np.concatenate([positions, wobble], axis=1)
    labels = labels or [f"M{i}" for i in range(positions.shape[1])]
    return Take(labels, positions, 60.0)


@pytest.mark.parametrize("references", [1, 4])
@pytest.mark.parametrize("start, stop", [(40, 80), (0, 30), (100, 120), (60, 61)])
def test_rigid_recovers_rigid_cluster_exactly(start, stop, references):
    take = _rigid_take(extra_wobbly=2)
    truth = take.positions.copy()
    positions = truth.copy()
    positions[start:stop, 2] = np.nan
    result = fill(take.with_positions(positions), method="rigid", references=references)
    assert result.filled[start:stop, 2].all() and result.filled.sum() == stop - start
    error = np.linalg.norm(result.positions - truth, axis=2)
    assert error.max() < 1e-6  # mm
    assert np.allclose(result.confidence[start:stop, 2], 1.0)  # zero fit residual


def test_rigid_fills_two_missing_markers_from_the_other_three():
    take = _rigid_take(seed=7)
    truth = take.positions.copy()
    positions = truth.copy()
    positions[30:90, 0] = np.nan
    positions[50:100, 4] = np.nan
    result = fill(take.with_positions(positions), method="rigid")
    assert result.filled.sum() == 60 + 50
    assert np.abs(result.positions - truth).max() < 1e-6


def test_rigid_needs_three_donors():
    take = _rigid_take()
    positions = take.positions.copy()
    positions[40:80, :3] = np.nan  # only two cluster markers left visible
    result = fill(take.with_positions(positions), method="rigid")
    assert not result.filled.any()
    assert all("donor" in r.reason for r in result.reports)


def test_unknown_marker_set_donors_by_distance_variance():
    take = _rigid_take(extra_wobbly=3)
    ranked = rank_donors(take, 0)
    assert set(ranked[:4]) == {1, 2, 3, 4}
    assert not set(ranked) & {5, 6, 7}  # wobbly markers exceed the distance-std limit
    assert choose_donors(take, Gap(0, 10, 20, take_frames=take.n_frames), 3) == ranked[:3]


def test_cmu41_segment_mates_come_first():
    labels = ["LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5"]  # left_shank + left_foot
    take = _rigid_take(frames=80, extra_wobbly=1, labels=labels)
    ranked = rank_donors(take, 0)  # LKNE: mates LSHN and LANK (shank), then the rigid rest
    assert {take.labels[j] for j in ranked[:2]} == {"LSHN", "LANK"}


def test_unlabelled_points_are_never_donors():
    take = _rigid_take()
    take.unlabelled = np.array([False, True, False, False, False])
    assert 1 not in rank_donors(take, 0)
    positions = take.positions.copy()
    positions[40:80, :2] = np.nan  # donors left: 2, 3, 4 (1 is missing anyway)
    positions[40:80, 0] = np.nan
    take.unlabelled = np.array([False, False, True, False, False])
    result = fill(take.with_positions(positions), method="rigid")
    assert not result.filled.any()  # 3 and 4 only: not enough once the unlabelled 2 is refused


def test_one_batched_fit_per_event_gives_each_gaps_own_fill():
    """The event's gaps (different lengths, an edge one, several references) are fitted in one batch:
    the same values as filling each gap alone."""
    from core.fill import METHODS
    from core.gaps import GapEvent

    take = _rigid_take(frames=200, extra_wobbly=2)
    positions = take.positions + np.random.default_rng(2).normal(0.0, 1.0, take.positions.shape)
    gaps = (Gap(1, 0, 30, take_frames=200), Gap(2, 40, 80, take_frames=200), Gap(3, 50, 75, take_frames=200))
    positions[0:30, 1] = positions[40:80, 2] = positions[50:75, 3] = np.nan
    noisy = take.with_positions(positions)
    together = METHODS["rigid"](noisy, GapEvent(gaps), references=3)
    event_start = 0
    for column, gap in enumerate(gaps):
        alone = METHODS["rigid"](noisy, GapEvent((gap,)), references=3)
        rows = slice(gap.start - event_start, gap.stop - event_start)
        assert np.isfinite(alone.positions).all()
        np.testing.assert_allclose(together.positions[rows, column], alone.positions[:, 0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(together.confidence[rows, column], alone.confidence[:, 0], rtol=0, atol=1e-12)


def test_event_whose_gaps_get_different_donor_counts_is_fitted_per_count():
    """With ``donors=4`` one gap of the event finds 4 donors and the others 3 (each other's gaps
    hide one): every gap is filled as when filled alone (the batched fit failed before)."""
    from core.fill import METHODS
    from core.gaps import GapEvent

    take = _rigid_take(frames=200, extra_wobbly=2)
    gaps = (Gap(1, 40, 80, take_frames=200), Gap(2, 60, 70, take_frames=200), Gap(3, 100, 110, take_frames=200))
    positions = take.positions.copy()
    positions[40:80, 1] = positions[60:70, 2] = positions[100:110, 3] = np.nan
    gapped = take.with_positions(positions)
    event = GapEvent(gaps)
    together = METHODS["rigid"](gapped, event, donors=4)
    for column, gap in enumerate(gaps):
        alone = METHODS["rigid"](gapped, GapEvent((gap,)), donors=4)
        rows = slice(gap.start - event.start, gap.stop - event.start)
        assert np.isfinite(alone.positions).all()
        np.testing.assert_allclose(together.positions[rows, column], alone.positions[:, 0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(together.positions[rows, column], take.positions[gap.start:gap.stop, gap.marker],
                                   rtol=0, atol=1e-6)
