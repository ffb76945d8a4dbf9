"""The fill energy E_pose + E_motion + E_smooth (Baumann et al. 2011, eq. 1-4; docs/design.md#data-driven-method).

Over one gap event's window (frames ``0..L-1``, a few observed samples before and after the gaps)
and its ``q`` event markers, with x the window trajectories (unknown samples free, observed ones
fixed)::

    E_pose   = Σ_t W_t Σ_m u_tm ||x_tm - y_tm||²
    E_motion = Σ_t W_t Σ_m [u_{t-1,m} or u_{t+1,m}] ||(x_{t+1,m} - x_{t-1,m}) / 2 - v_tm Δt||²
    E_smooth = Σ_t W_t Σ_m [u_{t-1,m} or u_tm or u_{t+1,m}] ||x_{t+1,m} - 2 x_tm + x_{t-1,m} - a_tm Δt²||²

u marks unknown samples, y / v / a are the neighbour-weighted mean targets mapped into the query's
world frame, W_t the total neighbour weight of frame t (k for the paper's unweighted sum:
Σ_i ||x - y_i||² = k ||x - ȳ||² + const). Central differences run over the observed border samples,
so the minimiser meets the data without a jump in position or velocity. Terms that involve no
unknown sample are constants and left out.

Optional ``bones``: inter-marker distance terms λ Σ_t (||x_a - x_b|| - L_ab)² over pairs of one
rigid segment (BoLeRO-style); a pair's second marker may be a visible ``anchor``. They make the
energy non-quadratic, so only the iterative solver handles them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Problem:
    """One event's quadratic fill problem (see the module docstring).

    known: (L, q, 3) window positions, NaN at unknown samples.
    unknown: (L, q) bool.
    pose, velocity, acceleration: (L, q, 3) targets (mm, mm/s, mm/s²).
    weight: (L,) total neighbour weight per frame.
    dt: sample period in seconds.
    anchors: (L, n, 3) visible marker positions referenced by ``bones``.
    bones: (nb, 2) int pairs; index < q is an event marker, q + j is anchor j.
    lengths: (nb,) target distances (mm); bone_weight: λ.
    """

    known: np.ndarray
    unknown: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    weight: np.ndarray
    dt: float
    w_pose: float = 1.0
    w_motion: float = 1.0
    w_smooth: float = 1.0
    pose_weight: np.ndarray | None = None  # (L, q) extra per-sample factor of the pose term
    anchors: np.ndarray | None = None
    bones: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    lengths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bone_weight: float = 0.0

    @property
    def n_frames(self) -> int:
        return self.known.shape[0]

    def start(self) -> np.ndarray:
        """A feasible x: observed samples, pose targets at unknown samples."""
        x = self.known.copy()
        x[self.unknown] = self.pose[self.unknown]
        return x

    def term_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-frame weights of the pose, motion and smooth terms (derivative terms need t±1)."""
        w = np.asarray(self.weight, dtype=np.float64)
        inner = np.zeros_like(w)
        inner[1:-1] = w[1:-1]
        return self.w_pose * w, self.w_motion * inner, self.w_smooth * inner

    def pose_weights(self) -> np.ndarray:
        """(L, q) weights of the pose term: W_t w_pose, times ``pose_weight`` if given."""
        wp = self.w_pose * np.asarray(self.weight, dtype=np.float64)[:, None]
        shape = self.unknown.shape
        return np.broadcast_to(wp, shape) * (1.0 if self.pose_weight is None else self.pose_weight)


