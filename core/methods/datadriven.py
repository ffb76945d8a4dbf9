"""``datadriven``: Baumann et al. 2011 — prior database + kNN search + energy minimisation (DESIGN §3).

For one gap event:
1. visible set m: markers observed on every frame of the event window (not event markers, present in
   every prior source); features m~ ∧ m: the reliable ones among them (paper Table 1);
2. every window frame is normalised (``core.normalise``) and its k nearest prior poses are searched
   (``core.search``) in the library prior and, by default, in the take's own complete frames away
   from its gaps (``include_self``), so a take with no library still gets a data-driven fill;
3. the neighbours' positions, velocities and accelerations of the event markers are mapped into the
   query's world frame and averaged into per-frame targets;
4. the energy (``core.energy``) is minimised with the observed border samples fixed, exactly by the
   banded solver (default) or by the paper's multi-resolution gradient descent.

Beyond the paper (each kept because the leave-one-take-out evaluation at 30 Hz measured a gain;
the paper's behaviour is ``align="heading", kernel=False, w_smooth=1, spread=None,
library_penalty=1``):
``align`` "local" (default: per event marker, a rigid Kabsch fit of each neighbour to the query on
the ``anchors`` visible markers most rigidly linked to that marker, which carries the inter-marker
correlation PCA exploits; "kabsch": one fit on all visible markers; "heading": the paper's body
frame); ``kernel`` Gaussian distance weights; ``spread`` scales the pose term per sample by
s² / (s² + neighbour variance), trusting the pose prior where the neighbours agree; ``w_smooth``
(acceleration prior weight) 5 for several markers, 1 for one; ``library_penalty`` > 1 prefers the take's own frames. Measured and
left off: ``velocity_features`` (velocities in the search), ``blend`` (border offset correction);
``bones`` (segment distance terms through the iterative solver) helps single markers a little at
~30x the time. Large priors (> ``reduce_above`` frames) are searched in a PCA-reduced space with
exact re-ranking, at ``search_rate`` Hz with neighbour continuation in between.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..fill import CannotFill, EventFill, register_method
from ..gaps import GapEvent, group_events
from ..markerset import RELIABLE, SEGMENTS
from ..normalise import (frame_transforms, from_z_up, normalisation_set, normalise, rotate, to_z_up,
                         vertical_axis)
from ..prior import Prior, build_prior
from ..search import get_index, query_window
from ..energy import Problem
from ..solvers import solve_banded, solve_gradient
from ..take import Take

PAD = 2  # observed samples each side of the event used by the finite differences
MIN_OWN = 30  # observed frames a marker needs in the take to be learnt from its own frames


def _self_prior(take: Take, labels: list[str], up: int, margin: int) -> Prior | None:
    """The take's own complete frames (over ``labels``) at least ``margin`` samples from any missing one."""
    cols = take.indices(labels)
    missing = np.isnan(take.positions[:, cols]).any(axis=(1, 2))
    if margin > 0 and missing.any():
        near = np.convolve(missing.astype(np.int8), np.ones(2 * margin + 1, np.int8), mode="same") > 0
    else:
        near = missing
    if near.all():
        return None
    masked = take.positions[:, cols].copy()
    masked[near] = np.nan
    prior = build_prior([Take(list(labels), masked, take.rate)], labels=labels, up=up)
    return prior if prior.n_frames else None


