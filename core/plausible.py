"""Plausibility of fills against the take's segment model (``core.segments``).

- ``allowed``: which samples of a gap may be filled at all. A sample is *supported* when markers
  rigid with the gapped one (its segment) are visible at that frame. No free extrapolation: a sample
  is filled when at least ``RIGID_SUPPORT`` partners are visible (a rigid fit carries the marker), or
  when some partner is visible and the sample is within ``HORIZON_SECONDS`` of the marker's own
  observed data, or when only other markers are visible (the data-driven and PCA fills' support)
  within ``CORRELATION_HORIZON_SECONDS``, or — in an interior gap, with data on both sides — within
  ``REACH_SECONDS`` of it.
  Every other sample stays missing with a plain-language reason.
- ``project``: moves filled samples until the distances to their rigid partners lie in the learned
  ranges (Gauss-Seidel sweeps of pairwise distance corrections; observed samples never move).
- ``range_excess`` and ``partner_counts``: what the confidence of a filled sample falls with
  (``core.confidence.plausibility_factor``).
"""
from __future__ import annotations

import numpy as np

from .arrays import runs
from .gaps import Gap
from .segments import Segments, excess, pair_distances

RIGID_SUPPORT = 3
HORIZON_SECONDS = 2.0
REACH_SECONDS = 2.0
CORRELATION_HORIZON_SECONDS = 0.5
PROJECTION_STEPS = 300  # Gauss-Seidel sweeps at most; they stop once every range holds to PROJECTION_TOLERANCE_MM
PROJECTION_TOLERANCE_MM = 0.5


def partner_counts(segments: Segments, observed: np.ndarray, marker: int, rows: slice) -> np.ndarray:
    """Per frame of ``rows``, how many rigid partners of ``marker`` are observed."""
    partners = segments.partners(marker)
    if len(partners) == 0:
        return np.zeros(len(range(*rows.indices(observed.shape[0]))), dtype=int)
    return observed[rows][:, partners].sum(axis=1)


def seconds_to_data(gap: Gap, rate: float) -> np.ndarray:
    """Per gap sample, seconds to the nearest observed sample of the marker (edge gaps: one side)."""
    t = np.arange(gap.length)
    before, after = t + 1, gap.length - t
    if gap.at_start and gap.at_end:
        return np.full(gap.length, np.inf)
    if gap.at_start:
        return after / rate
    if gap.at_end:
        return before / rate
    return np.minimum(before, after) / rate


def allowed(segments: Segments, observed: np.ndarray, gap: Gap, rate: float,
            first_frame: int = 1) -> tuple[np.ndarray, str]:
    """(gap.length,) bool: samples that may be filled (module docstring), and why the others may not."""
    count = partner_counts(segments, observed, gap.marker, slice(gap.start, gap.stop))
    seconds = seconds_to_data(gap, rate)
    others = observed[gap.start:gap.stop].sum(axis=1) > 0  # data-driven / PCA support, weaker
    ok = (count >= RIGID_SUPPORT) | ((count >= 1) & (seconds <= HORIZON_SECONDS)) | \
        (others & (seconds <= CORRELATION_HORIZON_SECONDS))
    if not gap.is_edge:
        ok |= seconds <= REACH_SECONDS
    if ok.all():
        return ok, ""
    starts, stops = runs(~ok)
    a, b = int(starts[0]), int(stops[0])
    frames = f"frames {first_frame + gap.start + a}–{first_frame + gap.start + b - 1}"
    if len(segments.partners(gap.marker)) == 0:
        why = f"no marker moves rigidly with this one in the take: nothing supports a fill in {frames}"
    elif (count[a:b] == 0).all():
        why = f"no marker of this segment is visible in {frames}"
    else:
        why = (f"fewer than {RIGID_SUPPORT} markers of this segment are visible in {frames}, more than "
               f"{HORIZON_SECONDS:g} s from this marker's data")
    more = len(starts) - 1
    return ok, why + (f" (and {more} more stretch{'es' if more > 1 else ''})" if more else "")


