"""The segment model and the plausibility rules of every fill: support, projection, confidence, limits."""
import numpy as np
import pytest

from core.fill import FillSettings, fill
from core.segments import excess, find_segments, pair_distances
from core.take import Take

RATE = 100.0


def _rotations(t: np.ndarray, speed: float) -> np.ndarray:
    a, b = speed * t, 0.7 * speed * t
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    rz = np.stack([ca, -sa, 0 * t, sa, ca, 0 * t, 0 * t, 0 * t, 1 + 0 * t], 1).reshape(-1, 3, 3)
    rx = np.stack([1 + 0 * t, 0 * t, 0 * t, 0 * t, cb, -sb, 0 * t, sb, cb], 1).reshape(-1, 3, 3)
    return rz @ rx


def two_bodies(frames: int = 600, seed: int = 0) -> Take:
    """Markers A-D on one rigid body, E-G on another moving independently, and a free marker H."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / RATE
    first = rng.normal(0, 80, (4, 3))
    second = rng.normal(0, 60, (3, 3))
    centre1 = np.stack([400 * np.sin(0.5 * t), 300 * np.cos(0.3 * t), 1000 + 0 * t], 1)
    centre2 = np.stack([300 * np.cos(0.8 * t), 500 * np.sin(0.4 * t), 800 + 100 * np.sin(t)], 1)
    body1 = np.einsum("fij,mj->fmi", _rotations(t, 1.1), first) + centre1[:, None]
    body2 = np.einsum("fij,mj->fmi", _rotations(t, -0.6), second) + centre2[:, None]
    free = np.stack([600 * np.sin(1.3 * t), 200 * np.cos(2.1 * t), 500 + 300 * np.sin(0.9 * t)], 1)[:, None]
    return Take(list("ABCDEFGH"), np.concatenate([body1, body2, free], axis=1), RATE)


def test_segments_of_a_synthetic_rigid_body():
    take = two_bodies()
    segments = find_segments(take)
    pairs = {tuple(sorted(take.labels[i] for i in p)) for p in segments.pairs}
    within = {(a, b) for group in ("ABCD", "EFG") for i, a in enumerate(group) for b in group[i + 1:]}
    assert pairs == within
    assert set(segments.clusters) == {(0, 1, 2, 3), (4, 5, 6)}
    d = pair_distances(take.positions, segments.pairs)
    assert np.allclose(d, segments.mean, atol=1e-6) and np.allclose(segments.std, 0, atol=1e-6)
    assert (excess(d, segments.low, segments.high) == 0).all()
    assert list(segments.partners(0)) and set(segments.partners(7)) == set()


def _reference_rigid_pairs(take: Take, max_std: float = 8.0, hint_std: float = 20.0):
    """Every candidate pair's statistics over the sampled frames, no pruning: the rigid pairs and their std."""
    from core.arrays import statistic_frames
    from core.segments import MIN_SHARE, MIN_TOGETHER, SAMPLE_FRAMES, _hinted

    labelled = np.flatnonzero(~np.asarray(take.unlabelled, dtype=bool))
    sample = take.positions[statistic_frames(take.n_frames, SAMPLE_FRAMES)][:, labelled]
    a, b = np.triu_indices(len(labelled), k=1)
    d = np.linalg.norm(sample[:, a] - sample[:, b], axis=2)
    seen = np.isfinite(d)
    count = seen.sum(axis=0)
    std = np.array([np.std(d[seen[:, j], j]) if count[j] else np.nan for j in range(len(a))])
    limit = np.where(_hinted(take.labels, labelled, a, b), hint_std, max_std)
    either = (np.isfinite(sample[:, a, 0]) | np.isfinite(sample[:, b, 0])).sum(axis=0)
    rigid = (count >= MIN_TOGETHER) & (std <= limit) & (count >= MIN_SHARE * either)
    return np.stack([labelled[a[rigid]], labelled[b[rigid]]], axis=1), std[rigid]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pruned_pair_search_finds_every_rigid_pair(seed):
    """Pairs ruled out on a frame subsample (``_may_be_rigid``) are never rigid: the same pairs as
    computing every pair in full, also for pairs jittering around the std limit and with holes."""
    take = two_bodies(frames=2000, seed=seed)
    rng = np.random.default_rng(seed)
    positions = take.positions + rng.normal(0, 1, take.positions.shape) * np.linspace(0, 9, 8)[None, :, None]
    positions[rng.random(positions.shape[:2]) < 0.2] = np.nan
    jittered = take.with_positions(positions)
    segments = find_segments(jittered)
    pairs, std = _reference_rigid_pairs(jittered)
    assert len(pairs) >= 3 and np.array_equal(segments.pairs, pairs)
    assert np.allclose(segments.std, std, rtol=1e-12, atol=1e-12)
    for limit in np.linspace(1.0, 12.0, 45):  # limits falling among the pairs' spreads
        assert np.array_equal(find_segments(jittered, max_std=limit).pairs,
                              _reference_rigid_pairs(jittered, max_std=limit)[0])


