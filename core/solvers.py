"""Minimisers of the fill energy (``core.energy``).

``solve_banded``: with the neighbours fixed the energy is quadratic, separable per marker and
coordinate, and its normal equations are pentadiagonal; restricted to a marker's unknown samples
they stay pentadiagonal, so one ``scipy.linalg.solveh_banded`` per distinct unknown pattern gives
the exact minimiser in O(frames). The default.

``solve_gradient``: the paper's optimiser — gradient descent on a multi-resolution pyramid
(coarsest level first; move up when an iteration improves the energy by less than ``level_tol``,
1 %; upsample by linear interpolation) with scheduling (each step updates the highest-cost frames
and their neighbours). On the finest level it continues until the improvement falls below ``tol``
so that it reaches the banded solver's minimum. It also handles the non-quadratic bone terms.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.linalg import solveh_banded

from .arrays import dilate
from .energy import Problem, band_matvec, energy, marker_bands, rhs


def solve_banded(problem: Problem) -> np.ndarray:
    """Exact minimiser of the quadratic energy: (L, q, 3), observed samples unchanged.

    Every marker's system over its unknown samples is one block of a single banded system (blocks
    uncoupled: zero band entries between them), solved by one ``solveh_banded`` call; the
    factorisation of a block-diagonal band gives each block the same values as solving it alone.
    """
    p = problem
    columns = [m for m in range(p.unknown.shape[1]) if p.unknown[:, m].any()]
    x = p.known.copy()
    if not columns:
        return x
    diag, off1, off2 = marker_bands(p)
    known0 = np.where(p.unknown[..., None], 0.0, p.known)
    b = rhs(p) - band_matvec(diag, off1, off2, known0)
    rows = [np.flatnonzero(p.unknown[:, m]) for m in columns]
    at = np.concatenate(rows)
    marker = np.repeat(columns, [len(r) for r in rows])
    first = np.cumsum([0] + [len(r) for r in rows[:-1]])  # each block's first row in ``at``
    ab = np.zeros((3, len(at)))
    ab[2] = diag[at, marker]
    # A[rows[j-1], rows[j]] exists only when the original indices are 1 or 2 apart (in one block).
    step1 = np.diff(at)
    ab[1, 1:] = np.where(step1 == 1, off1[at[:-1]], np.where(step1 == 2, off2[at[:-1]], 0.0))
    ab[1, first] = 0.0
    if len(at) > 2:
        step2 = at[2:] - at[:-2]
        ab[0, 2:] = np.where(step2 == 2, off2[at[:-2]], 0.0)
        ab[0, first[first >= 2]] = 0.0
        ab[0, first[first + 1 < len(at)] + 1] = 0.0
    sol = solveh_banded(ab, b[at, marker], lower=False, check_finite=False)
    x[at, marker] = sol
    return x


def _descend(x: np.ndarray, problem: Problem, energy_fn, tol: float, max_iter: int,
             schedule: float | None, history: list) -> np.ndarray:
    """Steepest descent with a quadratic-model step (and backtracking) until improvement < tol."""
    value, grad, cost = energy_fn(x, problem, per_frame=True)
    unknown_frames = problem.unknown.any(axis=1)
    full = schedule is None
    for _ in range(max_iter):
        direction = -grad
        if not full:
            # Scheduling: the highest-cost frames and their neighbours (reached by the derivatives).
            threshold = np.quantile(cost[unknown_frames], 1.0 - schedule)
            chosen = (cost >= threshold) & unknown_frames
            chosen = dilate(chosen, 2)
            direction = np.where(chosen[:, None, None], direction, 0.0)
        slope = float((grad * direction).sum())
        if slope >= 0 or not np.isfinite(slope) or slope == 0.0:
            break
        _, grad_probe = energy_fn(x + direction, problem)
        curvature = float(((grad_probe - grad) * direction).sum())
        step = -slope / curvature if curvature > 0 else 1.0
        for _ in range(30):  # backtracking (needed only for the non-quadratic bone terms)
            trial = x + step * direction
            new_value, new_grad, new_cost = energy_fn(trial, problem, per_frame=True)
            if new_value <= value + 1e-4 * step * slope:
                break
            step *= 0.5
        else:
            break
        improvement = (value - new_value) / max(abs(value), 1e-300)
        x, value, grad, cost = trial, new_value, new_grad, new_cost
        history.append(value)
        if improvement < tol:
            if full:
                break
            full = True  # scheduled steps stalled: finish with full gradient steps
    return x


def upsample(coarse_x: np.ndarray, coarse_t: np.ndarray, fine: Problem) -> np.ndarray:
    """Fine-level start: linear interpolation in time of the coarse solution, observed samples kept."""
    x = fine.known.copy()
    t = np.arange(fine.n_frames)
    for m in range(fine.unknown.shape[1]):
        rows = fine.unknown[:, m]
        if not rows.any():
            continue
        # Interpolate over the coarse samples plus every observed fine sample of this marker.
        src_t = np.concatenate([coarse_t, t[~rows]])
        src_x = np.concatenate([coarse_x[:, m], fine.known[~rows, m]])
        order = np.argsort(src_t, kind="stable")
        src_t, src_x = src_t[order], src_x[order]
        for c in range(3):
            x[rows, m, c] = np.interp(t[rows], src_t, src_x[:, c])
    return x


def coarsen(problem: Problem, stride: int, velocity: np.ndarray, acceleration: np.ndarray) -> Problem:
    """The problem on every ``stride``-th frame, with velocity / acceleration targets of that resolution."""
    s = slice(None, None, stride)
    return replace(problem, known=problem.known[s], unknown=problem.unknown[s], pose=problem.pose[s],
                   velocity=velocity[s], acceleration=acceleration[s], weight=problem.weight[s],
                   dt=problem.dt * stride, anchors=None if problem.anchors is None else problem.anchors[s],
                   pose_weight=None if problem.pose_weight is None else problem.pose_weight[s])


@dataclass(frozen=True)
class Descent:
    """Stopping rules of the gradient descent: relative improvement below ``level_tol`` ends a
    coarse level and below ``tol`` the finest; ``schedule`` is the fraction of unknown frames
    updated per step (None: all)."""

    level_tol: float = 0.01
    tol: float = 1e-9
    max_iter: int = 5000
    schedule: float | None = 0.25


def solve_gradient(problem: Problem, coarse_targets: Callable[[int], tuple[np.ndarray, np.ndarray]] | None = None,
                   levels: int = 3, descent: Descent = Descent(), x0: np.ndarray | None = None,
                   energy_fn=energy, history: list | None = None) -> np.ndarray:
    """The paper's multi-resolution, scheduled gradient descent.

    coarse_targets(stride) -> (velocity, acceleration) full-window targets at resolution rate/stride
        (from the prior at that level); None uses the fine targets (no pyramid).
    levels: resolutions r / 2^i, i < levels. history: if given, receives the energy after every
    step (all levels).
    """
    level_tol, tol, max_iter, schedule = descent.level_tol, descent.tol, descent.max_iter, descent.schedule
    history = [] if history is None else history
    strides = [2 ** i for i in range(levels - 1, 0, -1)] if coarse_targets is not None else []
    x = None if x0 is None else np.array(x0, dtype=np.float64)
    prev_t = None
    for stride in strides:
        v, a = coarse_targets(stride)
        level = coarsen(problem, stride, v, a)
        if level.unknown.sum() == 0 or level.n_frames < 5:
            continue
        start = level.start() if prev_t is None else upsample(x, prev_t / stride, level)
        x = _descend(start, level, energy_fn, level_tol, max_iter, schedule, history)
        prev_t = np.arange(0, problem.n_frames, stride)  # fine-frame times of the coarse solution
    if prev_t is not None:
        start = upsample(x, prev_t, problem)
    elif x is not None:
        start = x
    else:
        start = problem.start()
    return _descend(start, problem, energy_fn, tol, max_iter, schedule, history)
