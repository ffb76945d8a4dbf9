"""The Take: one motion capture recording as arrays, independent of any file format."""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from .take_cache import FINITE, MISSING, SEGMENTS, Crop, TakeCache

_NEW_CACHE = threading.Lock()  # two threads asking a new take for its cache get the same one


@dataclass(frozen=True)
class FilledRange:
    """Samples ``[start, stop)`` (0-based frame indices) of one marker that a fill calculated
    rather than measured. ``method`` and ``confidence`` (0-1, NaN when unknown) describe the fill."""

    marker: str  # the take's clean label
    start: int
    stop: int
    method: str = ""
    confidence: float = math.nan


@dataclass
class Take:
    """Marker trajectories of one take.

    positions: (frames, markers, 3) float64 millimetres in the file's world axes; NaN = missing.
    labels: clean marker names (subject prefix stripped), unique within the take.
    original_labels: labels as stored in the file, used when writing back.
    unlabelled: per marker, True for unlabelled/virtual points such as ``*0``.
    units: the file's point units ("mm", "cm", "m"); positions are always millimetres.
    source_path: the file this take was read from; used as the template on write-back.
    filled: the sample ranges a fill generated (``FilledRange``); ``read_c3d`` restores them and
        ``write_c3d`` marks them in the file. ``generated`` is the same as a mask.

    Quantities derived from ``positions`` (missing mask, segment model, the methods' per-take
    values) live in ``cache``, one ``TakeCache`` per positions array.
    """

    labels: list[str]
    positions: np.ndarray
    rate: float
    first_frame: int = 1
    units: str = "mm"
    original_labels: list[str] = field(default_factory=list)
    unlabelled: np.ndarray | None = None
    source_path: str | None = None
    filled: tuple[FilledRange, ...] = ()
    _cache: TakeCache | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise ValueError(f"positions must have shape (frames, markers, 3), got {self.positions.shape}")
        if self.positions.shape[1] != len(self.labels):
            raise ValueError(f"{len(self.labels)} labels for {self.positions.shape[1]} markers")
        if len(set(self.labels)) != len(self.labels):
            raise ValueError("marker labels must be unique")
        if not self.original_labels:
            self.original_labels = list(self.labels)
        if self.unlabelled is None:
            self.unlabelled = np.zeros(len(self.labels), dtype=bool)

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_markers(self) -> int:
        return self.positions.shape[1]

    @property
    def cache(self) -> TakeCache:
        """The ``TakeCache`` of the current ``positions`` array (a new, empty one once it is replaced)."""
        cache = self._cache
        if cache is None or cache.positions is not self.positions:
            with _NEW_CACHE:
                cache = self._cache
                if cache is None or cache.positions is not self.positions:
                    cache = self._cache = TakeCache(self.positions)
        return cache

    def crop(self, lo: int, hi: int) -> "Take":
        """Frames ``[lo, hi)`` as a take of their own: a view of the positions (no copy), with this
        take's segment model; its cache records the crop (``TakeCache.crop``)."""
        out = self.with_positions(self.positions[lo:hi], same_segments=True)
        out.cache.crop = Crop(self.cache, int(lo), int(hi))
        return out

    def share_cache(self) -> "Take":
        """Use the cache of an earlier take with the same content (``take_cache.shared_cache``);
        returns the take."""
        from .take_cache import shared_cache

        self._cache = shared_cache(self)
        return self

    @property
    def missing(self) -> np.ndarray:
        """(frames, markers) bool, read-only: True where a sample is missing.

        Computed once per take (methods ask for it once per gap event) and recomputed when
        ``positions`` is replaced; positions changed in place are not seen: use ``with_positions``.
        """
        return self.cache.get(MISSING, None, lambda: self._derived_mask(MISSING, _nan_mask))

    @property
    def finite(self) -> np.ndarray:
        """(frames, markers) bool, read-only: True where all three coordinates of a sample are finite
        (``missing`` marks NaN only: an infinite sample is neither). Computed once per take, like
        ``missing``."""
        return self.cache.get(FINITE, None, lambda: self._derived_mask(FINITE, _finite_mask))

    def _derived_mask(self, slot, mask_of) -> np.ndarray:
        """``mask_of(positions)``; for a trial take (``TakeCache.origin``: its source with samples
        hidden in some rows only) its source's mask with those rows computed anew."""
        origin = self.cache.origin
        if origin is None:
            mask = mask_of(self.positions)
        else:
            source = origin.take.missing if slot is MISSING else origin.take.finite
            mask = source.copy()
            mask[origin.rows] = mask_of(self.positions[origin.rows])
        mask.flags.writeable = False
        return mask

    @property
    def segments(self):
        """The take's segment model (``core.segments.find_segments``), computed once per take."""
        from .segments import find_segments

        return self.cache.get(SEGMENTS, None, lambda: find_segments(self))

    @property
    def generated(self) -> np.ndarray:
        """(frames, markers) bool: True on the present samples of the ``filled`` ranges."""
        mask = np.zeros((self.n_frames, self.n_markers), dtype=bool)
        column = {label: k for k, label in enumerate(self.labels)}
        for r in self.filled:
            if r.marker in column:
                mask[max(r.start, 0):r.stop, column[r.marker]] = True
        return mask & ~self.missing

    @property
    def duration(self) -> float:
        return self.n_frames / self.rate

    def index(self, label: str) -> int:
        return self.labels.index(label)

    def indices(self, labels) -> list[int]:
        return [self.labels.index(name) for name in labels]

    def with_positions(self, positions: np.ndarray, filled: tuple[FilledRange, ...] | None = None,
                       same_segments: bool = False) -> "Take":
        """A copy of this take with other positions (same markers and metadata); ``filled``
        replaces the filled ranges (default: kept); with ``same_segments`` it keeps this take's
        segment model (e.g. a few samples hidden for a trial)."""
        out = Take(
            labels=list(self.labels),
            positions=positions,
            rate=self.rate,
            first_frame=self.first_frame,
            units=self.units,
            original_labels=list(self.original_labels),
            unlabelled=self.unlabelled.copy(),
            source_path=self.source_path,
            filled=tuple(self.filled if filled is None else filled),
        )
        if same_segments:
            segments = self.cache.peek(SEGMENTS, None)
            if segments is not None:
                out.cache.put(SEGMENTS, None, segments)
        return out


