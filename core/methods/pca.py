"""``pca``: marker inter-correlation PCA within the take (Gløersen & Federolf 2016, PLOS ONE 11(3) e0152616).

Written from the published algorithm (their ``PredictMissingMarkers``, strategy R2, which reconstructs
one gapped marker at a time, building on Federolf 2013, PLOS ONE 8(10) e78689):

1. Subtract the mean trajectory of the donor markers from every marker (a frame moving with the
   subject).
2. Donors: labelled markers visible on every frame of the marker's gap. A donor that has gaps elsewhere in the
   take is dropped if it is distal (mean distance to the missing marker above ``distal_threshold``
   times the mean distance to all markers), as in R2, because it costs training frames.
3. Training frames: frames where the marker and all donors are visible (of a take longer than
   ``TRAINING_FRAMES``, every s-th frame only). Each coordinate is centred and
   divided by its standard deviation over them, then multiplied by the marker's weight
   ``exp(-d^2 / (2 sigma^2))`` (d the marker's mean distance to the missing one, ``sigma`` 200 mm);
   the missing marker itself gets the small weight ``mm_weight`` (0.02).
4. PCA (SVD) of the training matrix and of the same matrix with the missing marker's columns zeroed
   (computed as eigen-decompositions of their covariance, from the training frames' sums, which
   are kept per take and marker set, ``training_moments_of``; the markers of one event that share
   their donors take them from one product over all of them);
   keep the first components whose singular values sum to ``min_cum_sv`` (99 %) of the total, the
   larger of the two counts (the published rule).
5. Reconstruct the gap frames, whose missing columns are zero, by the Federolf transformation
   ``M0 V0 T V^T`` from the zeroed-marker basis into the full basis; undo weights and normalisation
   and add the mean trajectory back.

The transformation T: the published code uses ``T = V^T V0``, which is right only to the extent that
V0 ~ V (hence the small weight on the missing marker) and which changes with the PCs' arbitrary
signs (their SVD's conventions; this code keeps an SVD for it). The default ``transform="lstsq"``
takes T as the least-squares map from zeroed-basis scores to full-basis scores on the training
frames, ``argmin ||N0 V0 T - N V||``: exact for low-rank motion and sign-independent.
``transform="published"`` gives the paper's T.

The published code stops there, so its fill can jump where it meets the data. ``join`` ("tail"
handling) reconstructs the observed samples bordering the gap as well and adds the reconstruction
error found there, interpolated linearly across the gap (constant for an edge gap), so the fill
joins the data continuously.

Confidence per sample: ``exp(-1.5 * border error / 20 mm)`` from the reconstruction's error on the
bordering observed samples, which predicts the error inside; ``EventFill.info["pca_border_error_mm"]``
reports that error per marker. Measurements behind the transform, the join and the confidence:
docs/measurements.md.
"""
from __future__ import annotations

from dataclasses import dataclass
from numbers import Real
from typing import ClassVar

import numpy as np

from ..arrays import cache_distance_statistics, take_distance_statistics
from ..confidence import event_confidence, pca_confidence
from ..constraints import Interval, StrOptions
from ..fill import EventFill, register_method
from ..gaps import GapEvent
from ..take import Take
from ..take_cache import PCA_MOMENTS
from ._support import empty_answer

SIGMA = 200.0  # mm, the paper's weight scale
MM_WEIGHT = 0.02  # weight of the missing marker's own columns
DISTAL_THRESHOLD = 0.5  # R2: drop gapped donors farther than this times the mean distance
MIN_CUM_SV = 0.99
MIN_TRAINING_FRAMES = 3
# Takes longer than this (frames) train on every s-th frame only, s = ceil(frames / TRAINING_FRAMES):
# neighbouring frames at 120 Hz add little, and a long take's 2-minute context (``fill.CONTEXT_SECONDS``)
# would cost every PCA fill 14,400 rows. Every take of the evaluation is shorter (at most 5,920 frames).
TRAINING_FRAMES = 6000
TRANSFORMS = ("lstsq", "published")


def mean_distances(take: Take, marker: int) -> np.ndarray:
    """Mean distance (mm) over frames from ``marker`` to every marker, NaN where never both visible."""
    mean, _, count = take_distance_statistics(take, marker)
    return np.where(count > 0, mean, np.nan)


