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
    with pytest.raises(ValueError, match="option .solver. must be one of"):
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


def test_own_take_prior_is_made_once_per_take_and_marker_set(monkeypatch):
    from dataclasses import replace

    from core.methods import datadriven
    from core.take import Take

    rng = np.random.default_rng(0)
    positions = rng.normal(0, 100, (300, 4, 3))
    positions[100:110, 0] = np.nan
    take = Take(list("ABCD"), positions, 120.0)
    first = datadriven._own_prior(take, list("ABC"), 2, 5)
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is first  # the next event reuses it (and its trees)
    assert first.n_frames == datadriven._self_prior(take, list("ABC"), 2, 5).n_frames
    kept = datadriven.OWN_PRIORS.entries
    for n in range(kept):  # small priors: kept within the memory budget
        datadriven._own_prior(take, list("ABC"), 2, 6 + n)
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is first
    monkeypatch.setattr(datadriven, "OWN_PRIORS", replace(datadriven.OWN_PRIORS, max_bytes=first.positions.nbytes))
    for n in range(kept):  # over the budget: the least recently used sets are let go
        datadriven._own_prior(take, list("ABC"), 2, 20 + n)
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is not first
    latest = datadriven._own_prior(take, list("ABC"), 2, 5)
    take.positions = positions.copy()  # new positions: nothing cached from the old ones is used
    assert datadriven._own_prior(take, list("ABC"), 2, 5) is not latest


def _smooth_take_and_event(markers=("LELB", "LWRA"), start=500, length=120):
    """A 10 s, 120 Hz synthetic take of smooth motion with a gap on ``markers``."""
    from core.gaps import find_gaps, group_events
    from tests.test_prior import synthetic_take

    take = synthetic_take(n=1200, seed=3)
    t = np.arange(1200) / take.rate
    take.positions += 40 * np.sin(2 * np.pi * 0.37 * t)[:, None, None] * np.random.default_rng(1).normal(0, 1, (1, 41, 3))
    positions = take.positions.copy()
    positions[start:start + length, take.indices(markers)] = np.nan
    punched = take.with_positions(positions)
    return take, punched, group_events(find_gaps(punched.missing))[0]


def test_targets_at_the_search_rate_match_the_every_frame_targets_on_smooth_motion():
    from core.methods.datadriven import DataDrivenOptions, event_problem

    take, punched, event = _smooth_take_and_event()
    prior = build_prior([take])  # every query frame finds itself: the every-frame targets are the motion
    options = dict(k=1, include_self=False)
    every = event_problem(punched, event, prior, DataDrivenOptions(search_rate=None, **options))
    fast = event_problem(punched, event, prior, DataDrivenOptions(search_rate=30.0, **options))
    L = len(every.query.window)
    assert len(every.neighbours.rows) == L and np.array_equal(fast.neighbours.rows, np.r_[0:L:4, L - 1])
    a, b = every.problem, fast.problem
    u = a.unknown
    assert np.abs(a.pose[u] - b.pose[u]).max() < 0.05  # mm, of positions up to ~1.2 m
    assert np.abs(a.velocity[u] - b.velocity[u]).max() < 1e-3 * np.abs(a.velocity[u]).max()
    assert np.abs(a.acceleration[u] - b.acceleration[u]).max() < 1e-2 * np.abs(a.acceleration[u]).max()
    assert np.allclose(a.weight, b.weight)
    # The observed samples of the window are the problem's fixed samples, untouched by the interpolation.
    assert np.array_equal(np.isnan(a.known), np.isnan(b.known))
    assert np.array_equal(a.known[~u], b.known[~u]) and np.array_equal(b.unknown, u)


def test_to_window_interpolates_through_the_searched_rows():
    from core.methods.datadriven import searched_rows, to_window

    rows = searched_rows(23, 4)
    assert list(rows) == [0, 4, 8, 12, 16, 20, 22]
    frames = np.arange(23.0)
    smooth = np.sin(frames / 10.0)[:, None, None] * np.ones((1, 2, 3))
    variance = np.where(np.arange(23) % 8 == 0, 0.0, 50.0)[:, None] * np.ones((1, 2))
    weight = 1.0 + np.cos(frames / 3.0) ** 2
    pose, vel, acc, var, w = to_window(rows, 23, (smooth[rows], 2 * smooth[rows], 3 * smooth[rows], variance[rows]),
                                       weight[rows])
    assert np.allclose(pose[rows], smooth[rows], rtol=0, atol=1e-12) and np.abs(pose - smooth).max() < 1e-3
    assert np.allclose(acc, 3 * pose) and var.shape == (23, 2) and w.shape == (23,)
    assert var.min() >= 0.0 and np.array_equal(var[rows], variance[rows])  # linear: stays within its samples
    assert np.allclose(w[rows], weight[rows]) and w.min() >= weight.min() - 1e-12
    every = np.arange(23)
    same = to_window(every, 23, (smooth, smooth, smooth, variance), weight)
    assert all(x is y for x, y in zip(same, (smooth, smooth, smooth, variance, weight)))  # every frame: as searched