def _masks(unknown: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = unknown
    m1 = np.zeros_like(u)
    m2 = np.zeros_like(u)
    m1[1:-1] = u[:-2] | u[2:]
    m2[1:-1] = u[:-2] | u[1:-1] | u[2:]
    return m1, m2


def energy(x: np.ndarray, problem: Problem, per_frame: bool = False):
    """E(x) and its gradient (zero at observed samples); with ``per_frame`` also each frame's cost.

    x: (L, q, 3) window trajectories (observed samples as in ``problem.known``).
    """
    p = problem
    _, wv, wa = p.term_weights()
    wp = p.pose_weights()
    u = p.unknown
    m1, m2 = _masks(u)
    grad = np.zeros_like(x)
    cost = np.zeros(x.shape[0])

    r = x - p.pose
    r = np.where(u[..., None], r, 0.0)
    c = wp * (r ** 2).sum(axis=2)
    cost += c.sum(axis=1)
    grad += 2.0 * wp[..., None] * r

    d = np.zeros_like(x)
    d[1:-1] = 0.5 * (x[2:] - x[:-2]) - p.velocity[1:-1] * p.dt
    d = np.where(m1[..., None], d, 0.0) * np.sqrt(wv)[:, None, None]
    cost += (d ** 2).sum(axis=(1, 2))
    gd = np.sqrt(wv)[:, None, None] * d  # W_t * residual
    grad[2:] += gd[1:-1]
    grad[:-2] -= gd[1:-1]

    e = np.zeros_like(x)
    e[1:-1] = x[2:] - 2.0 * x[1:-1] + x[:-2] - p.acceleration[1:-1] * p.dt ** 2
    e = np.where(m2[..., None], e, 0.0) * np.sqrt(wa)[:, None, None]
    cost += (e ** 2).sum(axis=(1, 2))
    ge = 2.0 * np.sqrt(wa)[:, None, None] * e
    grad[2:] += ge[1:-1]
    grad[1:-1] -= 2.0 * ge[1:-1]
    grad[:-2] += ge[1:-1]

    if p.bone_weight > 0 and len(p.bones):
        q = x.shape[1]
        z = x if p.anchors is None else np.concatenate([x, p.anchors], axis=1)
        zu = u if p.anchors is None else np.concatenate([u, np.zeros(p.anchors.shape[:2], bool)], axis=1)
        a, b = p.bones[:, 0], p.bones[:, 1]
        diff = z[:, a] - z[:, b]  # (L, nb, 3)
        length = np.sqrt((diff ** 2).sum(axis=2))
        active = zu[:, a] | zu[:, b]
        res = np.where(active, length - p.lengths[None, :], 0.0)
        cost += p.bone_weight * (res ** 2).sum(axis=1)
        coef = 2.0 * p.bone_weight * res / np.maximum(length, 1e-9)
        g = coef[..., None] * diff
        gz = np.zeros_like(z)
        np.add.at(gz, (slice(None), a), g)
        np.add.at(gz, (slice(None), b), -g)
        grad += gz[:, :q]

    grad = np.where(u[..., None], grad, 0.0)
    value = float(cost.sum())
    return (value, grad, cost) if per_frame else (value, grad)


def marker_bands(problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The symmetric pentadiagonal Hessian/2 of the quadratic terms over the window, every marker at
    once: diagonals (L, q), first and second super-diagonal (L,) (trailing entries zero; the same
    for every coordinate; only the pose term differs between markers)."""
    _, wv, wa = problem.term_weights()
    wp = problem.pose_weights()
    n = len(wp)
    pad_v = np.concatenate([[0.0], wv, [0.0]])
    pad_a = np.concatenate([[0.0], wa, [0.0]])
    diag = wp + (0.25 * (pad_v[:-2] + pad_v[2:]))[:, None] + pad_a[:-2, None] + (4.0 * wa)[:, None] + pad_a[2:, None]
    off1 = np.zeros(n)
    off1[:-1] = -2.0 * (wa[:-1] + wa[1:])
    off2 = np.zeros(n)
    off2[:-2] = -0.25 * wv[1:-1] + wa[1:-1]
    return diag, off1, off2


def rhs(problem: Problem) -> np.ndarray:
    """Right-hand side of the normal equations A x = b over full window columns, (L, q, 3)."""
    p = problem
    _, wv, wa = p.term_weights()
    g = wv[:, None, None] * p.velocity * p.dt
    h = wa[:, None, None] * p.acceleration * p.dt ** 2
    b = p.pose_weights()[..., None] * p.pose
    b[1:] += 0.5 * g[:-1]
    b[:-1] -= 0.5 * g[1:]
    b[1:] += h[:-1]
    b -= 2.0 * h
    b[:-1] += h[1:]
    return b


def band_matvec(diag: np.ndarray, off1: np.ndarray, off2: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A @ x along axis 0 for the symmetric band (diag, off1, off2); x of shape (L, ...). ``diag`` may
    also hold one diagonal per column of x's next axes ((L, q) for x (L, q, 3): ``marker_bands``)."""
    shape = (-1,) + (1,) * (x.ndim - 1)
    d0 = diag.reshape(diag.shape + (1,) * (x.ndim - diag.ndim))
    d1, d2 = off1.reshape(shape), off2.reshape(shape)
    y = d0 * x
    y[:-1] += d1[:-1] * x[1:]
    y[1:] += d1[:-1] * x[:-1]
    y[:-2] += d2[:-2] * x[2:]
    y[2:] += d2[:-2] * x[:-2]
    return y