def test_pruned_pair_search_on_a_real_take(c3d41_dir):
    from core.c3d_io import read_c3d

    take = read_c3d(str(c3d41_dir / "85_02.c3d"))
    segments = find_segments(take)
    pairs, std = _reference_rigid_pairs(take)
    assert len(pairs) > 20 and np.array_equal(segments.pairs, pairs)
    assert np.allclose(segments.std, std, rtol=1e-12, atol=1e-12)


def test_segments_in_any_marker_set_with_partial_visibility():
    take = two_bodies()
    positions = take.positions.copy()
    positions[:300, 1] = np.nan  # B seen only in the second half: still rigid with A, C, D
    segments = find_segments(take.with_positions(positions))
    assert 1 in {int(m) for m in segments.cluster_of(0)}


def test_edge_gap_without_support_stays_missing_with_its_reason():
    take = two_bodies()
    positions = take.positions.copy()
    positions[:250, 0:4] = np.nan  # the whole first body unseen for 2.5 s at the start
    result = fill(take.with_positions(positions), method="auto")
    report = next(r for r in result.reports if r.marker == "A")
    assert not report.filled
    assert report.reason.startswith("no marker of this segment is visible in frames 1–")
    # Next to the data the edge gap is filled from the markers seen meanwhile (a short horizon) ...
    assert result.filled[200:250, 0].all()
    # ... never far from it.
    assert not result.filled[:100, 0].any()


def test_edge_gap_carried_by_visible_segment_markers_is_filled_whole():
    take = two_bodies()
    positions = take.positions.copy()
    positions[:400, 0] = np.nan  # B, C, D visible throughout: a rigid fit carries A
    result = fill(take.with_positions(positions), method="auto")
    assert result.reports[0].filled
    assert np.abs(result.positions[:400, 0] - take.positions[:400, 0]).max() < 1e-3


def test_one_frame_interior_gap_is_filled_even_inside_long_gaps_of_others():
    take = two_bodies()
    positions = take.positions.copy()
    positions[:350, 4:7] = np.nan  # the second body's leading edge gap (unsupported, stays missing)
    positions[200, 7] = np.nan  # a 1-frame gap of H, inside it in time
    positions[300, 0] = np.nan  # and one of A
    for method in ("auto", "datadriven", "pca", "spline", "linear"):
        result = fill(take.with_positions(positions), method=method)
        assert result.filled[200, 7] and result.filled[300, 0], method


def test_projection_brings_other_methods_into_the_distance_ranges():
    take = two_bodies()
    positions = take.positions.copy()
    positions[100:300, 0] = np.nan  # linear cuts the chord of a rotating body: distances shrink
    gappy = take.with_positions(positions)
    raw = positions.copy()
    t = (np.arange(100, 300) - 99) / 201.0
    raw[100:300, 0] = positions[99, 0] + t[:, None] * (positions[300, 0] - positions[99, 0])
    segments = gappy.segments
    rows = segments.involving([0])
    before = excess(pair_distances(raw, segments.pairs[rows]), segments.low[rows], segments.high[rows])
    result = fill(gappy, method="linear")
    after = excess(pair_distances(result.positions, segments.pairs[rows]), segments.low[rows], segments.high[rows])
    assert np.nanmax(before) > 20 and np.nanmax(after) < 0.05 * np.nanmax(before)
    assert np.array_equal(result.positions[~gappy.missing], positions[~gappy.missing])


