"""Variants of the data-driven fill kept for measurement only, outside the product.

Each was measured against the product's choice and not kept (docs/measurements.md, "Experiment-only
variants"); ``scripts/limb_quality.py`` measures them again with::

    with variant(align="heading", pose_model="ridge", bones=5.0):
        fill(take, method="datadriven", ...)

- ``align="heading"``: the paper's alignment of each neighbour, prior body frame to query body frame
  (translation and heading), instead of the local rigid fit per event marker;
- ``pose_model="ridge"``: pose targets from a local ridge regression on the features
  (``ridge_regression``) instead of the neighbours' weighted mean;
- ``bones``: segment distance terms of this weight in the energy (``core.energy``'s ``bones``), for
  marker pairs of one named segment with an event marker; the gradient solver minimises them;
- ``part``: body-part search features: the neighbours are searched on the visible markers of the
  segments within ``part`` steps of the missing part's segments along the kinematic chain
  (``kinematic.find_chain``) instead of every reliable visible marker (fewer than three: as before).

``variant`` replaces the data-driven module's functions for the time of the ``with`` block (for
every thread: run one variant at a time).
"""
from __future__ import annotations

import sys
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.markerset import SEGMENTS  # noqa: E402
from core.methods import datadriven as dd  # noqa: E402
from core.methods import kinematic  # noqa: E402
from core.normalise import rotate, to_z_up  # noqa: E402

import ridge_regression  # noqa: E402

ALIGNS = ("local", "heading")
POSE_MODELS = ("mean", "ridge")


def heading_align(query, picks, options, moved) -> list:
    """The paper's alignment, in place of ``datadriven._local_align``: each pick's (p, v, a) from its
    prior body frame into the query's body frame (translation, heading)."""
    out = []
    for pick, (p, v, a) in zip(picks, moved):
        c_j, r_j = pick.index.centres[pick.frames], pick.index.rotations[pick.frames]
        rot, cen = query.rotations[pick.window_rows], query.centres[pick.window_rows]
        p = rotate(rotate(p - c_j[:, None, :], r_j), rot, inverse=True) + cen[:, None, :]
        out.append((p, rotate(rotate(v, r_j), rot, inverse=True), rotate(rotate(a, r_j), rot, inverse=True)))
    return out


def ridge_targets(query, neighbours, options, rate):
    """In place of ``datadriven.mean_targets``: the ridge regression's targets and held-out error."""
    return ridge_regression.ridge_targets(query, neighbours, dd.align(query, neighbours, options, rate))


def add_bones(problem, window, positions, labels, markers, visible, weight) -> None:
    """Distance terms for marker pairs of one named segment with at least one event marker."""
    event_labels = [labels[m] for m in markers]
    names = event_labels + list(visible)
    pairs, lengths = [], []
    for members in SEGMENTS.values():
        present = [n for n in members if n in names]
        for i, a in enumerate(present):
            for b in present[i + 1:]:
                if a not in event_labels and b not in event_labels:
                    continue
                d = np.linalg.norm(positions[:, labels.index(a)] - positions[:, labels.index(b)], axis=1)
                d = d[np.isfinite(d)]
                if len(d) < 2:
                    continue
                pairs.append((names.index(a), names.index(b)))
                lengths.append(float(np.median(d)))
    if pairs:
        problem.anchors = window[:, [labels.index(v) for v in visible]]
        problem.bones = np.asarray(pairs, dtype=int)
        problem.lengths = np.asarray(lengths)
        problem.bone_weight = float(weight)


def with_bones(event_problem, weight: float):
    """``datadriven.event_problem`` whose energy also holds the ``bones`` terms."""
    def wrapped(take, event, prior=None, options=dd.DataDrivenOptions()):
        setup = event_problem(take, event, prior, options)
        query = setup.query
        add_bones(setup.problem, query.window, to_z_up(take.positions, query.up), list(query.labels),
                  list(query.markers), list(query.visible), weight)
        return setup

    return wrapped


def near_part(take, markers, steps: int) -> set[int]:
    """The markers of the chain's segments within ``steps`` links of a segment holding one of ``markers``."""
    chain = kinematic.find_chain(take)
    links = [set() for _ in chain.segments]
    for s, parent in enumerate(chain.parents):
        if parent >= 0:
            links[s].add(parent)
            links[parent].add(s)
    reached = {s for s, members in enumerate(chain.segments) if set(members) & set(markers)}
    frontier = set(reached)
    for _ in range(steps):
        frontier = {t for s in frontier for t in links[s]} - reached
        reached |= frontier
    return {m for s in reached for m in chain.segments[s]}


def with_part(find_sources, steps: int):
    """``datadriven.find_sources`` searching on the visible markers near the missing part."""
    def wrapped(take, event, prior, options):
        query = find_sources(take, event, prior, options)
        near = near_part(take, event.markers, steps)
        features = tuple(v for v in query.visible if take.labels.index(v) in near)
        return replace(query, features=features) if len(features) >= 3 else query

    return wrapped


@contextmanager
def variant(align: str = "local", pose_model: str = "mean", bones: float = 0.0, part: int | None = None):
    """The data-driven fill with these variants for the time of the block (the defaults change nothing)."""
    if align not in ALIGNS or pose_model not in POSE_MODELS or not bones >= 0 or not (part is None or part >= 0):
        raise ValueError(f"variant: align {align!r} (of {ALIGNS}), pose_model {pose_model!r} (of {POSE_MODELS}), "
                         f"bones {bones!r} (>= 0), part {part!r} (None or >= 0)")
    saved = {name: getattr(dd, name) for name in ("_local_align", "mean_targets", "event_problem", "find_sources")}
    try:
        if align == "heading":
            dd._local_align = heading_align
        if pose_model == "ridge":
            dd.mean_targets = ridge_targets
        if bones > 0:
            dd.event_problem = with_bones(saved["event_problem"], bones)
        if part is not None:
            dd.find_sources = with_part(saved["find_sources"], part)
        yield
    finally:
        for name, function in saved.items():
            setattr(dd, name, function)
