"""``datadriven``: Baumann et al. 2011 — prior database + kNN search + energy minimisation.

For one gap event, in four stages driven by one ``DataDrivenOptions``:
1. sources (``find_sources``): the visible set m (markers observed on every frame of the event window,
   not event markers, present in every prior source) and its reliable features m~ ∧ m (paper
   Table 1); the library prior and, with ``include_self``, the take's own complete frames away from
   its gaps, so a take with no library still gets a data-driven fill;
2. ``search``: the window frames at ``search_rate`` Hz (every frame when None; always the first and
   last) are normalised (``core.normalise``) and their k nearest prior poses are searched
   (``core.search``) in every source (library distances times ``library_penalty``);
3. ``align``: the neighbours' positions, velocities and accelerations of the event markers are mapped
   into the query's world frame — per event marker a rigid fit of each neighbour to the query on the
   ``anchors`` visible markers most rigidly linked to that marker — and averaged into per-frame
   targets (Gaussian distance weights with
   ``kernel``; ``spread`` trusts the pose term where the neighbours agree, factor s² / (s² + variance))
   at the searched frames (``mean_targets``), then interpolated to every window frame (``to_window``:
   cubic splines for the targets, linear for the variance and the weights);
4. ``event_problem``: the energy (``core.energy``) with the observed border samples fixed, minimised
   exactly by the banded solver (default) or by the paper's multi-resolution gradient descent.

The paper's configuration is ``kernel=False, w_smooth=1, spread=None, library_penalty=1`` with its
body-frame (heading) alignment instead of the local one; that alignment, the local ridge regression
and segment distance terms in the energy were measured as variants and live in
``scripts/datadriven_variants.py`` (docs/measurements.md). Large priors (> ``reduce_above`` frames) are searched in a PCA-reduced space:
``oversample * k`` candidates found approximately (``search_eps``) and re-ranked exactly. The
measurements behind each default: docs/measurements.md, docs/design.md#departures-from-the-paper
and docs/speed.md (targets at the search rate, ``reduce_above``, ``search_eps``).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from numbers import Integral, Real
from typing import ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from ..arrays import dilate, kabsch
from ..constraints import Interval, StrOptions
from ..energy import Problem
from ..fill import CannotFill, EventFill, register_method
from ..gaps import GapEvent, group_events
from ..markerset import RELIABLE
from ..normalise import frame_transforms, from_z_up, normalisation_set, normalise, to_z_up, vertical_axis
from ..plausible import project
from ..prior import Prior, frames_prior
from ..search import Index, get_index
from ..search import query as search_query
from ..segments import Segments
from ..solvers import solve_banded, solve_gradient
from ..take import Take
from ..take_cache import OWN_PRIORS, VERTICAL_AXIS

PAD = 2  # observed samples each side of the event used by the finite differences
MIN_OWN = 30  # observed frames a marker needs in the take to be learnt from its own frames
MIN_OWN_FRAMES = 100  # own prior frames worth searching; fewer visible markers are used to reach it
# The soft segment-distance term: weight relative to the pose term, and majorise-minimise steps.
SEGMENT_WEIGHT = 10.0
SEGMENT_STEPS = 3
SOLVERS = ("banded", "gradient")


@dataclass(frozen=True)
class DataDrivenOptions:
    """Options of the data-driven fill (module docstring). w_smooth None: 1 for one marker, 5 for more."""

    _parameter_constraints: ClassVar[dict] = {
        "k": [Interval(Integral, 1, None, closed="left")],
        "include_self": [bool],
        "self_margin": [Interval(Real, 0, None, closed="left")],
        "anchors": [Interval(Integral, 3, None, closed="left")],
        "kernel": [bool],
        "spread": [Interval(Real, 0, None, closed="neither"), None],
        "library_penalty": [Interval(Real, 0, None, closed="neither")],
        "w_pose": [Interval(Real, 0, None, closed="left")],
        "w_motion": [Interval(Real, 0, None, closed="left")],
        "w_smooth": [Interval(Real, 0, None, closed="left"), None],
        "segment_weight": [Interval(Real, 0, None, closed="left")],
        "segment_steps": [Interval(Integral, 0, None, closed="left")],
        "reduce": [Interval(Integral, 1, None, closed="left"), None],
        "oversample": [Interval(Integral, 1, None, closed="left")],
        "search_eps": [Interval(Real, 0, None, closed="left")],
        "search_rate": [Interval(Real, 0, None, closed="neither"), None],
        "reduce_above": [Interval(Integral, 0, None, closed="left")],
        "search_workers": [Interval(Integral, 1, None, closed="left")],
        "solver": [StrOptions(SOLVERS)],
        "levels": [Interval(Integral, 1, None, closed="left")],
    }

    k: int = 16
    include_self: bool = True
    self_margin: float = 0.05  # seconds kept between the take's own prior frames and its gaps
    anchors: int = 4
    kernel: bool = True
    spread: float | None = 80.0
    library_penalty: float = 1.5
    w_pose: float = 1.0
    w_motion: float = 1.0
    w_smooth: float | None = None
    segment_weight: float = SEGMENT_WEIGHT
    segment_steps: int = SEGMENT_STEPS
    reduce: int | None = 12
    oversample: int = 4
    search_eps: float = 0.3  # approximate candidates of a PCA-reduced index (core.search.query's eps)
    search_rate: float | None = 30.0
    reduce_above: int = 10_000
    search_workers: int = 1  # threads of each kd-tree query (fill's ``workers`` runs events in parallel)
    solver: str = "banded"
    levels: int = 3


def _own_prior(take: Take, labels: list[str], up: int, margin: int) -> Prior | None:
    """``_self_prior``, once per take and marker set (the events of one fill share the take: a
    visible set seen before reuses its prior and kd-trees; ``OWN_PRIORS`` bounds how many are kept)."""
    return take.cache.get(OWN_PRIORS, (tuple(labels), up, margin), lambda: _self_prior(take, labels, up, margin))


def _self_prior(take: Take, labels: list[str], up: int, margin: int) -> Prior | None:
    """The take's own complete frames (over ``labels``) at least ``margin`` samples from any missing one."""
    cols = take.indices(labels)
    near = dilate(take.missing[:, cols].any(axis=1), margin)  # the cached mask: no copy of positions
    if near.all():
        return None
    prior = frames_prior(take, labels, ~near, up)
    return prior if prior.n_frames else None


