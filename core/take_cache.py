"""The per-take cache: quantities derived from a take's positions, computed once and shared by every
event, validation trial and candidate method of a fill.

One ``TakeCache`` belongs to one positions array (``Take.cache`` makes a new one when the take's
``positions`` is replaced, so a change of positions invalidates everything by construction; positions
changed in place are not seen: use ``Take.with_positions``). What it may hold is declared here, once,
as ``Slot``s: each slot is a bounded least-recently-used table of one kind of value, and nothing else
is stored. Values are computed outside the lock (events on other threads go on meanwhile); when two
threads compute the same entry, the first one stored is kept and returned to both.

A trial take of ``auto`` (its source with a few samples hidden, same frames) records that in
``origin``: a method may then derive its take-wide quantities from the source's (distance
statistics, PCA training moments) instead of computing them again. A crop of a take (``Take.crop``,
the views ``fill`` makes around events) records it in ``crop``, and ``shared_cache`` lets a take
rebuilt with the same content (a Blender session reads its keys for every fill) use an earlier
take's cache.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Generic, Hashable, TypeVar

import numpy as np

if TYPE_CHECKING:
    from .take import Take

T = TypeVar("T")


@dataclass(frozen=True)
class Slot(Generic[T]):
    """One kind of cached value: at least ``entries`` are kept (the most recently used), and more
    while their total ``size`` stays within ``max_bytes`` (None: exactly ``entries``). A value's size
    is taken when it is stored, or at every count when it ``grows`` (a prior gains search trees)."""

    name: str
    entries: int
    max_bytes: int | None = None
    size: Callable[[Any], int] | None = None
    grows: bool = False


def _prior_bytes(value) -> int:
    """Memory of a cached own-take prior: its positions and search trees (0 for None)."""
    if value is None:
        return 0
    from .search import held_bytes

    return value.positions.nbytes + held_bytes(value)


def _arrays_bytes(value) -> int:
    """Memory of the arrays of a held tuple: its arrays and the ``errors`` arrays of a validation."""
    arrays = []
    for part in value:
        if isinstance(part, np.ndarray):
            arrays.append(part)
        elif isinstance(getattr(part, "errors", None), dict):
            arrays.extend(a for a in part.errors.values() if isinstance(a, np.ndarray))
    return sum(a.nbytes for a in arrays)


# Every kind of per-take value, with its bound. The value types are named for readers; the
# modules that compute them own their meaning.
MISSING: Slot[np.ndarray] = Slot("missing mask", 1)  # (frames, markers) bool, read-only
FINITE: Slot[np.ndarray] = Slot("finite mask", 1)  # (frames, markers) bool, read-only
Z_UP32: Slot[np.ndarray] = Slot("z-up float32 positions", 1)  # vertical axis -> (frames, markers, 3), read-only
SEGMENTS: Slot[Any] = Slot("segment model", 1)  # core.segments.Segments
DISTANCE_STATISTICS: Slot[tuple] = Slot("distance statistics", 4096)  # marker -> (mean, std, count)
VERTICAL_AXIS: Slot[int] = Slot("vertical axis", 1)  # core.normalise.vertical_axis
OWN_PRIORS: Slot[Any] = Slot("own-take priors", 8, 256 * 2 ** 20, _prior_bytes, grows=True)  # datadriven; Prior | None
PCA_MOMENTS: Slot[Any] = Slot("pca training moments", 32)  # marker set -> core.methods.pca.Moments
KINEMATIC_CHAINS: Slot[tuple] = Slot("kinematic chains", 4)  # id(segments) -> (kinematic.Chain, segments)
# auto, per event: its validation and each candidate's fill, held as tuples (value, what keeps the
# key's identities alive ...); a few KB each for short gaps.
VALIDATIONS: Slot[tuple] = Slot("auto validations", 256, 64 * 2 ** 20, _arrays_bytes)
ANSWERS: Slot[tuple] = Slot("auto candidate answers", 256, 64 * 2 ** 20, _arrays_bytes)
SLOTS = (MISSING, FINITE, Z_UP32, SEGMENTS, DISTANCE_STATISTICS, VERTICAL_AXIS, OWN_PRIORS, PCA_MOMENTS, KINEMATIC_CHAINS, VALIDATIONS,
         ANSWERS)
_SLOT_NAMES = frozenset(slot.name for slot in SLOTS)


@dataclass(frozen=True)
class Origin:
    """The take a trial take was made from: the same frames, with samples hidden in ``rows`` only."""

    take: "Take"
    rows: slice


@dataclass(frozen=True)
class Crop:
    """A take made of frames ``[lo, hi)`` of another (``Take.crop``), whose cache is ``cache``."""

    cache: "TakeCache"
    lo: int
    hi: int


class TakeCache:
    """The cached quantities of one positions array (module docstring). Thread-safe."""

    def __init__(self, positions: np.ndarray | None = None):
        self.positions = positions
        self.origin: Origin | None = None
        self.crop: Crop | None = None
        self._lock = threading.Lock()
        self._tables: dict[str, OrderedDict] = {}  # made on first use: trial takes use few slots
        self._sizes: dict[str, dict] = {}  # per slot with max_bytes: key -> size when stored
        self._totals: dict[str, int] = {}  # and their sum

    def __reduce__(self):
        # A copied or pickled take starts with an empty cache (a lock cannot be pickled).
        return (TakeCache, ())

    def get(self, slot: Slot[T], key: Hashable, make: Callable[[], T]) -> T:
        """The value of ``key`` in ``slot``, computed by ``make()`` if not held."""
        table = self._table(slot)
        with self._lock:
            if key in table:
                table.move_to_end(key)
                return table[key]
        value = make()  # outside the lock: events on other threads go on meanwhile
        return self.put(slot, key, value)

    def peek(self, slot: Slot[T], key: Hashable, default=None):
        """The value of ``key`` if held (counts as a use), else ``default``; computes nothing."""
        table = self._table(slot)
        with self._lock:
            if key not in table:
                return default
            table.move_to_end(key)
            return table[key]

    def put(self, slot: Slot[T], key: Hashable, value: T) -> T:
        """Store ``value`` unless ``key`` is held already; returns the held value."""
        table = self._table(slot)
        with self._lock:
            if key not in table:
                table[key] = value
                if slot.max_bytes is not None and not slot.grows:
                    size = self._sizes.setdefault(slot.name, {})[key] = slot.size(value)
                    self._totals[slot.name] = self._totals.get(slot.name, 0) + size
            value = table[key]
            table.move_to_end(key)
            self._trim(slot, table)
        return value

    def missing_keys(self, slot: Slot, keys) -> list:
        """Those of ``keys`` (in order, once each) that ``slot`` does not hold."""
        table = self._table(slot)
        with self._lock:
            return [key for key in dict.fromkeys(keys) if key not in table]

    def __len__(self) -> int:
        with self._lock:
            return sum(len(table) for table in self._tables.values())

    def held(self, slot: Slot) -> int:
        """How many entries ``slot`` holds."""
        with self._lock:
            return len(self._table(slot))

    def derive(self, source: "Take", rows: slice) -> None:
        """Record that this take is ``source`` with samples hidden in ``rows`` only (same frames)."""
        if self.positions is not None and len(self.positions) != source.n_frames:
            raise ValueError(f"a {len(self.positions)}-frame take derived from a {source.n_frames}-frame one")
        self.origin = Origin(source, rows)

    def rebind(self, positions: np.ndarray) -> None:
        """Serve ``positions``, an array equal to the one this cache was made for (``shared_cache``)."""
        self.positions = positions

    def outermost(self) -> tuple["TakeCache", tuple]:
        """The cache of the take this one's take was cropped from (itself when not a crop), and the
        crop in that take's frames (``()`` when not a crop): where a result of the crop may be kept
        so that a later fill of the whole take, which makes its crops anew, finds it."""
        cache, lo, hi = self, 0, None
        while cache.crop is not None:
            crop = cache.crop
            lo, hi = crop.lo + lo, crop.lo + (crop.hi - crop.lo if hi is None else hi)
            cache = crop.cache
        return cache, (() if hi is None else (lo, hi))

    def _table(self, slot: Slot) -> OrderedDict:
        table = self._tables.get(slot.name)
        if table is None:
            if slot.name not in _SLOT_NAMES:
                raise KeyError(f"{slot.name!r} is not a take cache slot")
            table = self._tables.setdefault(slot.name, OrderedDict())  # atomic: one table per slot
        return table

    def _trim(self, slot: Slot, table: OrderedDict) -> None:
        """Drop the least recently used entries beyond ``slot``'s bound (called under the lock)."""
        if len(table) <= slot.entries:
            return
        if slot.max_bytes is None:
            while len(table) > slot.entries:
                table.popitem(last=False)
            return
        if slot.grows:  # sizes change after storing: counted anew (such slots hold few entries)
            sizes = {key: slot.size(value) for key, value in table.items()}
            total = sum(sizes.values())
        else:
            sizes = self._sizes[slot.name]
            total = self._totals.get(slot.name, 0)
        while len(table) > slot.entries and total > slot.max_bytes:
            key, _ = table.popitem(last=False)
            total -= sizes.pop(key)
        if not slot.grows:
            self._totals[slot.name] = total