def _kabsch(src: np.ndarray, dst: np.ndarray):
    """Batched rigid fits: rotation R (n, 3, 3) and translation t (n, 3) with R src + t ≈ dst.

    src, dst: (n, m, 3). The rotation is the orthogonal polar factor of the cross-covariance,
    found by Newton iterations X <- (X + X^-T) / 2 (vectorised 3x3 algebra, much faster than
    batched SVDs); fits whose polar factor is a reflection fall back to the SVD solution.
    """
    cs = src.mean(axis=1, keepdims=True)
    cd = dst.mean(axis=1, keepdims=True)
    h = np.einsum("nmi,nmj->nij", dst - cd, src - cs)  # R maximises tr(R^T h)
    x = h / np.maximum(np.linalg.norm(h, axis=(1, 2)), 1e-12)[:, None, None]
    with np.errstate(all="ignore"):  # degenerate fits (coincident anchors) go to the SVD fallback
        for _ in range(30):
            new = 0.5 * (x + _inverse_transpose(x))
            done = np.nanmax(np.abs(new - x)) < 1e-10 if np.isfinite(new).any() else True
            x = new
            if done:
                break
        bad = ~np.isfinite(x).all(axis=(1, 2))
        bad[~bad] = ~(np.linalg.det(x[~bad]) > 0)
    if bad.any():
        u, _, vt = np.linalg.svd(h[bad])
        d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt)))
        u[:, :, 2] *= d[:, None]
        x[bad] = np.einsum("nij,njk->nik", u, vt)
    t = cd[:, 0] - np.einsum("nij,nj->ni", x, cs[:, 0])
    return x, t