def principal_components(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Singular values and right singular vectors (as columns) of ``matrix / sqrt(n - 1)``, largest first.

    From the eigen-decomposition of the small covariance matrix: the same as the paper's SVD of the
    frames x coordinates matrix, an order of magnitude faster for long takes.
    """
    return _eigen_components(matrix.T @ matrix / max(matrix.shape[0] - 1, 1))


def _eigen_components(covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``principal_components`` from the covariance matrix."""
    eigenvalues, vectors = np.linalg.eigh(covariance)
    order = np.argsort(eigenvalues)[::-1]
    return np.sqrt(np.clip(eigenvalues[order], 0.0, None)), vectors[:, order]


def _svd_components(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    _, sv, vt = np.linalg.svd(matrix / np.sqrt(max(matrix.shape[0] - 1, 1)), full_matrices=False)
    return sv, vt.T


def _n_components(singular_values: np.ndarray, min_cum_sv: float) -> int:
    total = singular_values.sum()
    if total <= 0:
        return 1
    # Rounding can leave the cumulative sum just below ``min_cum_sv`` (1.0) times the total.
    return min(int(np.searchsorted(np.cumsum(singular_values), min_cum_sv * total) + 1), len(singular_values))


def reconstruct(train: np.ndarray, query: np.ndarray, weights: np.ndarray, target: int,
                min_cum_sv: float = MIN_CUM_SV, transform: str = "lstsq") -> np.ndarray:
    """Federolf reconstruction of one marker's coordinates.

    train: (n, markers, 3) complete frames, query: (q, markers, 3) with the target marker ignored,
    weights: (markers,) per-marker weights, target: the marker to reconstruct,
    transform: ``"lstsq"`` or ``"published"`` (see the module docstring).
    Returns (q, 3) coordinates of the target marker in the frame of ``train``.
    """
    if transform not in TRANSFORMS:
        raise ValueError(f"pca transform must be one of {', '.join(TRANSFORMS)}, got {transform!r}")
    if transform == "lstsq":
        return reconstruct_from_moments(Moments.of(train.reshape(len(train), -1)), query, weights, target, min_cum_sv)
    n, k, _ = train.shape
    columns = slice(3 * target, 3 * target + 3)
    full = train.reshape(n, 3 * k)
    w = np.repeat(weights, 3)
    mean = full.mean(axis=0)
    std = full.std(axis=0)
    std[std == 0] = 1.0
    n_full = (full - mean) / std * w
    m_zero = _zeroed_query(query, mean, std, w, columns)
    # The paper's T depends on the PCs' arbitrary signs: keeps the paper's SVD.
    n_zero = n_full.copy()
    n_zero[:, columns] = 0.0
    sv_full, v_full = _svd_components(n_full)
    sv_zero, v_zero = _svd_components(n_zero)
    count = max(_n_components(sv_full, min_cum_sv), _n_components(sv_zero, min_cum_sv))
    v, v0 = v_full[:, :count], v_zero[:, :count]
    rebuilt = m_zero @ v0 @ (v.T @ v0) @ v.T
    rebuilt = mean + rebuilt * std / w
    return rebuilt[:, columns]


def _zeroed_query(query: np.ndarray, mean: np.ndarray, std: np.ndarray, w: np.ndarray, columns: slice) -> np.ndarray:
    """The query frames normalised like the training matrix with the target's columns 0 (the zeroed
    matrix, whose mean there is 0)."""
    m_zero = (query.reshape(len(query), -1) - mean) / std * w
    m_zero[:, columns] = 0.0
    return m_zero


@dataclass(frozen=True)
class Moments:
    """What the default (lstsq) reconstruction needs of the training frames: their count, and the
    sum and sum of outer products of their rows (n, columns) after subtracting ``shift`` (a fixed
    row, against cancellation). Sums can be taken apart: ``minus`` removes some rows exactly."""

    count: int
    shift: np.ndarray  # (columns,)
    total: np.ndarray  # (columns,) sum of (row - shift)
    products: np.ndarray  # (columns, columns) sum of (row - shift)(row - shift)^T

    @classmethod
    def of(cls, rows: np.ndarray, shift: np.ndarray | None = None) -> "Moments":
        rows = np.asarray(rows, dtype=np.float64)
        if shift is None:
            shift = rows[0].copy() if len(rows) else np.zeros(rows.shape[1])
        centred = rows - shift
        return cls(len(rows), shift, centred.sum(axis=0), centred.T @ centred)

    def minus(self, rows: np.ndarray) -> "Moments":
        """The moments without ``rows`` (which must be among the rows summed)."""
        if len(rows) == 0:
            return self
        return self.combined(Moments.of(rows, self.shift), -1)

    def combined(self, other: "Moments", sign: int = 1) -> "Moments":
        """The moments with (``sign`` 1) or without (-1) the rows of ``other`` (same shift)."""
        return Moments(self.count + sign * other.count, self.shift, self.total + sign * other.total,
                       self.products + sign * other.products)

    def block(self, columns: np.ndarray) -> "Moments":
        """The moments of the rows restricted to ``columns``."""
        return Moments(self.count, self.shift[columns], self.total[columns], self.products[np.ix_(columns, columns)])

    def mean_std_covariance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean, standard deviation (ddof 0, 1 where a column is constant) and covariance (ddof 1)
        of the rows, constant columns' covariance 0 (as centring them exactly gives)."""
        n = self.count
        centred_mean = self.total / n
        scatter = self.products - n * np.outer(centred_mean, centred_mean)
        variance = np.diag(scatter) / n
        mean = self.shift + centred_mean
        constant = variance <= 1e-12 * np.maximum(mean ** 2, 1.0)
        scatter[constant, :] = 0.0
        scatter[:, constant] = 0.0
        std = np.where(constant, 1.0, np.sqrt(np.clip(variance, 0.0, None)))
        return mean, std, scatter / max(n - 1, 1)


def reconstruct_from_moments(moments: Moments, query: np.ndarray, weights: np.ndarray, target: int,
                             min_cum_sv: float = MIN_CUM_SV) -> np.ndarray:
    """``reconstruct`` with ``transform="lstsq"`` from the training frames' ``Moments`` (their
    columns: markers x 3, flattened like ``train``)."""
    k = query.shape[1]
    columns = slice(3 * target, 3 * target + 3)
    w = np.repeat(weights, 3)
    mean, std, raw = moments.mean_std_covariance()
    scale = w / std
    # The normalised training matrix (x - mean) / std * w has covariance raw * scale scale^T.
    covariance = raw * np.outer(scale, scale)
    m_zero = _zeroed_query(query.reshape(len(query), 3 * k), mean, std, w, columns)
    # The zeroed matrix (target columns 0) normalised the same way has the covariance with the
    # target's rows and columns zeroed: one covariance for both bases.
    sv_full, v_full = _eigen_components(covariance)
    cross = covariance  # n_zero.T @ n_full / (n - 1): the target's rows zeroed
    cross[columns, :] = 0.0
    zeroed_cov = cross.copy()
    zeroed_cov[:, columns] = 0.0
    sv_zero, v_zero = _eigen_components(zeroed_cov)
    count = max(_n_components(sv_full, min_cum_sv), _n_components(sv_zero, min_cum_sv))
    v, v0 = v_full[:, :count], v_zero[:, :count]
    # The map from scores in the zeroed basis to scores in the full basis that fits the training
    # frames best, argmin ||n_zero v0 T - n_full v||: exact for low-rank motion and independent of
    # the PCs' signs. Its normal equations are diagonal (v0 are eigenvectors of zeroed_cov), so
    # T = diag(1 / sv0²) v0^T cross v; like lstsq, directions with a negligible sv0 map to 0.
    sv0 = sv_zero[:count]
    usable = sv0 > np.finfo(float).eps * max(moments.count, count) * max(sv_zero[0], 1e-300)
    to_full = np.zeros((count, count))
    to_full[usable] = (v0[:, usable].T @ cross @ v) / (sv0[usable, None] ** 2)
    # Only the target's columns of the full-basis reconstruction are wanted.
    rebuilt = m_zero @ v0 @ to_full @ v[columns].T
    return mean[columns] + rebuilt * std[columns] / w[columns]


def _local_rows(take: Take, frames: np.ndarray, markers: np.ndarray, heads: int = 1) -> np.ndarray:
    """(frames, 3 * markers): the markers' positions minus the mean of the donors (all but the first
    ``heads``)."""
    data = take.positions[np.ix_(frames, markers)]
    return (data - data[:, heads:].mean(axis=1, keepdims=True)).reshape(len(frames), -1)


def _training(visible: np.ndarray, markers: np.ndarray) -> np.ndarray:
    """Training frames: all ``markers`` visible; of a take longer than ``TRAINING_FRAMES``, only
    every s-th frame (by frame number, so a trial take and its source pick the same ones)."""
    frames = visible.shape[0]
    training = visible[:, markers].all(axis=1)
    step = -(-frames // TRAINING_FRAMES)
    if step > 1:
        training[np.arange(frames) % step != 0] = False
    return training


def _key(markers: np.ndarray) -> tuple[int, ...]:
    return tuple(np.asarray(markers).tolist())


def training_moments_of(take: Take, requests: list[tuple[np.ndarray, np.ndarray]]) -> list[Moments]:
    """Per (markers, training) request, the ``Moments`` of the local rows (``_local_rows``) of the
    ``training`` frames of ``markers`` (the filled marker, then its donors), cached per take and
    marker set (a trial take's derived from its source's, see ``_moments``). Requests with the same
    donors, e.g. the markers of one event, share one product (``_shared_moments``)."""
    keys = [_key(markers) for markers, _ in requests]
    cache = take.cache
    found = {key: held for key in keys if (held := cache.peek(PCA_MOMENTS, key)) is not None}
    missing: list[int] = []  # the first request of each key not cached
    for i, key in enumerate(keys):
        if key not in found and all(keys[j] != key for j in missing):
            missing.append(i)
    for group in _donor_groups([requests[i][0] for i in missing]):
        chosen = [requests[missing[i]] for i in group]
        for (markers, _), value in zip(chosen, _moments(take, chosen)):
            found[_key(markers)] = value  # this event's own sums, whatever another thread stored
            cache.put(PCA_MOMENTS, _key(markers), value)
    return [found[key] for key in keys]


def _donor_groups(marker_sets: list[np.ndarray]) -> list[list[int]]:
    """Indices of ``marker_sets`` grouped by their donors (all but the first marker)."""
    groups: dict[tuple[int, ...], list[int]] = {}
    for i, markers in enumerate(marker_sets):
        groups.setdefault(_key(markers[1:]), []).append(i)
    return list(groups.values())


def _moments(take: Take, requests: list[tuple[np.ndarray, np.ndarray]]) -> list[Moments]:
    """Training moments of requests with the same donors; those of a trial take (``TakeCache.derive``:
    its source with samples hidden in ``rows`` only) from its source's, minus the rows that are
    training frames in the source but not in the trial take. The hidden samples' values cancel out
    exactly (up to rounding), so the fill is that of the trial take alone."""
    heads = np.array([markers[0] for markers, _ in requests])
    donors = requests[0][0][1:]
    origin = _origin(take)
    if origin is None:
        return _shared_moments(take, heads, donors, [training for _, training in requests])
    source, rows = origin.take, origin.rows
    source_training = [_training(~source.missing, markers) for markers, _ in requests]
    bases = training_moments_of(source, list(zip((markers for markers, _ in requests), source_training)))
    frames = np.arange(take.n_frames)[rows]
    removed, derived = [], []
    for (_, training), base, before in zip(requests, bases, source_training):
        hidden = np.zeros(take.n_frames, dtype=bool)  # training frames of the source, not of the take
        hidden[frames[before[rows] & ~training[rows]]] = True
        removed.append(hidden)
        # Only rows hidden in ``rows`` may differ; anything else is computed directly.
        derived.append(base.count - int(hidden.sum()) == int(training.sum())
                       and not (training[rows] & ~before[rows]).any())
    out = [None] * len(requests)
    # The removed rows share one product when the bases share the donors' shift (one product made them).
    same_shift = all(np.array_equal(b.shift[3:], bases[0].shift[3:]) for b in bases)
    use = [i for i, ok in enumerate(derived) if ok and same_shift]
    if use:
        shift = np.concatenate([bases[i].shift[:3] for i in use] + [bases[use[0]].shift[3:]])
        parts = _shared_moments(source, heads[use], donors, [removed[i] for i in use], shift)
        for i, part in zip(use, parts):
            out[i] = bases[i].combined(part, -1)
    for i in range(len(requests)):
        if out[i] is None:
            out[i] = _minus_or_direct(take, source, requests[i], bases[i], removed[i], derived[i])
    return out


def _origin(take: Take):
    """The take ``take`` is a trial take of (``TakeCache.origin``), or None."""
    return take.cache.origin


def _minus_or_direct(take: Take, source: Take, request, base: Moments, removed: np.ndarray,
                     derived: bool) -> Moments:
    """One request's moments: ``base`` minus the ``removed`` rows of ``source``, or computed directly."""
    markers, training = request
    if derived:
        return base.minus(_local_rows(source, np.flatnonzero(removed), markers))
    return Moments.of(_local_rows(take, np.flatnonzero(training), markers))


def _shared_moments(take: Take, heads: np.ndarray, donors: np.ndarray, frame_sets: list[np.ndarray],
                    shift: np.ndarray | None = None) -> list[Moments]:
    """Per head, the moments of the local rows of [head, *donors] over its frames (a bool mask), all
    from one product over [*heads, *donors] on the frames common to every head, plus each head's own
    remaining frames. ``shift``: that of the [*heads, *donors] rows (default their first common row)."""
    common = np.logical_and.reduce(frame_sets)
    if shift is None and not common.any():
        return [Moments.of(_local_rows(take, np.flatnonzero(frames), np.concatenate([[h], donors])))
                for h, frames in zip(heads, frame_sets)]
    union = np.concatenate([heads, donors])
    together = Moments.of(_local_rows(take, np.flatnonzero(common), union, len(heads)), shift)
    donor_columns = np.arange(3 * len(heads), 3 * len(union))
    out = []
    for i, (head, frames) in enumerate(zip(heads, frame_sets)):
        part = together.block(np.concatenate([np.arange(3 * i, 3 * i + 3), donor_columns]))
        extra = np.flatnonzero(frames & ~common)
        if len(extra):
            part = part.combined(Moments.of(_local_rows(take, extra, np.concatenate([[head], donors])), part.shift))
        out.append(part)
    return out


def _donors(take: Take, visible: np.ndarray, marker: int, frames: np.ndarray, distal_threshold: float,
            distances: np.ndarray) -> np.ndarray:
    """Donor markers for ``marker`` over gap ``frames`` (R2 rule, see module docstring)."""
    # Unlabelled points (``*12``) may be different markers over time: never donors.
    candidates = visible[frames].all(axis=0) & ~np.asarray(take.unlabelled, dtype=bool)
    candidates[marker] = False
    finite = np.isfinite(distances)
    finite[marker] = False
    if not finite.any():
        return np.flatnonzero(candidates)
    threshold = distal_threshold * np.mean(distances[finite])
    gapped = ~visible.all(axis=0)
    distal = ~(distances <= threshold)  # NaN distance counts as distal
    keep = candidates & ~(gapped & distal)
    # Beyond the published rule: a near donor visible on only a few frames (e.g. a swapped label
    # seen briefly) would shrink the training set to nothing; drop donors that halve it.
    complete = keep & ~gapped
    base = visible[:, complete].all(axis=1) & visible[:, marker]
    for j in np.flatnonzero(keep & gapped):
        if (base & visible[:, j]).sum() < 0.5 * base.sum():
            keep[j] = False
    return np.flatnonzero(keep)


@dataclass(frozen=True)
class PcaOptions:
    """The published parameters (module docstring), ``join`` the continuous join to the data and
    ``transform`` "lstsq" or "published"."""

    _parameter_constraints: ClassVar[dict] = {
        "sigma": [Interval(Real, 0, None, closed="neither")],
        "mm_weight": [Interval(Real, 0, None, closed="neither")],
        "distal_threshold": [Interval(Real, 0, None, closed="left")],
        "min_cum_sv": [Interval(Real, 0, 1, closed="right")],
        "join": [bool],
        "transform": [StrOptions(TRANSFORMS)],
    }

    sigma: float = SIGMA
    mm_weight: float = MM_WEIGHT
    distal_threshold: float = DISTAL_THRESHOLD
    min_cum_sv: float = MIN_CUM_SV
    join: bool = True
    transform: str = "lstsq"


@dataclass(frozen=True)
class _Plan:
    """What one marker's reconstruction uses: its missing frames in the event, donors (``markers``
    is the marker, then its donors), training frames and weights."""

    column: int
    frames: np.ndarray
    markers: np.ndarray
    training: np.ndarray
    weights: np.ndarray


def _plan(take: Take, visible: np.ndarray, event: GapEvent, column: int, options: PcaOptions) -> _Plan | str:
    """The marker's ``_Plan``, or why it cannot be filled."""
    marker = event.markers[column]
    window = np.arange(event.start, event.stop)
    frames = window[~visible[window, marker]]  # this marker's missing frames in the event
    if len(frames) == 0:
        return "pca: no sample of this marker is missing in the event"
    distances = mean_distances(take, marker)
    donors = _donors(take, visible, marker, frames, options.distal_threshold, distances)
    if len(donors) == 0:
        return "pca: no other marker is visible throughout the gap"
    markers = np.concatenate([[marker], donors])
    training = _training(visible, markers)
    if training.sum() < MIN_TRAINING_FRAMES:
        return f"pca: only {int(training.sum())} frames show this marker with its {len(donors)} donor markers"
    weights = np.exp(-distances[donors] ** 2 / (2.0 * options.sigma ** 2))
    return _Plan(column, frames, markers, training, np.concatenate([[options.mm_weight], weights]))


@register_method("pca", PcaOptions)
def fill_pca(take: Take, event: GapEvent, prior, options: PcaOptions) -> EventFill:
    """Fill each marker of the event from the other markers by the take's own PCA (see module docstring)."""
    visible = ~take.missing
    out = empty_answer(event)
    reasons: dict[int, str] = {}
    border_error: dict[str, float] = {}
    confidence = np.zeros(out.shape[:2])
    fallback_confidence = event_confidence(event, take.rate)
    cache_distance_statistics(take, event.markers)
    plans = []
    for column, marker in enumerate(event.markers):
        plan = _plan(take, visible, event, column, options)
        if isinstance(plan, str):
            reasons[marker] = plan
        else:
            plans.append(plan)
    moments = [None] * len(plans)
    if options.transform == "lstsq":  # the event's markers mostly share donors: one product for them
        moments = training_moments_of(take, [(plan.markers, plan.training) for plan in plans])
    for plan, moment in zip(plans, moments):
        frames, column = plan.frames, plan.column
        values, error = _reconstruct_marker(take, visible, plan, moment, options)
        if error is not None:
            # How well the PCA explains this marker next to the gap: a diagnostic in the report.
            border_error[take.labels[event.markers[column]]] = round(float(np.linalg.norm(error, axis=1).mean()), 3)
            confidence[frames - event.start, column] = pca_confidence(np.linalg.norm(error, axis=1).mean())
        else:
            confidence[:, column] = fallback_confidence[:, column]
        out[frames - event.start, column] = values
    return EventFill(out, confidence=confidence, reasons=reasons, method="pca",
                     info={"pca_border_error_mm": border_error})


def _reconstruct_marker(take: Take, visible: np.ndarray, plan: _Plan, moments: Moments | None,
                        options: PcaOptions) -> tuple[np.ndarray, np.ndarray | None]:
    """One marker's values at its missing frames (joined to the data when ``options.join``), and the
    reconstruction error at the observed samples bordering them (None without any)."""
    positions, frames, markers = take.positions, plan.frames, plan.markers
    marker, donors = markers[0], markers[1:]
    # Observed samples bordering each gap, reconstructed too for the join.
    borders = np.unique(np.concatenate([frames - 1, frames + 1]))
    borders = borders[(borders >= 0) & (borders < take.n_frames)]
    borders = borders[visible[borders, marker] & visible[borders][:, donors].all(axis=1)]
    query_frames = np.concatenate([frames, borders])
    # Mean donor trajectory: a coordinate system moving with the subject (only where needed).
    query = positions[np.ix_(query_frames, markers)]
    moving = query[:, 1:].mean(axis=1, keepdims=True)
    local = query - moving
    if moments is not None:
        rebuilt = reconstruct_from_moments(moments, local, plan.weights, 0, options.min_cum_sv)
    else:
        train = _local_rows(take, np.flatnonzero(plan.training), markers).reshape(-1, len(markers), 3)
        rebuilt = reconstruct(train, local, plan.weights, 0, options.min_cum_sv, options.transform)
    rebuilt += moving[:, 0]
    values = rebuilt[:len(frames)]
    if not len(borders):
        return values, None
    error = positions[borders, marker] - rebuilt[len(frames):]
    if options.join:
        # Linear in time between the nearest border on each side (constant beyond the last one).
        correction = np.stack([np.interp(frames, borders, error[:, axis]) for axis in range(3)], axis=1)
        values = values + correction
    return values, error