def test_fill_at_the_search_rate_keeps_observed_samples_bit_identical():
    take, punched, event = _smooth_take_and_event(markers=("LKNE",), start=300, length=61)
    result = fill(punched, method="datadriven", search_rate=30.0)
    observed = ~punched.missing
    assert np.array_equal(result.positions[observed], punched.positions[observed])
    assert result.filled[300:361, take.indices(["LKNE"])].all()


def test_anchor_spreads_of_several_targets_at_once_are_those_of_each_alone():
    """The batched spread (std + 2 % of the mean of each marker's distance to the target over the
    sampled frames) has exactly the values of the straightforward per-target formula."""
    from core.methods.datadriven import _anchor_spread

    rng = np.random.default_rng(0)
    for frames, markers in [(7, 5), (1112, 41), (3001, 26)]:
        coords = np.ascontiguousarray(rng.normal(0, 300, (3, frames, markers)))
        targets = sorted(rng.choice(markers, 4, replace=False).tolist())
        points = coords.transpose(1, 2, 0)  # (frames, markers, 3)
        for row, t in zip(_anchor_spread(coords, targets), targets):
            dist = np.sqrt(((points - points[:, t:t + 1]) ** 2).sum(axis=2))
            assert np.array_equal(row, dist.std(axis=0) + 0.02 * dist.mean(axis=0))


def test_search_eps_must_not_be_negative():
    from core.methods.datadriven import DataDrivenOptions

    assert DataDrivenOptions().search_eps == 0.3
    from core.fill import METHODS

    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="search_eps"):
            METHODS["datadriven"].parse({"search_eps": bad})


def test_local_alignment_of_all_picks_at_once_is_each_fit_on_its_own(take, c3d41_dir):
    """One ``kabsch`` call for every source and anchor set gives the values of one fit per anchor
    set and marker, made alone (each fit is independent)."""
    from core.arrays import kabsch
    from core.gaps import find_gaps, group_events
    from core.methods.datadriven import (DataDrivenOptions, _anchor_groups, _rigid_anchors, align, find_sources,
                                         search)
    from core.c3d_io import read_c3d

    prior = build_prior([read_c3d(str(c3d41_dir / n)) for n in ("02_01.c3d", "cmu_dribble_shoot_basketball.c3d")])
    punched, _ = punch(take, SCENARIOS["both_arms"], 300, 90)
    event = group_events(find_gaps(punched.missing))[0]
    options = DataDrivenOptions(library_penalty=0.5)
    query = find_sources(punched, event, prior, options)
    neighbours = search(query, options)
    assert sum(len(p.rows) > 0 for p in neighbours.picks) == 2  # both sources fill slots
    assert all(len(_anchor_groups(query, p, options)) > 1 for p in neighbours.picks)  # several anchor sets
    got = align(query, neighbours, options, punched.rate)
    want = [np.zeros_like(g) for g in got]
    for pick in neighbours.picks:
        src = pick.source
        p, v, a = src.motion(pick.frames, src.indices(query.event_labels), punched.rate)
        src_vis = src.indices(query.visible)
        for j, m in enumerate(query.markers):
            chosen = _rigid_anchors(src, src.labels.index(query.labels[m]), src_vis, options.anchors)
            query_cols = [query.labels.index(src.labels[c]) for c in chosen]
            r, t = kabsch(src.positions[pick.frames][:, chosen].astype(np.float64),
                          query.window[pick.window_rows][:, query_cols])
            for out, x, shift in zip(want, (p, v, a), (t, 0.0, 0.0)):
                out[pick.rows, pick.slots, j] = np.einsum("nij,nj->ni", r, x[:, j]) + shift
    for g, w in zip(got, want):
        assert np.allclose(g, w, rtol=0, atol=1e-9)
