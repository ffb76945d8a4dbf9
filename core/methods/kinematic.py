"""``kinematic``: skeleton-based fill, each hidden segment's rotation relative to its parent interpolated.

What Vicon Nexus and Qualisys QTM call kinematic fill, from the take alone:

- **Segments**: groups of at least three markers moving rigidly together. For CMU41 labels the
  segments of ``markerset.SEGMENTS`` (with ``CMU41_PARENTS`` as the chain); for other marker sets
  the take's learned clusters (``core.segments``), chained from the largest one by the most stable
  distance between neighbouring segments (a shared marker counts as distance std 0), as long as it
  is within ``JOINT_STD`` mm.
- **Poses**: at every frame where at least three of a segment's markers are seen, the rigid motion
  of its marker geometry (taken at the frame nearest the event showing all of them) onto them.
- **Hidden poses**: where a segment shows fewer than three markers, its rotation relative to its
  parent is interpolated between the frames around (a cubic Hermite curve in the tangent space of
  the rotation at the last frame before, through the rotation after, with the relative angular
  velocities of a spline through ``WINDOW`` samples each side; over gaps longer than
  ``DAMP_AFTER`` s the velocities relax as in ``spline``). The joint (the point fixed in both
  segments, a least-squares fit over the take) follows the parent, so the segment swings about it
  with its geometry and length kept. A parent that is itself hidden is interpolated first, so the
  chain is mapped down from the nearest visible ancestor.
- **Markers**: each missing sample takes its segment's pose applied to its place in the segment's
  geometry, plus the offset to the observed samples bordering the gap, blended linearly across it
  (so the fill meets both borders).

A constant relative angular velocity (a limb swinging at a steady rate) is reproduced exactly.
Edge gaps, markers on no segment of three, and segments without a visible ancestor around the gap
stay missing with a reason.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from ..arrays import kabsch, statistic_frames, statistics_owner, take_distance_statistics
from ..fill import EventFill, register_method
from ..gaps import GapEvent
from ..markerset import SEGMENTS
from ..take import Take
from ..take_cache import KINEMATIC_CHAINS
from ._support import EDGE_REASON, empty_answer, event_gaps, rows
from .spline import DAMP_AFTER, DAMPING, border_velocities, damped_hermite

MIN_MARKERS = 3
WINDOW = 3  # samples each side for the relative angular velocity
SPAN = 1.0  # seconds: border samples no further than this from the gap
JOINT_STD = 40.0  # mm: neighbouring learned segments are chained up to this distance std
JOINT_RIDGE = 1e-3  # share of the frames' weight pulling the joint towards its first guess
JOINT_FRAMES = 200  # evenly spaced frames of the take the joint is fitted on
CMU41_PARENTS = {
    "head": "thorax", "pelvis": "thorax",
    "left_upper_arm": "thorax", "left_forearm": "left_upper_arm", "left_hand": "left_forearm",
    "right_upper_arm": "thorax", "right_forearm": "right_upper_arm", "right_hand": "right_forearm",
    "left_thigh": "pelvis", "left_shank": "left_thigh", "left_foot": "left_shank",
    "right_thigh": "pelvis", "right_shank": "right_thigh", "right_foot": "right_shank",
}


@dataclass(frozen=True)
class Chain:
    """Segments (marker indices) of a take and each one's parent segment (-1: a root)."""

    segments: tuple[tuple[int, ...], ...]
    parents: tuple[int, ...]

    def of_marker(self, marker: int) -> list[int]:
        """The segments holding ``marker``, nearest a root first."""
        holding = [s for s, members in enumerate(self.segments) if marker in members]
        return sorted(holding, key=self.depth)

    def depth(self, segment: int) -> int:
        depth = 0
        while self.parents[segment] >= 0 and depth <= len(self.parents):
            segment, depth = self.parents[segment], depth + 1
        return depth


def find_chain(take: Take) -> Chain:
    """The take's segments and their chain (module docstring)."""
    labelled = {label: j for j, label in enumerate(take.labels) if not take.unlabelled[j]}
    named = {name: tuple(labelled[m] for m in members if m in labelled) for name, members in SEGMENTS.items()}
    named = {name: members for name, members in named.items() if len(members) >= MIN_MARKERS}
    if len(named) >= 2:
        names = list(named)
        parents = []
        for name in names:
            parent = CMU41_PARENTS.get(name)
            while parent is not None and parent not in named:
                parent = CMU41_PARENTS.get(parent)
            parents.append(names.index(parent) if parent is not None else -1)
        return Chain(tuple(named.values()), tuple(parents))
    return _learned_chain(take)