def test_segment_term_reduces_the_datadriven_violation():
    take = two_bodies()
    positions = take.positions.copy()
    positions[150:260, 0:2] = np.nan  # two markers of the first body: each other's partner
    gappy = take.with_positions(positions)
    segments = gappy.segments
    rows = segments.involving([0, 1])

    def worst(result):
        d = pair_distances(result.positions[150:260], segments.pairs[rows])
        return np.nanmean(excess(d, segments.low[rows], segments.high[rows]))

    # Without the fill's projection the energy's own term must do the work: compare the method itself.
    from core.fill import METHODS
    from core.gaps import find_gaps, group_events

    event = group_events(find_gaps(gappy.missing))[0]
    plain = METHODS["datadriven"](gappy, event, segment_weight=0.0)
    constrained = METHODS["datadriven"](gappy, event)
    window = gappy.positions[150:260].copy()

    def violation(answer):
        z = window.copy()
        z[:, [0, 1]] = answer.positions
        return np.nanmean(excess(pair_distances(z, segments.pairs[rows]), segments.low[rows], segments.high[rows]))

    assert violation(constrained) < 0.5 * violation(plain)
    assert worst(fill(gappy, method="datadriven")) <= violation(constrained) + 1e-9


def test_low_confidence_is_reported_with_its_numbers_and_min_confidence_leaves_it():
    take = two_bodies()
    positions = take.positions.copy()
    positions[-45:, 7] = np.nan  # the free marker's trailing gap: no partner, extrapolated 0.45 s
    gappy = take.with_positions(positions)
    result = fill(gappy, method="pca")
    report = result.reports[0]
    assert report.filled and report.low_confidence, report.info
    for key in ("confidence_mean", "confidence_min", "range_excess_max_mm", "unsupported_samples"):
        assert key in report.info
    assert report.info["low_confidence"] is True and report.info["unsupported_samples"] == 45
    assert result.low_confidence == [report]
    kept = fill(gappy, method="pca", settings=FillSettings(min_confidence=0.5))
    assert not kept.reports[0].filled and "below the minimum 0.5" in kept.reports[0].reason
    assert not kept.filled.any() and np.isnan(kept.positions[-45:, 7]).all()


def test_time_limit_falls_back_to_the_cheap_methods_with_a_note():
    take = two_bodies()
    positions = take.positions.copy()
    positions[100:120, 0] = np.nan
    positions[300:330, 5] = np.nan
    calls = []
    result = fill(take.with_positions(positions), method="auto", settings=FillSettings(time_limit=0.0),
                  progress=lambda done, total: calls.append((done, total)) or True)
    assert all(r.filled for r in result.reports)
    assert result.notes and "time limit" in result.notes[0]
    assert all(r.method in ("rigid", "linear", "rigid+linear") and "time limit" in r.info["note"] for r in result.reports)
    assert calls[-1] == (2, 2)


@pytest.mark.parametrize("bad", [float("nan"), -1.0])
def test_bad_limits_are_refused(bad):
    with pytest.raises(ValueError, match="time_limit"):
        FillSettings(time_limit=bad)
    with pytest.raises(ValueError, match="min_confidence"):
        FillSettings(min_confidence=bad)


def test_low_confidence_reaches_the_report_json_rows():
    from core.cli.fill import report_rows

    take = two_bodies()
    positions = take.positions.copy()
    positions[-45:, 7] = np.nan
    gappy = take.with_positions(positions)
    rows = report_rows(gappy, fill(gappy, method="pca"))
    assert rows[0]["low_confidence"] is True and rows[0]["info"]["confidence_mean"] < 0.3


def test_projection_ignores_missing_partners():
    from core.plausible import project

    take = two_bodies()
    window = take.positions[:50].copy()
    window[:25, 1] = np.nan  # a partner missing on half the frames
    window[:, 0] += 30.0  # A pushed out of its ranges
    editable = np.zeros(window.shape[:2], dtype=bool)
    editable[:, 0] = True
    out = project(window, editable, take.segments, [0])
    assert np.isfinite(out[:, 0]).all() and np.isnan(out[:25, 1]).all()
    assert np.abs(out[:, 0] - take.positions[:50, 0]).max() < np.abs(window[:, 0] - take.positions[:50, 0]).max()


def test_projection_sweeps_only_the_frames_out_of_range_with_the_same_result():
    from core.plausible import _project_frames, project

    take = two_bodies()
    segments = take.segments
    window = take.positions[:80].copy()
    editable = np.zeros(window.shape[:2], dtype=bool)
    editable[:, 0] = True
    assert project(window, editable, segments, [0]) is window  # every range holds: nothing to sweep
    window[20:40, 0] += 30.0  # A out of its ranges on 20 frames only
    out = project(window, editable, segments, [0])
    everywhere = _project_frames(window, editable, segments, segments.involving([0]), 300)
    np.testing.assert_array_equal(out, everywhere)  # the frames in range are fixed points of the sweeps
    np.testing.assert_array_equal(out[:20], window[:20])