def _inverse_transpose(m: np.ndarray) -> np.ndarray:
    """(n, 3, 3) inverse transposes by cofactors."""
    m00, m01, m02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    m10, m11, m12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    m20, m21, m22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    cof = np.empty_like(m)
    cof[:, 0, 0] = m11 * m22 - m12 * m21
    cof[:, 0, 1] = m12 * m20 - m10 * m22
    cof[:, 0, 2] = m10 * m21 - m11 * m20
    cof[:, 1, 0] = m02 * m21 - m01 * m22
    cof[:, 1, 1] = m00 * m22 - m02 * m20
    cof[:, 1, 2] = m01 * m20 - m00 * m21
    cof[:, 2, 0] = m01 * m12 - m02 * m11
    cof[:, 2, 1] = m02 * m10 - m00 * m12
    cof[:, 2, 2] = m00 * m11 - m01 * m10
    det = m00 * cof[:, 0, 0] + m01 * cof[:, 0, 1] + m02 * cof[:, 0, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return cof / det[:, None, None]


def _rigid_anchors(prior: Prior, target: int, candidates: list[int], n: int) -> list[int]:
    """The ``n`` candidate markers whose distance to ``target`` varies least over the prior's frames."""
    key = ("anchors", target, tuple(candidates), n)
    if key not in prior.cache:
        prior.cache[key] = _find_anchors(prior.positions, target, candidates, n)
    return prior.cache[key]


def _find_anchors(prior_positions: np.ndarray, target: int, candidates: list[int], n: int) -> list[int]:
    step = max(1, len(prior_positions) // 1000)
    sample = prior_positions[::step].astype(np.float64)
    dist = np.linalg.norm(sample[:, candidates] - sample[:, [target]], axis=2)
    spread = dist.std(axis=0) + 0.02 * dist.mean(axis=0)  # prefer near markers when equally rigid
    return [candidates[i] for i in np.argsort(spread)[:n]]


@dataclass
class EventProblem:
    """One event's energy with the context needed to solve it and map the result back."""

    problem: Problem
    coarse: Callable[[int], tuple[np.ndarray, np.ndarray]]  # stride -> velocity, acceleration targets
    up: int  # vertical axis of the take
    window_start: int  # take frame of the window's first sample
    info: dict


def event_problem(take: Take, event: GapEvent, prior: Prior | None = None, k: int = 16,
                  include_self: bool = True, self_margin: float = 0.05, align: str = "local",
                  kernel: bool = True, blend: bool = False, bones: float = 0.0, anchors: int = 4,
                  workers: int = 1, w_pose: float = 1.0, w_motion: float = 1.0, w_smooth: float | None = None,
                  feature_set: str = "reliable", velocity_features: float = 0.0, spread: float | None = 80.0,
                  library_penalty: float = 1.5, reduce: int | None = 12, oversample: int = 4,
                  search_rate: float | None = 30.0, reduce_above: int = 50_000) -> EventProblem:
    """Search the neighbours of one gap event and set up its energy (see the module docstring)."""
    n_frames = take.n_frames
    w0, w1 = max(0, event.start - PAD), min(n_frames, event.stop + PAD)
    labels = list(take.labels)
    markers = list(event.markers)
    event_labels = [labels[m] for m in markers]
    up = vertical_axis(take.positions, labels)
    window = to_z_up(take.positions[w0:w1], up)
    L = w1 - w0

    library = prior if (prior is not None and all(n in prior.labels for n in event_labels)) else None
    observed = np.isfinite(window).all(axis=(0, 2))
    visible = [labels[m] for m in range(len(labels))
               if observed[m] and m not in markers and not take.unlabelled[m]
               and (library is None or labels[m] in library.labels)]
    if not visible:
        raise CannotFill("no marker is visible throughout the gap to search the prior with")
    reliable = [v for v in visible if v in RELIABLE]
    features = reliable if (len(reliable) >= 3 and feature_set == "reliable") else visible

    sources: list[Prior] = []
    if library is not None and library.n_frames:
        sources.append(library)
    if include_self:
        own = _self_prior(take, event_labels + visible, up, int(round(self_margin * take.rate)))
        if own is not None:
            sources.append(own)
    if not sources:
        raise CannotFill("no prior frames: give a prior database or a take with complete frames outside its gaps")

    # Query frames: every window frame, normalised from the visible markers.
    nset = normalisation_set(labels, visible)
    centres, rotations = frame_transforms(window, nset)
    fcols = [labels.index(f) for f in features]
    qfeat = normalise(window[:, fcols], centres, rotations).reshape(L, -1)
    if velocity_features > 0:
        qvel = np.gradient(window[:, fcols], 1.0 / take.rate, axis=0) if L > 1 else np.zeros_like(window[:, fcols])
        qfeat = np.concatenate([qfeat, (rotate(qvel, rotations) * velocity_features).reshape(L, -1)], axis=1)

    candidates = []  # (distances, frame indices, source) per source
    for src in sources:
        index = get_index(src, tuple(features), tuple(visible), take.rate, velocity_features, reduce=reduce,
                          reduce_above=reduce_above)
        stride = 1 if search_rate is None else max(1, int(round(take.rate / search_rate)))
        dist, idx = query_window(index, qfeat, k, src.clips, stride, workers=workers, oversample=oversample)
        if src is library:  # > 1 prefers the take's own frames (same actor and marker placement)
            dist = dist * library_penalty
        candidates.append((dist, idx, src, index))
    all_dist = np.concatenate([c[0] for c in candidates], axis=1)
    order = np.argsort(all_dist, axis=1, kind="stable")[:, :k]
    dist = np.take_along_axis(all_dist, order, axis=1)
    kk = dist.shape[1]

    vis_cols_take = [labels.index(v) for v in visible]

    def targets(rate: float):
        """Per-frame neighbour positions, velocities, accelerations in the query's world frame: (L, kk, q, 3)."""
        out = [np.zeros((L, kk, len(markers), 3)) for _ in range(3)]
        offset = 0
        for d, idx, src, index in candidates:
            width = d.shape[1]
            pick = (order >= offset) & (order < offset + width)  # slots filled from this source
            offset += width
            if not pick.any():
                continue
            rows, slots = np.nonzero(pick)
            frames = idx[rows, order[rows, slots] - (offset - width)]
            p, v, a = src.motion(frames, src.indices(event_labels), rate)
            if align == "heading":
                c_j, r_j = index.centres[frames], index.rotations[frames]
                p = rotate(p - c_j[:, None, :], r_j)
                v, a = rotate(v, r_j), rotate(a, r_j)
                p = rotate(p, rotations[rows], inverse=True) + centres[rows][:, None, :]
                v, a = rotate(v, rotations[rows], inverse=True), rotate(a, rotations[rows], inverse=True)
            else:
                vis_src = src.positions[frames][:, src.indices(visible)].astype(np.float64)
                vis_query = window[rows][:, vis_cols_take]
                if align == "kabsch":
                    r, t = _kabsch(vis_src, vis_query)
                    p = np.einsum("nij,nmj->nmi", r, p) + t[:, None, :]
                    v = np.einsum("nij,nmj->nmi", r, v)
                    a = np.einsum("nij,nmj->nmi", r, a)
                elif align == "local":
                    fits = {}  # one rigid fit per distinct anchor set
                    for j in range(len(markers)):
                        anchor = tuple(local_anchor[(id(src), j)])
                        if anchor not in fits:
                            fits[anchor] = _kabsch(vis_src[:, list(anchor)], vis_query[:, list(anchor)])
                        r, t = fits[anchor]
                        p[:, j] = np.einsum("nij,nj->ni", r, p[:, j]) + t
                        v[:, j] = np.einsum("nij,nj->ni", r, v[:, j])
                        a[:, j] = np.einsum("nij,nj->ni", r, a[:, j])
                else:
                    raise ValueError(f"unknown align {align!r}; known: heading, kabsch, local")
            for o, val in zip(out, (p, v, a)):
                o[rows, slots] = val
        return out

    local_anchor = {}
    if align == "local":
        # Per source: the visible markers most rigidly linked to each event marker in its frames.
        for _, _, src, _ in candidates:
            src_vis = src.indices(visible)
            for j, m in enumerate(markers):
                chosen = _rigid_anchors(src, src.labels.index(labels[m]), src_vis, max(3, anchors))
                local_anchor[(id(src), j)] = [src_vis.index(c) for c in chosen]

    if kernel:
        scale = np.maximum(dist.mean(axis=1, keepdims=True), 1e-6)
        weights = np.exp(-0.5 * (dist / scale) ** 2)
    else:
        weights = np.ones_like(dist)
    total = weights.sum(axis=1)
    wn = weights / total[:, None]

    def mean_targets(rate: float, with_spread: bool = False):
        p, v, a = targets(rate)
        means = tuple(np.einsum("tk,tkmc->tmc", wn, q) for q in (p, v, a))
        if with_spread:  # weighted variance of the neighbours' positions per frame and marker (mm²)
            var = np.einsum("tk,tkm->tm", wn, ((p - means[0][:, None]) ** 2).sum(axis=3))
            return means + (var,)
        return means

    pose, vel, acc, var = mean_targets(take.rate, with_spread=True)
    known = window[:, markers]
    unknown = ~np.isfinite(known).all(axis=2)
    dt = 1.0 / take.rate

    if blend:
        pose, vel = _blend(known, unknown, pose, vel, dt)

    if w_smooth is None:  # measured: 1 is best for one missing marker, 5 for body parts
        w_smooth = 1.0 if len(markers) == 1 else 5.0
    problem = Problem(known=np.where(unknown[..., None], np.nan, known), unknown=unknown, pose=pose,
                      velocity=vel, acceleration=acc, weight=total, dt=dt,
                      w_pose=w_pose, w_motion=w_motion, w_smooth=w_smooth,
                      # Trust the pose targets where the neighbours agree: factor s² / (s² + variance).
                      pose_weight=None if spread is None else spread ** 2 / (spread ** 2 + var))
    if bones > 0:
        _add_bones(problem, window, to_z_up(take.positions, up), labels, markers, visible, bones)

    def coarse(stride: int):
        _, v, a = mean_targets(take.rate / stride)
        return v, a

    info = {"k": int(kk), "prior_frames": int(sum(s.n_frames for s in sources)),
            "features": len(features), "mean_neighbour_distance_mm": float(dist.mean())}
    return EventProblem(problem, coarse, up, w0, info)


@register_method("datadriven")
def fill_datadriven(take: Take, event: GapEvent, prior: Prior | None = None, solver: str = "banded",
                    levels: int = 3, **options) -> EventFill:
    """Fill one event; ``options`` as ``event_problem``; solver "banded" (exact) or "gradient".

    Markers with nothing to learn from (not in the library and observed on fewer than ``MIN_OWN``
    frames of the take) are left missing with a reason; the others are filled as their own events.
    """
    if solver not in ("banded", "gradient"):
        raise ValueError(f"unknown solver {solver!r}; known: banded, gradient")
    in_library = set(prior.labels) if prior is not None and prior.n_frames else set()
    observed = (~take.missing).sum(axis=0)
    usable = [m for m in event.markers if take.labels[m] in in_library or observed[m] >= MIN_OWN]
    if len(usable) == len(event.markers):
        return _fill_event(take, event, prior, solver, levels, options)
    if not usable:
        raise CannotFill("no prior frames for these markers: give a prior database that has them")
    markers = list(event.markers)
    out = np.full((event.stop - event.start, len(markers), 3), np.nan)
    reasons = {m: "no prior frames for this marker (not in the prior, hardly ever observed in the take)"
               for m in markers if m not in usable}
    info = {}
    for sub in group_events([g for g in event.gaps if g.marker in usable]):
        try:
            part = _fill_event(take, sub, prior, solver, levels, options)
        except CannotFill as error:
            reasons.update({m: str(error) for m in sub.markers})
            continue
        cols = [markers.index(m) for m in sub.markers]
        out[sub.start - event.start:sub.stop - event.start, cols] = part.positions
        info = part.info
    return EventFill(positions=out, method="datadriven", reasons=reasons, info=info)


def _fill_event(take, event, prior, solver, levels, options) -> EventFill:
    known_options = set(inspect.signature(event_problem).parameters) - {"take", "event", "prior"}
    setup = event_problem(take, event, prior, **{k: v for k, v in options.items() if k in known_options})
    problem = setup.problem
    if solver == "banded" and problem.bone_weight <= 0:
        x = solve_banded(problem)
    elif solver == "banded":  # bone terms are not quadratic: refine the exact quadratic fill
        x = solve_gradient(problem, x0=solve_banded(problem), levels=1)
    else:
        x = solve_gradient(problem, coarse_targets=setup.coarse, levels=levels)
    values = from_z_up(x, setup.up)
    start = event.start - setup.window_start
    result = values[start:start + (event.stop - event.start)]
    return EventFill(positions=result, method="datadriven", info=dict(setup.info, solver=solver))


def _blend(known, unknown, pose, vel, dt):
    """Shift targets by the offset between data and targets at the borders, linear across each run."""
    pose = pose.copy()
    vel = vel.copy()
    L, q = unknown.shape
    for m in range(q):
        u = unknown[:, m]
        if not u.any():
            continue
        padded = np.concatenate([[False], u, [False]]).astype(np.int8)
        starts = np.nonzero(np.diff(padded) == 1)[0]
        stops = np.nonzero(np.diff(padded) == -1)[0]
        for a, b in zip(starts, stops):
            left = known[a - 1, m] - pose[a - 1, m] if a > 0 else None
            right = known[b, m] - pose[b, m] if b < L else None
            if left is None and right is None:
                continue
            left = right if left is None else left
            right = left if right is None else right
            span = (b - a + 1)
            frac = (np.arange(a, b) - (a - 1)) / span
            pose[a:b, m] += left + frac[:, None] * (right - left)
            vel[a - 1 if a > 0 else a:min(b + 1, L), m] += (right - left) / (span * dt)
    return pose, vel


def _add_bones(problem: Problem, window, positions, labels, markers, visible, weight):
    """Distance terms for marker pairs of one rigid segment with at least one event marker."""
    event_labels = [labels[m] for m in markers]
    anchor_labels = [v for v in visible]
    names = event_labels + anchor_labels
    pairs, lengths = [], []
    for members in SEGMENTS.values():
        present = [n for n in members if n in names]
        for i, a in enumerate(present):
            for b in present[i + 1:]:
                if a not in event_labels and b not in event_labels:
                    continue
                pa, pb = positions[:, labels.index(a)], positions[:, labels.index(b)]
                d = np.linalg.norm(pa - pb, axis=1)
                d = d[np.isfinite(d)]
                if len(d) < 2:
                    continue
                pairs.append((names.index(a), names.index(b)))
                lengths.append(float(np.median(d)))
    if pairs:
        problem.anchors = window[:, [labels.index(v) for v in anchor_labels]]
        problem.bones = np.asarray(pairs, dtype=int)
        problem.lengths = np.asarray(lengths)
        problem.bone_weight = float(weight)