def take_chain(take: Take) -> Chain:
    """``find_chain``, once per segment model and distance statistics: kept in the cache of the take
    that owns the statistics (a trial take's source, ``arrays.statistics_owner``), keyed by the
    segment model (which the entry keeps alive, so its identity stays unique); what else it reads,
    the labels, a trial take shares with its source."""
    segments = take.segments
    owner = statistics_owner(take)
    return owner.cache.get(KINEMATIC_CHAINS, id(segments), lambda: (find_chain(take), segments))[0]


def _learned_chain(take: Take) -> Chain:
    """Chain of the learned clusters of at least ``MIN_MARKERS``: Prim's tree from the largest by
    the most stable distance between two segments' markers."""
    clusters = [c for c in take.segments.clusters if len(c) >= MIN_MARKERS]
    clusters = [c for c in clusters if not any(set(c) < set(o) for o in clusters)]
    n = len(clusters)
    if n == 0:
        return Chain((), ())
    cost = np.full((n, n), np.inf)
    for a in range(n):
        for b in range(a + 1, n):
            cost[a, b] = cost[b, a] = _link_std(take, clusters[a], clusters[b])
    root = max(range(n), key=lambda s: (len(clusters[s]), -s))
    parents = [-1] * n
    inside = {root}
    while len(inside) < n:
        best = min(((cost[a, b], a, b) for a in inside for b in range(n) if b not in inside), default=None)
        if best is None or not best[0] <= JOINT_STD:
            break
        parents[best[2]] = best[1]
        inside.add(best[2])
    return Chain(tuple(clusters), tuple(parents))


def _link_std(take: Take, a: tuple[int, ...], b: tuple[int, ...]) -> float:
    """0 for segments sharing a marker, else the lowest distance std between their markers."""
    if set(a) & set(b):
        return 0.0
    best = np.inf
    for i in a:
        _, std, count = take_distance_statistics(take, i)
        values = np.where(np.asarray(count)[list(b)] >= 3, np.asarray(std)[list(b)], np.inf)
        best = min(best, float(values.min()))
    return best


def carrying_markers(take: Take, chain: Chain, marker: int, frames: slice) -> list[int] | None:
    """The markers that carry ``marker`` across ``frames`` when its segment is seen there (the fill's
    first segment of the marker showing ``MIN_MARKERS`` others throughout): those others; None when
    the chain has to bridge the gap instead."""
    for s in chain.of_marker(marker):
        others = [m for m in chain.segments[s] if m != marker]
        seen = [m for m in others if not take.missing[frames, m].any()]
        if len(seen) >= MIN_MARKERS:
            return seen
    return None


def deformation(positions: np.ndarray, markers: list[int], frames: slice) -> float:
    """The largest range (mm) over ``frames`` of the distance between two of ``markers`` (samples
    where either is missing left out; 0 when no pair is seen together)."""
    points = positions[frames][:, markers]
    distance = np.linalg.norm(points[:, :, None] - points[:, None], axis=3)
    upper = np.triu_indices(len(markers), 1)
    pairs = distance[:, upper[0], upper[1]]
    seen = np.isfinite(pairs).any(axis=0)
    if not seen.any():
        return 0.0
    pairs = pairs[:, seen]
    return float((np.nanmax(pairs, axis=0) - np.nanmin(pairs, axis=0)).max())


# --- poses --------------------------------------------------------------------------------------

def reference_shape(take: Take, members: tuple[int, ...], near: int) -> np.ndarray | None:
    """The segment's marker positions (k, 3) at the frame nearest ``near`` showing all of them."""
    complete = np.flatnonzero(~take.missing[:, list(members)].any(axis=1))
    if complete.size == 0:
        return None
    return take.positions[complete[np.argmin(np.abs(complete - near))], list(members)].copy()