def project(window: np.ndarray, editable: np.ndarray, segments: Segments, markers,
            steps: int = PROJECTION_STEPS) -> np.ndarray:
    """``window`` (frames, take markers, 3) with the ``editable`` (frames, take markers) samples moved
    so that rigid-pair distances involving ``markers`` lie in their ranges. A pair with both samples
    editable shares the correction; with one, that one takes it all."""
    rows = segments.involving(markers)
    frames = np.flatnonzero(editable.any(axis=1))
    if len(rows) == 0 or len(frames) == 0:
        return window
    frames = frames[_violated(window[frames], editable[frames], segments, rows)]
    if len(frames) == 0:  # every range holds already: the sweeps would move nothing
        return window
    out = window.copy()
    out[frames] = _project_frames(window[frames], editable[frames], segments, rows, steps)
    return out


def _violated(window: np.ndarray, editable: np.ndarray, segments: Segments, rows: np.ndarray) -> np.ndarray:
    """Per frame, whether a pair with an editable sample there is out of its range. The other frames
    are fixed points of the sweeps (nothing moves on them), so they are left out of them."""
    pairs = segments.pairs[rows]
    length = pair_distances(window, pairs)
    out = np.clip(length, segments.low[rows], segments.high[rows]) != length
    out &= np.isfinite(length) & (editable[:, pairs[:, 0]] | editable[:, pairs[:, 1]])
    return out.any(axis=1)


def _project_frames(window: np.ndarray, editable: np.ndarray, segments: Segments, rows: np.ndarray,
                    steps: int) -> np.ndarray:
    """Gauss-Seidel sweeps over the pairs (vectorised over frames): each pair's distance is put back
    into its range at once, so chains of constraints (a whole limb) converge in a few sweeps. A frame
    on which a sweep moved nothing is a fixed point: the next sweeps leave it out. The sweeps work
    marker-major (each marker's frames contiguous), which makes each pair's update several times faster."""
    pairs, low, high = segments.pairs[rows], segments.low[rows], segments.high[rows]
    move = editable[:, pairs[:, 0]], editable[:, pairs[:, 1]]
    order = np.flatnonzero((move[0] | move[1]).any(axis=0))
    both = move[0] & move[1]
    share_a = np.ascontiguousarray(np.where(both, 0.5, move[0].astype(float)).T)  # (pairs, frames)
    share_b = np.ascontiguousarray(np.where(both, 0.5, move[1].astype(float)).T)
    out = np.ascontiguousarray(window.transpose(1, 0, 2))  # (markers, frames, 3), a copy
    # Which samples are missing never changes (a missing partner gets no pull, a missing sample no
    # step): per pair, whether any frame lacks one of its markers.
    gaps = ~np.isfinite(out).all(axis=2)
    alive, z = np.arange(len(window)), out
    plan = _sweep_plan(pairs[order], share_a[order], share_b[order], gaps)
    history: list[float] = []
    for _ in range(steps):
        worst, moved = 0.0, np.zeros(len(alive), dtype=bool)
        for k, i in enumerate(order):
            worst = max(worst, _pair_step(z, pairs[i], low[i], high[i], share_a[i], share_b[i], plan[k], moved))
        history.append(worst)
        # Done, or as far as it gets (10 sweeps gained less than 10 %: the ranges conflict there).
        if worst < PROJECTION_TOLERANCE_MM or (len(history) > 10 and worst > 0.9 * history[-11]):
            break
        if not moved.all():
            out[:, alive] = z
            alive, z = alive[moved], np.ascontiguousarray(z[:, moved])
            share_a, share_b, gaps = share_a[:, moved], share_b[:, moved], gaps[:, moved]
            plan = _sweep_plan(pairs[order], share_a[order], share_b[order], gaps)
    out[:, alive] = z
    return out.transpose(1, 0, 2)


