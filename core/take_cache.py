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
statistics, PCA training moments) instead of computing them again.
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
    while their total ``size`` stays within ``max_bytes`` (None: exactly ``entries``)."""

    name: str
    entries: int
    max_bytes: int | None = None
    size: Callable[[Any], int] | None = None


def _prior_bytes(value) -> int:
    """Memory of a cached own-take prior: its positions and search trees (0 for None)."""
    if value is None:
        return 0
    from .search import held_bytes

    return value.positions.nbytes + held_bytes(value)


# Every kind of per-take value, with its bound. The value types are named for readers; the
# modules that compute them own their meaning.
MISSING: Slot[np.ndarray] = Slot("missing mask", 1)  # (frames, markers) bool, read-only
SEGMENTS: Slot[Any] = Slot("segment model", 1)  # core.segments.Segments
DISTANCE_STATISTICS: Slot[tuple] = Slot("distance statistics", 4096)  # marker -> (mean, std, count)
VERTICAL_AXIS: Slot[int] = Slot("vertical axis", 1)  # core.normalise.vertical_axis
OWN_PRIORS: Slot[Any] = Slot("own-take priors", 8, 256 * 2 ** 20, _prior_bytes)  # datadriven; Prior | None
PCA_MOMENTS: Slot[Any] = Slot("pca training moments", 32)  # marker set -> core.methods.pca.Moments
SLOTS = (MISSING, SEGMENTS, DISTANCE_STATISTICS, VERTICAL_AXIS, OWN_PRIORS, PCA_MOMENTS)


@dataclass(frozen=True)
class Origin:
    """The take a trial take was made from: the same frames, with samples hidden in ``rows`` only."""

    take: "Take"
    rows: slice


class TakeCache:
    """The cached quantities of one positions array (module docstring). Thread-safe."""

    def __init__(self, positions: np.ndarray | None = None):
        self.positions = positions
        self.origin: Origin | None = None
        self._lock = threading.Lock()
        self._tables: dict[str, OrderedDict] = {slot.name: OrderedDict() for slot in SLOTS}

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
            value = table.setdefault(key, value)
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

    def _table(self, slot: Slot) -> OrderedDict:
        table = self._tables.get(slot.name)
        if table is None:
            raise KeyError(f"{slot.name!r} is not a take cache slot")
        return table

    @staticmethod
    def _trim(slot: Slot, table: OrderedDict) -> None:
        """Drop the least recently used entries beyond ``slot``'s bound (called under the lock)."""
        while len(table) > slot.entries:
            if slot.max_bytes is not None and sum(slot.size(v) for v in table.values()) <= slot.max_bytes:
                break
            table.popitem(last=False)