def observed_poses(positions: np.ndarray, members: tuple[int, ...], shape: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (n, 3, 3) and translations (n, 3) taking ``shape`` onto the segment's markers at
    every frame of ``positions`` showing at least ``MIN_MARKERS`` of them (NaN elsewhere); frames
    showing different subsets are fitted on the subset they show."""
    points = positions[:, list(members)]
    seen = np.isfinite(points).all(axis=2)
    rotation = np.full((len(points), 3, 3), np.nan)
    translation = np.full((len(points), 3), np.nan)
    usable = seen.sum(axis=1) >= MIN_MARKERS
    if not usable.any():
        return rotation, translation
    patterns, which = np.unique(seen[usable], axis=0, return_inverse=True)
    frames = np.flatnonzero(usable)
    for p, pattern in enumerate(patterns):
        at = frames[which.ravel() == p]
        source = np.broadcast_to(shape[pattern], (len(at), int(pattern.sum()), 3))
        rotation[at], translation[at] = kabsch(source, points[at][:, pattern])
    return rotation, translation


def joint_centre(rp: np.ndarray, tp: np.ndarray, rs: np.ndarray, ts: np.ndarray,
                 guess: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The point fixed in both segments, in each one's shape coordinates: least squares of
    rp c_p + tp = rs c_s + ts over the frames given, pulled slightly towards ``guess`` (a hinge
    leaves it free along its axis)."""
    n = len(rp)
    a = np.concatenate([rp, -rs], axis=2).reshape(3 * n, 6)
    b = (ts - tp).reshape(3 * n)
    weight = JOINT_RIDGE * max(n, 1)
    prior = np.concatenate(guess)
    solution = np.linalg.solve(a.T @ a + weight * np.eye(6), a.T @ b + weight * prior)
    return solution[:3], solution[3:]


def _log(rotations: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(rotations).as_rotvec()


def _exp(vectors: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(vectors).as_matrix()


def _unwrap(vectors: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """Each rotation vector on the branch (adding whole turns about its axis) nearest the one
    before it, the first nearest ``expected``."""
    out = vectors.copy()
    previous = expected
    for i, v in enumerate(vectors):
        angle = np.linalg.norm(v)
        if angle > 1e-9:
            axis = v / angle
            turns = np.arange(-3, 4)[:, None]
            options = v[None] + 2 * np.pi * turns * axis[None]
            out[i] = options[np.argmin(np.linalg.norm(options - previous[None], axis=1))]
        previous = out[i]
    return out


class EventPoses:
    """Segment poses over a window [lo, hi) of the take around one event, observed or interpolated
    down the chain; computed once per segment when first asked for."""

    def __init__(self, take: Take, chain: Chain, lo: int, hi: int, near: int):
        self.take, self.chain, self.lo, self.hi, self.near = take, chain, lo, hi, near
        self.positions = take.positions[lo:hi]
        self._shapes: dict[int, np.ndarray | None] = {}
        self.done: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def shape(self, s: int) -> np.ndarray | None:
        """``reference_shape`` of segment ``s`` (None when no frame shows all its markers)."""
        if s not in self._shapes:
            self._shapes[s] = reference_shape(self.take, self.chain.segments[s], self.near)
        return self._shapes[s]

    def observed_at(self, s: int, frames: slice) -> tuple[np.ndarray, np.ndarray] | None:
        """Segment ``s``'s observed poses on ``frames`` of the take when it shows three markers at
        every one of them (the same values ``pose`` gives there, without the window or the chain)."""
        shape = self.shape(s)
        if shape is None:
            return None
        rotation, translation = observed_poses(self.take.positions[frames], self.chain.segments[s], shape)
        return (rotation, translation) if np.isfinite(translation).all() else None

    def pose(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (L, 3, 3) and translations (L, 3) of segment ``s`` (NaN where unknown)."""
        if s in self.done:
            return self.done[s]
        shape, members = self.shape(s), self.chain.segments[s]
        length = self.hi - self.lo
        if shape is None:
            self.done[s] = (np.full((length, 3, 3), np.nan), np.full((length, 3), np.nan))
            return self.done[s]
        rotation, translation = observed_poses(self.positions, members, shape)
        parent = self.chain.parents[s]
        hidden = np.isnan(translation).any(axis=1)
        if hidden.any() and parent >= 0 and self.shape(parent) is not None:
            rp, tp = self.pose(parent)
            joint = self._joint(parent, s)
            for a, b in _interior_runs(hidden):
                self._bridge(a, b, (rotation, translation), (rp, tp), joint)
        self.done[s] = (rotation, translation)
        return self.done[s]

    def _joint(self, parent: int, s: int) -> tuple[np.ndarray, np.ndarray]:
        """``joint_centre`` of the two segments over up to ``JOINT_FRAMES`` frames of the take."""
        frames = self.take.positions[statistic_frames(self.take.n_frames, JOINT_FRAMES)]
        rp, tp = observed_poses(frames, self.chain.segments[parent], self.shape(parent))
        rs, ts = observed_poses(frames, self.chain.segments[s], self.shape(s))
        both = np.isfinite(tp).all(axis=1) & np.isfinite(ts).all(axis=1)
        shared = [k for k, m in enumerate(self.chain.segments[s]) if m in self.chain.segments[parent]]
        guess_world = (self.shape(s)[shared].mean(axis=0) if shared else self.shape(s).mean(axis=0))
        # The guess in each shape's coordinates: the child's own point, carried into the parent by
        # the mean relative pose.
        guess_s = guess_world
        if not both.any():
            return guess_s, guess_s
        in_parent = np.einsum("nji,nj->ni", rp[both], rs[both] @ guess_s + ts[both] - tp[both]).mean(axis=0)
        return joint_centre(rp[both], tp[both], rs[both], ts[both], (in_parent, guess_s))

    def _bridge(self, a: int, b: int, child, parent, joint) -> None:
        """Fill the child's poses on hidden frames [a, b) from its rotation relative to the parent."""
        (rotation, translation), (rp, tp) = child, parent
        if not (np.isfinite(tp[a - 1:b + 1]).all() and np.isfinite(rp[a - 1:b + 1]).all()):
            return
        rate = self.take.rate
        span = max(WINDOW, int(round(SPAN * rate)))
        known = np.isfinite(translation).all(axis=1) & np.isfinite(tp).all(axis=1)
        before = np.flatnonzero(known[max(0, a - span):a])[-WINDOW:] + max(0, a - span)
        after = np.flatnonzero(known[b:b + span])[:WINDOW] + b
        relative = np.swapaxes(rp, 1, 2) @ rotation  # parent^T child, NaN where either is unknown
        base = relative[a - 1]
        frames = np.concatenate([before, after])
        tangent = _log(base.T @ relative[frames])
        duration = (b - a + 1) / rate
        times = (frames - (a - 1)) / rate
        v0 = border_velocities(times[:len(before)], tangent[:len(before)], 0.0, 0.0)[0] if len(before) > 1 else None
        expected = np.zeros(3) if v0 is None else v0 * duration
        tangent[len(before):] = _unwrap(tangent[len(before):], expected)
        v0, v1 = border_velocities(times, tangent, 0.0, duration)
        tau = DAMPING / (duration - DAMP_AFTER) if duration > DAMP_AFTER else None
        t = np.arange(1, b - a + 1) / rate
        curve = damped_hermite(np.zeros(3), tangent[len(before)], v0, v1, t, duration, tau)
        rel = base[None] @ _exp(curve)
        # The joint in the parent's coordinates, from each border, linearly across.
        c_p, c_s = joint
        q = [rp[f].T @ (rotation[f] @ c_s + translation[f] - tp[f]) for f in (a - 1, b)]
        w = (t / duration)[:, None]
        q = (1 - w) * q[0] + w * q[1]
        rotation[a:b] = rp[a:b] @ rel
        translation[a:b] = np.einsum("nij,nj->ni", rp[a:b], q) + tp[a:b] - rotation[a:b] @ c_s


def _interior_runs(hidden: np.ndarray) -> list[tuple[int, int]]:
    """[a, b) runs of True with a False on each side."""
    edges = np.diff(np.concatenate([[0], hidden.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops) if a > 0 and b < len(hidden)]


@dataclass(frozen=True)
class KinematicOptions:
    """No options: the chain and its segments come from the take (module docstring)."""

    _parameter_constraints: ClassVar[dict] = {}


@register_method("kinematic", KinematicOptions)
def fill_kinematic(take: Take, event: GapEvent, prior, options: KinematicOptions) -> EventFill:
    """Fill each gap from its segment's pose, interpolated relative to its parent where hidden."""
    chain = take_chain(take)
    span = max(WINDOW, int(round(SPAN * take.rate)))
    lo, hi = max(0, event.start - span), min(take.n_frames, event.stop + span)
    poses = EventPoses(take, chain, lo, hi, (event.start + event.stop) // 2)
    out = empty_answer(event)
    reasons: dict[int, str] = {}
    for column, gap in event_gaps(event):
        if gap.is_edge:
            reasons[gap.marker] = EDGE_REASON.format(method="kinematic fill")
            continue
        holding = chain.of_marker(gap.marker)
        if not holding:
            reasons[gap.marker] = f"kinematic: {take.labels[gap.marker]} is on no segment of {MIN_MARKERS} markers"
            continue
        frames = np.arange(gap.start - 1, gap.stop + 1) - lo
        value = None
        # A segment showing three markers throughout needs no chain (nor its joints): tried first.
        shown = [int((~take.missing[gap.start:gap.stop, list(chain.segments[s])]).all(axis=0).sum()) for s in holding]
        order = sorted(range(len(holding)), key=lambda k: shown[k] < MIN_MARKERS)
        holding, shown = [holding[k] for k in order], [shown[k] >= MIN_MARKERS for k in order]
        for s, seen in zip(holding, shown):
            # Seen throughout: its observed poses on the gap and its borders are all it takes.
            found = poses.observed_at(s, slice(gap.start - 1, gap.stop + 1)) if seen else None
            if found is None:
                rotation, translation = poses.pose(s)
                found = (rotation[frames], translation[frames])
            if np.isfinite(found[1]).all():
                local = poses.shape(s)[chain.segments[s].index(gap.marker)]
                value = found[0] @ local + found[1]
                break
        if value is None:
            reasons[gap.marker] = "kinematic: no visible ancestor segment on both sides of the gap"
            continue
        observed = take.positions[[gap.start - 1, gap.stop], gap.marker]
        w = (np.arange(1, gap.length + 1) / (gap.length + 1))[:, None]
        offset = (1 - w) * (observed[0] - value[0]) + w * (observed[1] - value[-1])
        out[rows(event, gap), column] = value[1:-1] + offset
    return EventFill(out, reasons=reasons, method="kinematic")
