"""The data-driven filler end to end on real takes (skipped without ../shared/data)."""
import numpy as np
import pytest

from core import fill
from core.markerset import SCENARIOS
from core.normalise import from_z_up
from core.prior import build_prior


@pytest.fixture
def take(c3d41_dir):
    from core.c3d_io import read_c3d

    return read_c3d(str(c3d41_dir / "85_02.c3d"))


def punch(take, names, start, length):
    positions = take.positions.copy()
    cols = take.indices(names)
    positions[start:start + length, cols] = np.nan
    return take.with_positions(positions), cols


def error_mm(result, truth, cols, start, length):
    got = result.positions[start:start + length][:, cols]
    want = truth.positions[start:start + length][:, cols]
    return float(np.linalg.norm(got - want, axis=2).mean())


def test_fills_a_left_arm_gap_from_the_take_alone(take):
    punched, cols = punch(take, SCENARIOS["left_arm"], 400, 120)
    result = fill(punched, method="datadriven")
    assert result.n_filled_gaps == 6 and not result.unfilled
    assert result.filled[400:520, cols].all() and result.filled.sum() == 120 * 6
    observed = ~punched.missing
    assert np.array_equal(result.positions[observed], punched.positions[observed])  # bit-identical
    dd = error_mm(result, take, cols, 400, 120)
    linear = error_mm(fill(punched, method="linear"), take, cols, 400, 120)
    assert dd < linear
    # The fill meets the data: the first filled step is no larger than typical steps next to it.
    step_in = np.linalg.norm(result.positions[400, cols] - result.positions[399, cols], axis=1)
    step_out = np.linalg.norm(take.positions[399, cols] - take.positions[398, cols], axis=1)
    assert np.all(step_in < 3 * step_out + 10.0)
    assert result.reports[0].info["prior_frames"] > 0


def test_uses_a_library_prior(take, c3d41_dir):
    from core.c3d_io import read_c3d

    others = [read_c3d(str(c3d41_dir / n)) for n in ("02_01.c3d", "cmu_dribble_shoot_basketball.c3d")]
    prior = build_prior(others)
    punched, cols = punch(take, SCENARIOS["both_legs"], 300, 60)
    with_lib = fill(punched, method="datadriven", prior=prior)
    assert not with_lib.unfilled
    assert with_lib.reports[0].info["prior_frames"] > prior.n_frames
    only_lib = fill(punched, method="datadriven", prior=prior, include_self=False)
    assert only_lib.reports[0].info["prior_frames"] == prior.n_frames
    assert error_mm(only_lib, take, cols, 300, 60) < 300.0


def test_no_prior_and_no_own_frames_cannot_fill(take):
    punched, _ = punch(take, ("LKNE",), 100, 30)
    result = fill(punched, method="datadriven", include_self=False)
    assert result.n_filled_gaps == 0 and "no prior frames" in result.unfilled[0].reason


def test_fill_follows_the_take_when_its_vertical_axis_is_y(take):
    punched, cols = punch(take, ("LWRA", "LWRB"), 500, 45)
    z_result = fill(punched, method="datadriven")
    y_take = punched.with_positions(from_z_up(punched.positions, 1))
    y_result = fill(y_take, method="datadriven")
    # The same fill, up to rounding: which samples the segment steps pull can differ at the 1e-6 mm edge.
    assert np.allclose(from_z_up(z_result.positions, 1), y_result.positions, equal_nan=True, atol=0.1)


def test_gradient_solver_gives_the_same_fill(take):
    punched, cols = punch(take, ("LELB", "LFRM"), 200, 40)
    banded = fill(punched, method="datadriven", solver="banded")
    gradient = fill(punched, method="datadriven", solver="gradient")
    gap = np.s_[200:240]
    diff = np.linalg.norm(banded.positions[gap][:, cols] - gradient.positions[gap][:, cols], axis=2)
    assert diff.max() < 1.0  # mm
    assert gradient.reports[0].info["solver"] == "gradient"
    with pytest.raises(ValueError, match="unknown solver"):
        fill(punched, method="datadriven", solver="newton")


def test_marker_with_nothing_to_learn_from_is_left_missing_and_the_rest_filled(take):
    from core.take import Take

    punched, cols = punch(take, ("LKNE",), 300, 60)
    extra = np.full((take.n_frames, 1, 3), np.nan)
    extra[295:305, 0] = punched.positions[295:305, cols[0]] + 50.0  # a point seen on 10 frames only
    both = Take(punched.labels + ["X"], np.concatenate([punched.positions, extra], axis=1), take.rate)
    result = fill(both, method="datadriven")
    by_marker = {(r.marker, r.start): r for r in result.reports}
    assert by_marker[("LKNE", 300)].filled
    x_gaps = [r for r in result.reports if r.marker == "X"]
    assert x_gaps and not any(r.filled for r in x_gaps)
    assert all("no prior frames" in r.reason for r in x_gaps)


def test_own_take_prior_is_made_once_per_take_and_marker_set():
    from core.methods import datadriven
    from core.take import Take

    rng = np.random.default_rng(0)
    positions = rng.normal(0, 100, (300, 4, 3))
    positions[100:110, 0] = np.nan
    take = Take(list("ABCD"), positions, 120.0)
    first = datadriven._own_prior(take, list("ABC"), 2, 5)
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is first  # the next event reuses it (and its trees)
    assert first.n_frames == datadriven._self_prior(take, list("ABC"), 2, 5).n_frames
    for n in range(datadriven.TAKE_CACHE):  # the least recently used marker sets are let go
        datadriven._own_prior(take, list("ABC"), 2, 6 + n)
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is not first
    latest = datadriven._own_prior(take, list("ABC"), 2, 5)
    take.positions = positions.copy()  # new positions: nothing cached from the old ones is used
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is not latest