def _nan_mask(p: np.ndarray) -> np.ndarray:
    return np.isnan(p[..., 0]) | np.isnan(p[..., 1]) | np.isnan(p[..., 2])  # several times faster than .any(axis=2)


def _finite_mask(p: np.ndarray) -> np.ndarray:
    return np.isfinite(p[..., 0]) & np.isfinite(p[..., 1]) & np.isfinite(p[..., 2])


def restore_exact(positions: np.ndarray, reference: np.ndarray, key_scale: float) -> np.ndarray:
    """``positions`` read back from float32 keys (key / key_scale), with exact ``reference`` values
    wherever the key is still the one ``reference`` gave (``float32(reference * key_scale)``).

    Blender stores keys in float32 and in other units than the file, so key / key_scale is only
    within an ulp of the file's value (docs/measurements.md). Samples whose key was not edited get the file's value back bit-identically; edited keys, fills and missing samples
    keep ``positions``.
    """
    positions = np.asarray(positions, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if reference.shape != positions.shape:
        raise ValueError(f"reference shape {reference.shape} differs from positions {positions.shape}")
    with np.errstate(invalid="ignore", over="ignore"):
        keys = (positions * key_scale).astype(np.float32)
        same = ((reference * key_scale).astype(np.float32) == keys).all(axis=-1)  # NaN never matches
    out = positions.copy()
    out[same] = reference[same]
    return out


def filled_ranges(labels: list[str], mask: np.ndarray, method: str = "",
                  confidence: np.ndarray | None = None) -> tuple[FilledRange, ...]:
    """The runs of True in a (frames, markers) ``mask`` as ``FilledRange``s, each with ``method``
    and the mean of ``confidence`` (same shape as mask) over the run, or NaN."""
    mask = np.asarray(mask, dtype=bool)
    padded = np.zeros((mask.shape[0] + 2, mask.shape[1]), dtype=np.int8)
    padded[1:-1] = mask
    edges = np.diff(padded, axis=0)
    starts, stops = np.argwhere(edges.T == 1), np.argwhere(edges.T == -1)  # sorted by marker, frame
    ranges = []
    for (k, start), (_, stop) in zip(starts, stops):
        value = float(np.mean(confidence[start:stop, k])) if confidence is not None else math.nan
        ranges.append(FilledRange(labels[k], int(start), int(stop), method, value))
    return tuple(ranges)
