"""core.gaps (find_gaps, group_events, summarise) against independent plain-Python computations."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_files
from core import read_c3d
from core.gaps import find_gaps, group_events, summarise

REAL_GAPS = data_files("real_gaps")


def runs_by_loop(missing):
    """(marker, start, stop) of every run of True, by walking each column."""
    out = []
    frames, markers = missing.shape
    for m in range(markers):
        start = None
        for f in range(frames):
            if missing[f, m] and start is None:
                start = f
            elif not missing[f, m] and start is not None:
                out.append((m, start, f))
                start = None
        if start is not None:
            out.append((m, start, frames))
    return out


def events_by_union_find(gaps):
    """Connected components of the 'overlaps in time' relation, as sets of (marker, start, stop)."""
    parent = list(range(len(gaps)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, a in enumerate(gaps):
        for j in range(i + 1, len(gaps)):
            b = gaps[j]
            if a[1] < b[2] and b[1] < a[2]:
                parent[root(i)] = root(j)
    groups = {}
    for i, g in enumerate(gaps):
        groups.setdefault(root(i), set()).add(g)
    return sorted((frozenset(s) for s in groups.values()), key=lambda s: min(g[1] for g in s))


def check_against_independent(missing):
    gaps = find_gaps(missing)
    expected = runs_by_loop(missing)
    assert [(g.marker, g.start, g.stop) for g in gaps] == expected
    frames = missing.shape[0]
    for g in gaps:
        assert g.length == g.stop - g.start > 0
        assert g.at_start == (g.start == 0) and g.at_end == (g.stop == frames)
        assert g.is_edge == (g.start == 0 or g.stop == frames)
        assert missing[g.start:g.stop, g.marker].all()
    events = group_events(gaps)
    assert sum(len(e.gaps) for e in events) == len(gaps)
    got = [frozenset((g.marker, g.start, g.stop) for g in e.gaps) for e in events]
    assert sorted(got, key=lambda s: (min(g[1] for g in s), sorted(s))) == \
        sorted(events_by_union_find(expected), key=lambda s: (min(g[1] for g in s), sorted(s)))
    starts = [e.start for e in events]
    assert starts == sorted(starts)
    for e in events:  # no gap of another event overlaps this one's span
        assert e.start == min(g.start for g in e.gaps) and e.stop == max(g.stop for g in e.gaps)
        assert e.markers == tuple(sorted({g.marker for g in e.gaps}))
    for a, b in zip(events, events[1:]):
        assert a.stop <= b.start
    return gaps


@pytest.mark.parametrize("path", REAL_GAPS, ids=lambda p: p.name)
def test_real_gap_files(path):
    take = read_c3d(path)
    missing = take.missing
    gaps = check_against_independent(missing)
    summary = summarise(take.labels, missing, take.rate)
    assert summary.n_frames == take.n_frames and summary.n_markers == take.n_markers
    assert summary.missing_percent == pytest.approx(100.0 * missing.sum() / missing.size)
    assert summary.n_gaps == len(gaps)
    for m, row in enumerate(summary.markers):
        runs = [stop - start for marker, start, stop in runs_by_loop(missing[:, m:m + 1])]
        assert row.label == take.labels[m]
        assert row.missing_percent == pytest.approx(100.0 * missing[:, m].sum() / take.n_frames)
        assert row.n_gaps == len(runs) and row.longest_gap == max(runs, default=0)
    assert summary.longest_gap == max(r.longest_gap for r in summary.markers)


def test_known_figures_of_03_rolling():
    """The data README: 68 markers, 175 Hz, 23 % of samples missing, longest gap 1895 frames."""
    path = next((p for p in REAL_GAPS if p.name == "03_rolling.c3d"), None)
    if path is None:
        pytest.skip("real data not found: ../shared/data/real_gaps")
    take = read_c3d(path)
    summary = summarise(take.labels, take.missing, take.rate)
    assert take.n_markers == 68 and take.rate == 175.0
    assert round(summary.missing_percent) == 23 and summary.longest_gap == 1895


def test_random_masks():
    rng = np.random.default_rng(3)
    for _ in range(30):
        frames, markers = rng.integers(1, 60), rng.integers(1, 8)
        mask = rng.random((frames, markers)) < rng.uniform(0, 1)
        check_against_independent(mask)


def test_edge_cases():
    assert find_gaps(np.zeros((10, 3), bool)) == [] and group_events([]) == []
    full = find_gaps(np.ones((5, 2), bool))
    assert [(g.marker, g.start, g.stop, g.at_start, g.at_end) for g in full] == [(0, 0, 5, True, True),
                                                                                  (1, 0, 5, True, True)]
    assert len(group_events(full)) == 1
    # touching but not overlapping gaps are separate events
    mask = np.zeros((10, 2), bool)
    mask[2:4, 0] = True
    mask[4:6, 1] = True
    assert len(group_events(find_gaps(mask))) == 2
    empty = summarise([], np.zeros((0, 0), bool), 100.0)
    assert empty.n_gaps == 0 and empty.missing_percent == 0.0 and empty.longest_gap == 0
    no_frames = summarise(["A"], np.zeros((0, 1), bool), 100.0)
    assert no_frames.markers[0].missing_percent == 0.0