# Takes whose caches a process keeps for another Take of the same content (``shared_cache``).
SHARED_TAKES = 2
_shared: "OrderedDict[bytes, TakeCache]" = OrderedDict()
_shared_lock = threading.Lock()


def shared_cache(take: "Take") -> TakeCache:
    """The cache of an earlier take with the same content (positions, labels, rate, first frame,
    unlabelled flags), now serving ``take``; else ``take``'s own, kept for the next such take.

    For a caller that rebuilds an unchanged take from elsewhere (the Blender scene reads its keys
    for every fill): the next fill then starts with what the previous one computed. The content
    is compared by a digest of its bytes (a few ms for a take of minutes); the earlier take gets a
    cache of its own when next asked."""
    digest = _digest(take)
    with _shared_lock:
        cache = _shared.get(digest)
        if cache is None:
            cache = _shared[digest] = take.cache
        _shared.move_to_end(digest)
        while len(_shared) > SHARED_TAKES:
            _shared.popitem(last=False)
        cache.rebind(take.positions)
    return cache


def _digest(take: "Take") -> bytes:
    import hashlib

    h = hashlib.blake2b(digest_size=20)
    h.update(repr((tuple(take.labels), float(take.rate), int(take.first_frame), take.positions.shape)).encode())
    h.update(np.ascontiguousarray(take.unlabelled, dtype=bool).tobytes())
    h.update(np.ascontiguousarray(take.positions).tobytes())
    return h.digest()