def _own_visible(take: Take, markers: list[int], visible: list[str], margin: int) -> list[str]:
    """The visible markers the take's own prior frames can use: all of them when at least
    ``MIN_OWN_FRAMES`` frames show them with the event markers, else a set that keeps that many (or
    half the frames showing the event markers, if fewer), adding the markers seen most often with
    the event markers first (a take with many gaps rarely shows every marker at once)."""
    observed = ~take.missing
    usable = lambda mask: ~dilate(~mask, margin)  # noqa: E731 (frames at least ``margin`` from a gap)
    base = observed[:, markers].all(axis=1)
    columns = take.indices(visible)
    if usable(base & observed[:, columns].all(axis=1)).sum() >= MIN_OWN_FRAMES:
        return visible
    need = min(MIN_OWN_FRAMES, max(PAD + 1, int(usable(base).sum()) // 2))
    together = (observed[:, columns] & base[:, None]).sum(axis=0)
    chosen, mask = [], base
    for j in np.argsort(-together, kind="stable"):
        trial = mask & observed[:, columns[j]]
        if usable(trial).sum() >= need:
            chosen.append(j)
            mask = trial
    return [visible[j] for j in sorted(chosen)] or visible


def _rigid_anchors(prior: Prior, target: int, candidates: list[int], n: int) -> list[int]:
    """The ``n`` candidate markers whose distance to ``target`` varies least over the prior's frames."""
    spread = _anchor_spreads(prior, [target])[0][list(candidates)]
    return [candidates[i] for i in np.argsort(spread)[:n]]


def _anchor_spreads(prior: Prior, targets: list[int]) -> list[np.ndarray]:
    """``_anchor_spread`` of every marker to each of ``targets``, cached in ``prior.cache`` per target
    (any candidate set then only sorts); the targets not cached yet are computed together."""
    if "anchor sample" not in prior.cache:  # (3, frames, markers): each coordinate contiguous
        step = max(1, prior.n_frames // 1000)
        sample = prior.positions[::step].astype(np.float64)
        prior.cache["anchor sample"] = np.ascontiguousarray(sample.transpose(2, 0, 1))
    todo = sorted({t for t in targets if ("anchor spread", t) not in prior.cache})
    if todo:
        for t, spread in zip(todo, _anchor_spread(prior.cache["anchor sample"], todo)):
            prior.cache[("anchor spread", t)] = spread
    return [prior.cache[("anchor spread", t)] for t in targets]


def _anchor_spread(coords: np.ndarray, targets: list[int]) -> np.ndarray:
    """(targets, markers): how much each marker's distance to each of ``targets`` varies over the
    sampled frames ``coords`` (3, frames, markers): std + 2 % of the mean (near markers preferred
    when equally rigid). Two (frames, markers) buffers serve every target."""
    n = coords.shape[1]
    out = np.empty((len(targets), coords.shape[2]))
    diff, dist = np.empty(coords.shape[1:]), np.empty(coords.shape[1:])
    for row, t in zip(out, targets):
        for c, axis in enumerate(coords):  # x² + y² + z² in that order, as np.linalg.norm sums them
            np.subtract(axis, axis[:, t:t + 1], out=diff if c else dist)
            if c:
                np.multiply(diff, diff, out=diff)
                dist += diff
            else:
                np.multiply(dist, dist, out=dist)
        np.sqrt(dist, out=dist)
        mean = dist.sum(axis=0) / n  # the values of dist.mean(axis=0), and of std's own mean
        dist -= mean
        np.multiply(dist, dist, out=dist)
        row[:] = np.sqrt(dist.sum(axis=0) / n) + 0.02 * mean
    return out


@dataclass(frozen=True)
class Query:
    """Stage 1 (sources): the event's window in Z-up and what it is searched with."""

    window: np.ndarray  # (L, take markers, 3) take positions of the window, Z-up
    window_start: int  # take frame of the window's first sample
    up: int  # vertical axis of the take
    rate: float
    markers: tuple[int, ...]  # event markers
    event_labels: tuple[str, ...]
    visible: tuple[str, ...]  # markers observed throughout the window (the visible set m)
    features: tuple[str, ...]  # the searched ones among them (m~ ∧ m)
    sources: tuple[Prior, ...]
    library: Prior | None
    centres: np.ndarray  # (L, 3) body frames of the window frames
    rotations: np.ndarray  # (L, 2)
    labels: tuple[str, ...]  # the take's labels

    @property
    def visible_columns(self) -> list[int]:
        return [self.labels.index(v) for v in self.visible]


def find_sources(take: Take, event: GapEvent, prior: Prior | None, options: DataDrivenOptions) -> Query:
    """The window, visible set, features and prior sources of one event; CannotFill when there are none."""
    w0, w1 = max(0, event.start - PAD), min(take.n_frames, event.stop + PAD)
    labels = list(take.labels)
    markers = list(event.markers)
    event_labels = [labels[m] for m in markers]
    up = take.cache.get(VERTICAL_AXIS, None, lambda: vertical_axis(take.positions, labels))
    window = to_z_up(take.positions[w0:w1], up)
    library = prior if (prior is not None and all(n in prior.labels for n in event_labels)) else None
    observed = np.isfinite(window).all(axis=(0, 2))
    visible = [labels[m] for m in range(len(labels))
               if observed[m] and m not in markers and not take.unlabelled[m]
               and (library is None or labels[m] in library.labels)]
    if not visible:
        raise CannotFill("no marker is visible throughout the gap to search the prior with")
    margin = int(round(options.self_margin * take.rate))
    if library is None and options.include_self:
        visible = _own_visible(take, markers, visible, margin)
    reliable = [v for v in visible if v in RELIABLE]
    features = reliable if len(reliable) >= 3 else visible
    sources: list[Prior] = []
    if library is not None and library.n_frames:
        sources.append(library)
    if options.include_self:
        own = _own_prior(take, event_labels + visible, up, margin)
        if own is not None:
            sources.append(own)
    if not sources:
        raise CannotFill("no prior frames: give a prior database or a take with complete frames outside its gaps")
    centres, rotations = frame_transforms(window, normalisation_set(labels, visible))
    return Query(window, w0, up, float(take.rate), tuple(markers), tuple(event_labels), tuple(visible),
                 tuple(features), tuple(sources), library, centres, rotations, tuple(labels))


@dataclass(frozen=True)
class SourcePick:
    """The neighbour slots one source filled: neighbour rows, slots and prior frames (all (n,)), and
    the window frames of those rows."""

    source: Prior
    index: Index
    rows: np.ndarray
    slots: np.ndarray
    frames: np.ndarray
    window_rows: np.ndarray


@dataclass(frozen=True)
class Neighbours:
    """Stage 2 (search): the k nearest prior frames over every source of the searched window frames
    ``rows`` (every ``search_rate`` stride, and the last frame)."""

    rows: np.ndarray  # (n,) window frames searched, ascending, first and last included
    distances: np.ndarray  # (n, k) feature distances, nearest first
    picks: tuple[SourcePick, ...]
    weights: np.ndarray  # (n, k) normalised neighbour weights
    total: np.ndarray  # (n,) total weight W_t of each searched frame

    @property
    def k(self) -> int:
        return self.distances.shape[1]


def searched_rows(n: int, stride: int) -> np.ndarray:
    """Every ``stride``-th of ``n`` window frames and the last one."""
    return np.unique(np.concatenate([np.arange(0, n, max(1, stride)), [n - 1]]))


def search(query: Query, options: DataDrivenOptions) -> Neighbours:
    """The k nearest prior frames of the searched window frames, merged over the sources."""
    stride = 1 if options.search_rate is None else max(1, int(round(query.rate / options.search_rate)))
    rows = searched_rows(len(query.window), stride)
    fcols = [query.labels.index(f) for f in query.features]
    qfeat = normalise(query.window[rows][:, fcols], query.centres[rows], query.rotations[rows]).reshape(len(rows), -1)
    found = []
    for src in query.sources:
        index = get_index(src, query.features, query.visible, reduce=options.reduce,
                          reduce_above=options.reduce_above)
        dist, idx = search_query(index, qfeat, options.k, workers=options.search_workers,
                                 oversample=options.oversample, eps=options.search_eps)
        if src is query.library:  # > 1 prefers the take's own frames (same actor and marker placement)
            dist = dist * options.library_penalty
        found.append((dist, idx, src, index))
    return merge_sources(found, rows, options)


def merge_sources(found: list, rows: np.ndarray, options: DataDrivenOptions) -> Neighbours:
    """The k nearest over every source of ``found`` ((distances, prior frames, source, index) per
    source, each (len(rows), k_source)) and their weights: the ``Neighbours`` of the searched ``rows``."""
    all_dist = np.concatenate([f[0] for f in found], axis=1)
    order = np.argsort(all_dist, axis=1, kind="stable")[:, :options.k]
    dist = np.take_along_axis(all_dist, order, axis=1)
    picks, offset = [], 0
    for d, idx, src, index in found:
        width = d.shape[1]
        pick = (order >= offset) & (order < offset + width)  # slots filled from this source
        at, slots = np.nonzero(pick)
        picks.append(SourcePick(src, index, at, slots, idx[at, order[at, slots] - offset], rows[at]))
        offset += width
    if options.kernel:
        scale = np.maximum(dist.mean(axis=1, keepdims=True), 1e-6)
        weights = np.exp(-0.5 * (dist / scale) ** 2)
    else:
        weights = np.ones_like(dist)
    total = weights.sum(axis=1)
    return Neighbours(rows, dist, tuple(picks), weights / total[:, None], total)


def align(query: Query, neighbours: Neighbours, options: DataDrivenOptions, rate: float):
    """Stage 3: the neighbours' event-marker positions, velocities and accelerations at ``rate`` in the
    query's world frame, each (searched rows, k, event markers, 3)."""
    n, q = len(neighbours.rows), len(query.markers)
    out = [np.zeros((n, neighbours.k, q, 3)) for _ in range(3)]
    picks = [pick for pick in neighbours.picks if len(pick.rows)]
    moved = [pick.source.motion(pick.frames, pick.source.indices(query.event_labels), rate) for pick in picks]
    moved = _local_align(query, picks, options, moved)
    for pick, pva in zip(picks, moved):
        for o, val in zip(out, pva):
            o[pick.rows, pick.slots] = val
    return out


def _local_align(query: Query, picks: list[SourcePick], options: DataDrivenOptions, moved: list) -> list:
    """Per event marker, a rigid fit of each neighbour to the query on the visible markers most
    rigidly linked to that marker in the source's frames; ``moved`` holds each pick's (p, v, a).
    One fit per neighbour and distinct anchor set, applied to every marker with that set; the fits
    of every pick and set in one ``kabsch`` call (each fit is computed on its own, so batching
    them changes no value)."""
    plans = [_anchor_groups(query, pick, options) for pick in picks]
    source_points, query_points = [], []
    for pick, groups in zip(picks, plans):
        src_vis = pick.source.indices(query.visible)
        for anchor in groups:
            source_points.append(pick.source.positions[pick.frames[:, None], [src_vis[i] for i in anchor]])
            query_points.append(query.window[pick.window_rows[:, None], [query.visible_columns[i] for i in anchor]])
    if not source_points:
        return moved
    rotations, translations = kabsch(np.concatenate(source_points).astype(np.float64), np.concatenate(query_points))
    out, at = [], 0
    for pick, groups, (p, v, a) in zip(picks, plans, moved):
        for markers in groups.values():
            r, t = rotations[at:at + len(pick.rows)], translations[at:at + len(pick.rows)]
            at += len(pick.rows)
            p[:, markers] = np.einsum("nij,nmj->nmi", r, p[:, markers]) + t[:, None]
            v[:, markers] = np.einsum("nij,nmj->nmi", r, v[:, markers])
            a[:, markers] = np.einsum("nij,nmj->nmi", r, a[:, markers])
        out.append((p, v, a))
    return out


def _anchor_groups(query: Query, pick: SourcePick, options: DataDrivenOptions) -> dict[tuple[int, ...], list[int]]:
    """The event markers (indices into ``query.markers``) per anchor set (indices into the visible
    markers): each marker's ``anchors`` most rigidly linked visible markers in the pick's source."""
    src = pick.source
    src_vis = src.indices(query.visible)
    targets = [src.labels.index(query.labels[m]) for m in query.markers]
    _anchor_spreads(src, targets)  # all at once
    groups: dict[tuple[int, ...], list[int]] = {}
    for j, target in enumerate(targets):
        chosen = _rigid_anchors(src, target, src_vis, options.anchors)
        groups.setdefault(tuple(src_vis.index(c) for c in chosen), []).append(j)
    return groups


def mean_targets(query: Query, neighbours: Neighbours, options: DataDrivenOptions, rate: float):
    """Neighbour-weighted mean pose, velocity and acceleration targets (searched rows, q, 3) at ``rate``,
    and the weighted variance of the neighbours' positions per searched row and marker (mm²)."""
    p, v, a = align(query, neighbours, options, rate)
    wn = neighbours.weights
    means = tuple(np.einsum("tk,tkmc->tmc", wn, x) for x in (p, v, a))
    var = np.einsum("tk,tkm->tm", wn, ((p - means[0][:, None]) ** 2).sum(axis=3))
    return means + (var,)


def to_window(rows: np.ndarray, length: int, targets, weight: np.ndarray):
    """Targets of the searched ``rows`` at every one of ``length`` window frames: the pose, velocity
    and acceleration targets through cubic splines (smooth like the motion they sample), the
    variance and the total weight linearly (they stay non-negative). Returns (pose, velocity,
    acceleration, variance, weight); unchanged when every frame was searched."""
    if len(rows) == length:
        return (*targets, weight)
    frames = np.arange(length)
    *motion, variance = targets
    if len(rows) >= 3:  # one spline of the three stacked: each column is interpolated on its own
        stacked = CubicSpline(rows, np.stack(motion, axis=-1), axis=0)(frames)
        motion = [stacked[..., i] for i in range(len(motion))]
    else:
        motion = [_linear(rows, m, frames) for m in motion]
    return (*motion, _linear(rows, variance, frames), _linear(rows, weight, frames))


def _linear(rows: np.ndarray, values: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of ``values`` (len(rows), ...) from ``rows`` to ``frames``."""
    right = np.clip(np.searchsorted(rows, frames, side="right"), 1, len(rows) - 1)
    left = right - 1
    span = np.maximum(rows[right] - rows[left], 1)
    f = ((frames - rows[left]) / span).reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - f) * values[left] + f * values[right]


@dataclass(frozen=True)
class EventProblem:
    """Stage 4: one event's energy with the context needed to solve it and map the result back."""

    problem: Problem
    query: Query
    neighbours: Neighbours
    options: DataDrivenOptions
    info: dict

    @property
    def up(self) -> int:
        return self.query.up

    @property
    def window_start(self) -> int:
        return self.query.window_start

    def coarse(self, stride: int) -> tuple[np.ndarray, np.ndarray]:
        """Velocity and acceleration targets at resolution rate / stride (the gradient solver's pyramid)."""
        targets = mean_targets(self.query, self.neighbours, self.options, self.query.rate / stride)
        _, v, a, _, _ = to_window(self.neighbours.rows, len(self.query.window), targets, self.neighbours.total)
        return v, a


def event_problem(take: Take, event: GapEvent, prior: Prior | None = None,
                  options: DataDrivenOptions = DataDrivenOptions()) -> EventProblem:
    """Sources, search, align and the energy of one gap event (see the module docstring)."""
    query = find_sources(take, event, prior, options)
    neighbours = search(query, options)
    targets = mean_targets(query, neighbours, options, take.rate)  # at the searched rows
    pose, vel, acc, var, total = to_window(neighbours.rows, len(query.window), targets, neighbours.total)
    markers = list(query.markers)
    known = query.window[:, markers]
    unknown = ~np.isfinite(known).all(axis=2)
    w_smooth = options.w_smooth
    if w_smooth is None:  # 1 for one missing marker, 5 for body parts (docs/measurements.md)
        w_smooth = 1.0 if len(markers) == 1 else 5.0
    spread = options.spread
    problem = Problem(known=np.where(unknown[..., None], np.nan, known), unknown=unknown, pose=pose,
                      velocity=vel, acceleration=acc, weight=total, dt=1.0 / take.rate,
                      w_pose=options.w_pose, w_motion=options.w_motion, w_smooth=w_smooth,
                      # Trust the pose targets where the neighbours agree: factor s² / (s² + variance).
                      pose_weight=None if spread is None else spread ** 2 / (spread ** 2 + var))
    info = {"k": int(neighbours.k), "prior_frames": int(sum(s.n_frames for s in query.sources)),
            "features": len(query.features), "mean_neighbour_distance_mm": float(neighbours.distances.mean())}
    return EventProblem(problem, query, neighbours, options, info)


@register_method("datadriven", DataDrivenOptions)
def fill_datadriven(take: Take, event: GapEvent, prior: Prior | None, options: DataDrivenOptions) -> EventFill:
    """Fill one event with the data-driven energy (module docstring).

    Markers with nothing to learn from (not in the library and observed on fewer than ``MIN_OWN``
    frames of the take) are left missing with a reason; the others are filled as their own events.
    An event whose markers have no prior frame in common (a take never showing them all at once,
    and no library) is filled marker by marker.
    """
    in_library = set(prior.labels) if prior is not None and prior.n_frames else set()
    observed = (~take.missing).sum(axis=0)
    usable = [m for m in event.markers if take.labels[m] in in_library or observed[m] >= MIN_OWN]
    if len(usable) == len(event.markers):
        try:
            return _fill_event(take, event, prior, options)
        except CannotFill:
            if len(event.markers) == 1:
                raise
        return _fill_parts(take, event, prior, options, [GapEvent((g,)) for g in event.gaps], {})
    if not usable:
        raise CannotFill("no prior frames for these markers: give a prior database that has them")
    reasons = {m: "no prior frames for this marker (not in the prior, hardly ever observed in the take)"
               for m in event.markers if m not in usable}
    return _fill_parts(take, event, prior, options, group_events([g for g in event.gaps if g.marker in usable]),
                       reasons)


def _fill_parts(take: Take, event: GapEvent, prior: Prior | None, options: DataDrivenOptions,
                parts: list[GapEvent], reasons: dict) -> EventFill:
    """The event filled as the smaller events ``parts``; a part that cannot be filled keeps its reason."""
    markers = list(event.markers)
    out = np.full((event.stop - event.start, len(markers), 3), np.nan)
    info = {}
    for sub in parts:
        try:
            part = _fill_event(take, sub, prior, options)
        except CannotFill as error:
            reasons.update({m: str(error) for m in sub.markers})
            continue
        cols = [markers.index(m) for m in sub.markers]
        out[sub.start - event.start:sub.stop - event.start, cols] = part.positions
        info = part.info
    return EventFill(positions=out, method="datadriven", reasons=reasons, info=info)


def _fill_event(take: Take, event: GapEvent, prior: Prior | None, options: DataDrivenOptions) -> EventFill:
    setup = event_problem(take, event, prior, options)
    problem = setup.problem
    if options.solver == "banded" and problem.bone_weight <= 0:
        x = solve_banded(problem)
        if options.segment_weight > 0:
            x = _segment_steps(x, setup, take.segments, options)
    elif options.solver == "banded":  # bone terms are not quadratic: refine the exact quadratic fill
        x = solve_gradient(problem, x0=solve_banded(problem), levels=1)
    else:
        x = solve_gradient(problem, coarse_targets=setup.coarse, levels=options.levels)
    values = from_z_up(x, setup.up)
    start = event.start - setup.window_start
    result = values[start:start + (event.stop - event.start)]
    return EventFill(positions=result, method="datadriven", info=dict(setup.info, solver=options.solver))


def _segment_steps(x: np.ndarray, setup: EventProblem, segments: Segments, options: DataDrivenOptions) -> np.ndarray:
    """Minimise the energy plus the soft segment term λ Σ excess² over the take's rigid pairs
    (``core.segments``: excess beyond the learned distance range), λ = ``segment_weight`` times the
    pose weight. Each step majorises the term at the current solution by isotropic pulls towards
    the projections onto the ranges, folded into the pose term, and solves that exactly with the
    banded solver, so the energy never rises and the structure stays banded."""
    problem, query = setup.problem, setup.query
    rows = segments.involving(query.markers)
    if len(rows) == 0:
        return x
    # Only the markers of those pairs take part: the projection works on their columns alone.
    used, local = np.unique(segments.pairs[rows], return_inverse=True)
    paired = [j for j, m in enumerate(query.markers) if m in used]  # event markers with a rigid pair
    columns = np.searchsorted(used, [query.markers[j] for j in paired])
    part = Segments(tuple(query.labels[u] for u in used), local.reshape(-1, 2), segments.mean[rows],
                    segments.std[rows], segments.low[rows], segments.high[rows], ())
    window = query.window[:, used]  # a copy
    editable = np.zeros(window.shape[:2], dtype=bool)
    editable[:, columns] = problem.unknown[:, paired]
    base = problem.pose_weights()
    for _ in range(options.segment_steps):
        window[:, columns] = x[:, paired]
        target = x.copy()
        target[:, paired] = project(window, editable, part, columns, steps=1)[:, columns]
        pull = (np.abs(target - x).sum(axis=2) > 1e-6) & problem.unknown
        if not pull.any():
            break
        weight = options.segment_weight * base * pull
        total = base + weight
        pose = (base[..., None] * problem.pose + weight[..., None] * target) / np.maximum(total, 1e-300)[..., None]
        scale = problem.w_pose * np.asarray(problem.weight, dtype=np.float64)[:, None]
        folded = replace(problem, pose=pose, pose_weight=total / np.maximum(scale, 1e-300))
        x = solve_banded(folded)
    return x
