"""The segment model of a take: which markers move rigidly together, and how far apart they stay.

``find_segments(take)`` learns it from the take itself, for any marker set: for every pair of
labelled markers seen together on enough frames, the distance statistics where both are observed;
a pair whose distance varies by at most ``max_std`` mm, seen together on at least ``MIN_SHARE`` of
the frames showing either, is *rigid* (its two markers sit on one body segment), with an allowed distance range from the observed distances widened by a tolerance.
Clusters are groups of markers rigid with each other pairwise (the segments). For CMU41 labels,
markers sharing a ``markerset.SEGMENTS`` segment are a hint: they count as rigid up to
``hint_std`` mm.

The model serves the fill methods (distance constraints, the plausibility projection, ``rigid``'s
donors), the support test for edge and long gaps (which markers of a segment are visible) and the
report. It is the one source of segments: the named marker set's (``markerset.SEGMENTS``) are read
here only, as hints (``named_mates``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .arrays import statistic_frames
from .markerset import SEGMENTS
from .take import Take

MAX_STD = 8.0  # mm: distance std of a rigid pair
HINT_STD = 20.0  # mm: the same for markers sharing a CMU41 segment
MIN_TOGETHER = 10  # sampled frames a pair must be seen together on
MIN_SHARE = 0.25  # ... and at least this share of the sampled frames showing either of them
TOLERANCE = 3.0  # mm added beyond the observed range (at least one std)
QUANTILE = 0.005  # the range spans these quantiles of the observed distances
SAMPLE_FRAMES = 400  # evenly spaced frames the statistics are taken over (keeps long takes fast)
PRUNE_STEP = 4  # every 4th sampled frame first rules out the pairs that cannot be rigid (``_may_be_rigid``)


@dataclass(frozen=True)
class Segments:
    """Rigid marker pairs of a take and their distance ranges (mm), and the clusters they form.

    pairs: (n, 2) marker indices, a < b; mean, std: distance statistics where both are observed;
    low, high: the allowed range; clusters: tuples of marker indices, each pairwise rigid.
    """

    labels: tuple[str, ...]
    pairs: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    low: np.ndarray
    high: np.ndarray
    clusters: tuple[tuple[int, ...], ...]

    def partners(self, marker: int) -> np.ndarray:
        """Markers rigid with ``marker``, most rigid first."""
        rows = np.flatnonzero((self.pairs == marker).any(axis=1))
        rows = rows[np.argsort(self.std[rows], kind="stable")]
        other = self.pairs[rows]
        return np.where(other[:, 0] == marker, other[:, 1], other[:, 0])

    def involving(self, markers) -> np.ndarray:
        """Indices of the pairs with at least one marker in ``markers``."""
        chosen = np.zeros(len(self.labels), dtype=bool)
        chosen[list(markers)] = True
        return np.flatnonzero(chosen[self.pairs].any(axis=1))

    def cluster_of(self, marker: int) -> tuple[int, ...]:
        """The largest cluster holding ``marker`` (just the marker when it has no rigid partner)."""
        holding = [c for c in self.clusters if marker in c]
        return max(holding, key=len) if holding else (marker,)


def pair_distances(positions: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(frames, pairs) distances between the pairs' markers, NaN where either is missing."""
    if len(pairs) == 0:
        return np.zeros((len(positions), 0))
    used, local = np.unique(pairs, return_inverse=True)
    local = local.reshape(pairs.shape)
    coords = np.ascontiguousarray(np.moveaxis(positions[:, used], -1, 0))
    return _lengths(coords, local[:, 0], local[:, 1])