def _sweep_plan(pairs: np.ndarray, share_a: np.ndarray, share_b: np.ndarray, gaps: np.ndarray) -> list[tuple]:
    """Per pair of a sweep, what its update may skip on the current frames: (a sample of the pair
    missing somewhere, how each marker takes the step (0: never, 1: whole on every frame, 2: per
    frame), the frames where either marker may move, None when it is all of them)."""
    missing = (gaps[pairs[:, 0]] | gaps[pairs[:, 1]]).any(axis=1)
    kind_a, kind_b = (np.where(~s.any(axis=1), 0, np.where((s == 1.0).all(axis=1), 1, 2)) for s in (share_a, share_b))
    movable = (share_a + share_b) > 0
    every = movable.all(axis=1)
    return [(bool(missing[k]), (int(kind_a[k]), int(kind_b[k])), None if every[k] else movable[k])
            for k in range(len(pairs))]


def _pair_step(z: np.ndarray, pair: np.ndarray, low: float, high: float, share_a: np.ndarray,
               share_b: np.ndarray, plan: tuple, moved: np.ndarray) -> float:
    """One pair's update of a sweep, in place on ``z`` (markers, frames, 3) and ``moved``; the
    largest correction (mm) on frames where a marker may move."""
    missing, (kind_a, kind_b), movable = plan
    a, b = pair
    diff = z[a] - z[b]
    length = np.sqrt(np.einsum("fc,fc->f", diff, diff))
    delta = np.clip(length, low, high) - length
    if missing:
        seen = np.isfinite(delta)  # a partner missing on a frame: no pull there
        delta[~seen] = 0.0
    if not delta.any():
        return 0.0
    step = diff * (delta / np.maximum(length, 1e-9))[:, None]
    if missing:
        step[~seen] = 0.0
    # 1.0 * step is step and 0.0 * step adds nothing: the same sums as scaling every step by its share.
    if kind_a == 1:
        z[a] += step
    elif kind_a == 2:
        z[a] += share_a[:, None] * step
    if kind_b == 1:
        z[b] -= step
    elif kind_b == 2:
        z[b] -= share_b[:, None] * step
    pulled = delta != 0.0
    if movable is not None:
        pulled &= movable
        moved |= pulled
        return float(np.abs(delta * pulled).max())
    moved |= pulled
    return float(np.abs(delta).max())


def _per_marker(values: np.ndarray, columns: np.ndarray, n_markers: int) -> np.ndarray:
    """Sum of per-pair ``values`` (frames, pairs, ...) into their markers ``columns``: (frames, markers, ...)."""
    frames = values.shape[0]
    flat = values.reshape(frames, len(columns), -1)
    index = (np.arange(frames)[:, None] * n_markers + columns[None, :]).ravel()
    out = np.stack([np.bincount(index, weights=flat[..., k].ravel(), minlength=frames * n_markers)
                    for k in range(flat.shape[2])], axis=-1)
    return out.reshape((frames, n_markers) + values.shape[2:])


def range_excess(window: np.ndarray, segments: Segments, markers, frames: np.ndarray | None = None) -> np.ndarray:
    """(frames, take markers): per sample of ``markers``, the largest excess (mm) of its rigid-pair
    distances over their ranges; 0 elsewhere and where no pair can be measured. ``frames``: a
    (frames,) mask; only those frames are measured (the others stay 0), e.g. the filled ones."""
    out = np.zeros(window.shape[:2])
    rows = segments.involving(markers)
    if len(rows) == 0:
        return out
    pairs = segments.pairs[rows]
    at = np.arange(len(window)) if frames is None else np.flatnonzero(frames)
    over = np.nan_to_num(excess(pair_distances(window[at], pairs), segments.low[rows], segments.high[rows]))
    hit, which = np.nonzero(over)  # usually few: zeros leave ``out`` as it is
    for column in (0, 1):
        np.maximum.at(out, (at[hit], pairs[which, column]), over[hit, which])
    return out