def test_range_excess_on_chosen_frames_matches_the_whole_window():
    from core.plausible import range_excess

    take = two_bodies()
    segments = find_segments(take)
    bent = take.positions.copy()
    bent[100:140, 0] += 30.0  # A pulled off its body on frames 100-139
    whole = range_excess(bent, segments, [0, 1])
    assert whole[100:140, 0].min() > 10.0
    chosen = np.zeros(len(bent), dtype=bool)
    chosen[90:120] = True
    part = range_excess(bent, segments, [0, 1], frames=chosen)
    assert np.array_equal(part[chosen], whole[chosen]) and not part[~chosen].any()


def test_pairs_involving_markers_are_those_with_either_end_among_them():
    segments = find_segments(two_bodies())
    for markers in ([0], [4, 7], [7], list(range(8)), []):
        expected = np.flatnonzero(np.isin(segments.pairs, markers).any(axis=1))
        assert np.array_equal(segments.involving(markers), expected)
    assert len(segments.involving([7])) == 0  # the free marker has no rigid partner


def _plain_sweeps(window, editable, segments, rows, steps):
    """The projection's sweeps as first written (d618ba0): every pair's update scales its step by
    each marker's share and masks missing partners on every frame."""
    from core.plausible import PROJECTION_TOLERANCE_MM

    pairs, low, high = segments.pairs[rows], segments.low[rows], segments.high[rows]
    move = editable[:, pairs[:, 0]], editable[:, pairs[:, 1]]
    order = np.flatnonzero((move[0] | move[1]).any(axis=0))
    both = move[0] & move[1]
    share_a = np.ascontiguousarray(np.where(both, 0.5, move[0].astype(float)).T)
    share_b = np.ascontiguousarray(np.where(both, 0.5, move[1].astype(float)).T)
    out = np.ascontiguousarray(window.transpose(1, 0, 2))
    alive, z, history = np.arange(len(window)), out, []
    for _ in range(steps):
        worst, moved = 0.0, np.zeros(len(alive), dtype=bool)
        for i in order:
            a, b = pairs[i]
            diff = z[a] - z[b]
            length = np.sqrt(np.einsum("fc,fc->f", diff, diff))
            delta = np.clip(length, low[i], high[i]) - length
            seen = np.isfinite(delta)
            delta[~seen] = 0.0
            if not delta.any():
                continue
            step = diff * (delta / np.maximum(length, 1e-9))[:, None]
            step[~seen] = 0.0
            z[a] += share_a[i, :, None] * step
            z[b] -= share_b[i, :, None] * step
            pulled = (delta != 0.0) & (share_a[i] + share_b[i] > 0)
            moved |= pulled
            worst = max(worst, float(np.abs(delta * pulled).max()))
        history.append(worst)
        if worst < PROJECTION_TOLERANCE_MM or (len(history) > 10 and worst > 0.9 * history[-11]):
            break
        if not moved.all():
            out[:, alive] = z
            alive, z = alive[moved], np.ascontiguousarray(z[:, moved])
            share_a, share_b = share_a[:, moved], share_b[:, moved]
    out[:, alive] = z
    return out.transpose(1, 0, 2)


@pytest.mark.parametrize("steps", [1, 300])
def test_projection_sweeps_skip_only_work_that_changes_nothing(steps):
    """Bit for bit the plain sweeps, with missing partners, markers editable on some frames (shares
    0.5 and 1) and frames dropping out as they converge."""
    from core.plausible import _project_frames

    take = two_bodies(frames=200, seed=3)
    segments = take.segments
    rng = np.random.default_rng(5)
    window = take.positions.copy()
    window[:, [0, 1, 4]] += rng.normal(0.0, 15.0, (200, 3, 3))  # out of range by various amounts
    window[30:60, 2] = np.nan  # a partner missing
    editable = np.zeros(window.shape[:2], dtype=bool)
    editable[:, 0] = True
    editable[50:150, 1] = True  # both editable there: shares of 0.5
    editable[::3, 4] = True
    rows = segments.involving([0, 1, 4])
    got = _project_frames(window, editable, segments, rows, steps)
    np.testing.assert_array_equal(got, _plain_sweeps(window, editable, segments, rows, steps))
    assert not np.array_equal(got, window, equal_nan=True)
