"""Gaps (runs of missing samples), gap events (gaps that overlap in time) and take summaries."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arrays import column_runs


@dataclass(frozen=True)
class Gap:
    """Missing samples [start, stop) of one marker (by index into the take's markers)."""

    marker: int
    start: int
    stop: int
    take_frames: int  # length of the whole take in frames, to tell edge gaps

    @property
    def length(self) -> int:
        return self.stop - self.start

    @property
    def at_start(self) -> bool:
        return self.start == 0

    @property
    def at_end(self) -> bool:
        return self.stop == self.take_frames

    @property
    def is_edge(self) -> bool:
        """True when the gap touches the first or last sample (no data on one side)."""
        return self.at_start or self.at_end


@dataclass(frozen=True)
class GapEvent:
    """Gaps of one or more markers that overlap in time and are filled together."""

    gaps: tuple[Gap, ...]

    @property
    def start(self) -> int:
        return min(g.start for g in self.gaps)

    @property
    def stop(self) -> int:
        return max(g.stop for g in self.gaps)

    @property
    def markers(self) -> tuple[int, ...]:
        return tuple(sorted({g.marker for g in self.gaps}))

    def mask(self) -> np.ndarray:
        """(event frames, event markers) bool: True at the event's missing samples."""
        mask = np.zeros((self.stop - self.start, len(self.markers)), dtype=bool)
        column = {m: c for c, m in enumerate(self.markers)}
        for gap in self.gaps:
            mask[gap.start - self.start:gap.stop - self.start, column[gap.marker]] = True
        return mask


def find_gaps(missing: np.ndarray) -> list[Gap]:
    """Every gap in a (frames, markers) missing mask, ordered by marker then start."""
    missing = np.asarray(missing, dtype=bool)
    marker_idx, starts, stops = column_runs(missing)
    return [Gap(int(m), int(a), int(b), missing.shape[0]) for m, a, b in zip(marker_idx, starts, stops)]


def group_events(gaps: list[Gap], min_overlap: float | None = None) -> list[GapEvent]:
    """Group gaps into events, ordered by start.

    Default: gaps that overlap in time, transitively. With ``min_overlap`` (a fraction), two gaps
    join one event only when their overlap is at least that fraction of the longer one (again
    transitively): gaps of a body part hidden together form one event, while a short gap never
    joins a long gap it merely falls inside, so the events of a take with many gaps stay small.
    """
    ordered = sorted(gaps, key=lambda g: (g.start, g.marker))
    if min_overlap is None:
        return _chained(ordered)
    parent = list(range(len(ordered)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    open_gaps: list[int] = []  # indices of gaps that may still overlap the next one
    for i, gap in enumerate(ordered):
        open_gaps = [j for j in open_gaps if ordered[j].stop > gap.start]
        for j in open_gaps:
            other = ordered[j]
            overlap = min(other.stop, gap.stop) - gap.start
            if overlap >= min_overlap * max(other.length, gap.length):
                parent[root(i)] = root(j)
        open_gaps.append(i)
    groups: dict[int, list[Gap]] = {}
    for i, gap in enumerate(ordered):
        groups.setdefault(root(i), []).append(gap)
    events = [GapEvent(tuple(sorted(group, key=lambda g: (g.marker, g.start)))) for group in groups.values()]
    return sorted(events, key=lambda e: (e.start, e.markers))


def _chained(ordered: list[Gap]) -> list[GapEvent]:
    events: list[list[Gap]] = []
    reach = -1
    for gap in ordered:
        if events and gap.start < reach:
            events[-1].append(gap)
            reach = max(reach, gap.stop)
        else:
            events.append([gap])
            reach = gap.stop
    return [GapEvent(tuple(sorted(group, key=lambda g: (g.marker, g.start)))) for group in events]


@dataclass(frozen=True)
class MarkerSummary:
    label: str
    missing_percent: float
    n_gaps: int
    longest_gap: int  # samples


@dataclass(frozen=True)
class TakeSummary:
    n_frames: int
    n_markers: int
    rate: float
    missing_percent: float
    n_gaps: int
    longest_gap: int
    markers: tuple[MarkerSummary, ...]


def summarise(labels: list[str], missing: np.ndarray, rate: float) -> TakeSummary:
    """Missing percentage per marker and overall, gap counts and longest gaps."""
    missing = np.asarray(missing, dtype=bool)
    frames, markers = missing.shape
    gaps = find_gaps(missing)
    counts = np.zeros(markers, dtype=int)
    longest = np.zeros(markers, dtype=int)
    for gap in gaps:
        counts[gap.marker] += 1
        longest[gap.marker] = max(longest[gap.marker], gap.length)
    per_marker = 100.0 * missing.mean(axis=0) if frames else np.zeros(markers)
    rows = tuple(
        MarkerSummary(labels[m], float(per_marker[m]), int(counts[m]), int(longest[m])) for m in range(markers)
    )
    return TakeSummary(
        n_frames=frames,
        n_markers=markers,
        rate=rate,
        missing_percent=float(100.0 * missing.mean()) if missing.size else 0.0,
        n_gaps=len(gaps),
        longest_gap=int(longest.max()) if markers else 0,
        markers=rows,
    )