def excess(distances: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """How far (mm) each distance lies outside its range [low, high]; 0 inside, NaN stays NaN."""
    return np.maximum(low - distances, 0.0) + np.maximum(distances - high, 0.0)


def find_segments(take: Take, max_std: float = MAX_STD, hint_std: float = HINT_STD,
                  min_together: int = MIN_TOGETHER) -> Segments:
    """The take's rigid pairs, their distance ranges and clusters (module docstring)."""
    labelled = np.flatnonzero(~np.asarray(take.unlabelled, dtype=bool))
    sample = take.positions[statistic_frames(take.n_frames, SAMPLE_FRAMES)][:, labelled]
    a, b = np.triu_indices(len(labelled), k=1)
    limit = np.full(len(a), float(max_std))
    limit[_hinted(take.labels, labelled, a, b)] = max(max_std, hint_std)
    coords = np.ascontiguousarray(sample.transpose(2, 0, 1))  # (3, frames, markers)
    keep = _may_be_rigid(coords, a, b, limit)
    a, b, limit = a[keep], b[keep], limit[keep]
    d = _lengths(coords, a, b)  # (frames, candidate pairs)
    seen = np.isfinite(d)
    count = seen.sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.where(seen, d, 0.0).sum(axis=0) / np.maximum(count, 1)
        std = np.sqrt((np.where(seen, d - mean, 0.0) ** 2).sum(axis=0) / np.maximum(count, 1))
    # Seen together on a fair share of the frames showing either: a pair seen together only while
    # the subject holds still looks rigid without being so.
    either = (np.isfinite(sample[:, a, 0]) | np.isfinite(sample[:, b, 0])).sum(axis=0)
    rigid = (count >= min_together) & (std <= limit) & (count >= MIN_SHARE * either)
    idx = np.flatnonzero(rigid)
    ordered = np.sort(d[:, idx], axis=0)  # NaN sort last: the seen distances come first
    last = count[idx] - 1
    columns = np.arange(len(idx))
    lo_q = ordered[np.floor(QUANTILE * last).astype(int), columns]
    hi_q = ordered[np.ceil((1 - QUANTILE) * last).astype(int), columns]
    margin = np.maximum(TOLERANCE, std[idx])
    pairs = np.stack([labelled[a[idx]], labelled[b[idx]]], axis=1) if len(idx) else np.zeros((0, 2), int)
    clusters = _clusters(pairs, std[idx], take.n_markers)
    return Segments(tuple(take.labels), pairs.astype(int), mean[idx], std[idx],
                    np.maximum(lo_q - margin, 0.0), hi_q + margin, clusters)


def _lengths(coords: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(frames, pairs) distances between markers ``a`` and ``b`` of ``coords`` (3, frames, markers):
    the same sums as ``np.linalg.norm`` over the last axis (x² + y² + z² in that order), a
    coordinate at a time on contiguous rows, several times faster."""
    total = None
    for axis in coords:
        diff = axis[:, a] - axis[:, b]
        total = diff * diff if total is None else total + diff * diff
    return np.sqrt(total)


def _may_be_rigid(coords: np.ndarray, a: np.ndarray, b: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """False for candidate pairs that cannot be rigid, judged on every ``PRUNE_STEP``-th sampled frame.

    Exact, not a heuristic: the seen frames of the subsample are among the seen frames of the whole
    sample, and a sum of squared deviations over a subset is smallest about the subset's own mean,
    so count · var (whole sample) >= count_sub · var_sub. A pair with count_sub · var_sub >
    count · limit² therefore has a whole-sample std above its limit (count <= the sample's length).
    """
    d = _lengths(coords[:, ::PRUNE_STEP], a, b)
    seen = np.isfinite(d)
    count = seen.sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.where(seen, d, 0.0).sum(axis=0) / np.maximum(count, 1)
        spread = (np.where(seen, d - mean, 0.0) ** 2).sum(axis=0)  # count_sub · var_sub
    # A margin of one part in a million keeps rounding from pruning a pair at its limit.
    return spread <= coords.shape[1] * limit ** 2 * (1.0 + 1e-6)


def named_mates(label: str) -> set[str]:
    """Labels sharing a named (CMU41) segment with ``label``: the hint (empty outside the marker set)."""
    return {other for members in SEGMENTS.values() if label in members for other in members} - {label}


def _hinted(labels, labelled: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Candidate pairs whose labels share a CMU41 segment."""
    names = [labels[i] for i in labelled]
    member = np.array([[name in members for members in SEGMENTS.values()] for name in names],
                      dtype=bool).reshape(len(names), len(SEGMENTS))  # (labelled markers, segments)
    return (member[a] & member[b]).any(axis=1)


def _clusters(pairs: np.ndarray, std: np.ndarray, n_markers: int) -> tuple[tuple[int, ...], ...]:
    """Per marker, a greedy clique of rigid partners (most rigid first); distinct clusters only."""
    rigid = np.zeros((n_markers, n_markers), dtype=bool)
    order = np.full((n_markers, n_markers), np.inf)
    if len(pairs):
        rigid[pairs[:, 0], pairs[:, 1]] = rigid[pairs[:, 1], pairs[:, 0]] = True
        order[pairs[:, 0], pairs[:, 1]] = order[pairs[:, 1], pairs[:, 0]] = std
    found: set[tuple[int, ...]] = set()
    for m in range(n_markers):
        if not rigid[m].any():
            continue
        members = [m]
        ranked = np.argsort(order[m], kind="stable")[:int(rigid[m].sum())]  # the partners (inf sorts last)
        for j in ranked:
            if rigid[j, members].all():
                members.append(int(j))
        found.add(tuple(sorted(members)))
    return tuple(sorted(found))
