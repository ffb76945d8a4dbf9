"""The prior database of the data-driven filler (docs/design.md#prior-database): complete poses of many takes.

A ``Prior`` holds the complete frames (every prior marker observed) of its source takes as one
float32 array in Z-up millimetres, cut into clips of consecutive frames. Velocities and
accelerations are not stored: ``Prior.motion`` computes them for the frames a search returns, at
any resolution r_max / 2^i, with central differences of stride 2^i inside the clip. Every level
therefore uses all frames of the finest level (all sampling phases), so the multi-resolution
pyramid of the paper costs no memory beyond the positions (the paper's bound is twice the data).

Caches are ``.npz`` files (uncompressed, so they load fast) with an embedded JSON manifest of
source paths, sizes and mtimes: ``update_prior`` re-reads only sources that are new or changed.
"""
from __future__ import annotations

import json
import os
import stat
import threading
import time
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
from numpy.lib import format as npformat

from . import files
from .errors import MarkerSetError
from .markerset import CMU41
from .normalise import to_z_up, vertical_axis
from .take import Take
from .take_cache import Z_UP32

CACHE_VERSION = 1
DEFAULT_LEVELS = 3


@dataclass(eq=False)
class Prior:
    """Complete poses of a set of takes.

    labels: marker names, the columns of ``positions``.
    positions: (frames, markers, 3) float32, mm, Z-up; every sample observed.
    clips: (n_clips + 1,) frame offsets; clip c is frames clips[c]:clips[c + 1] (consecutive samples).
    rates: (n_clips,) sampling rate of each clip in Hz.
    sources: one dict per source take (path, size, mtime, clips: [first, stop) clip range, frames).
    levels: number of resolutions r_max / 2^i, i < levels, used by the multi-resolution solver.
    """

    labels: tuple[str, ...]
    positions: np.ndarray
    clips: np.ndarray
    rates: np.ndarray
    sources: list[dict] = field(default_factory=list)
    levels: int = DEFAULT_LEVELS
    cache: dict = field(default_factory=dict, repr=False)  # search structures (core.search)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_clips(self) -> int:
        return int(len(self.rates))

    @property
    def rate(self) -> float:
        """r_max: the highest clip rate."""
        return float(self.rates.max()) if len(self.rates) else 0.0

    @property
    def level_rates(self) -> list[float]:
        return [self.rate / 2 ** i for i in range(self.levels)]

    @property
    def nbytes(self) -> int:
        return int(self.positions.nbytes + self.clips.nbytes + self.rates.nbytes)

    def indices(self, labels: Iterable[str]) -> list[int]:
        missing = [n for n in labels if n not in self.labels]
        if missing:
            raise MarkerSetError(f"prior has no marker {', '.join(missing)}")
        return [self.labels.index(n) for n in labels]

    def clip_of(self, frames: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.clips, frames, side="right") - 1

    def motion(self, frames: np.ndarray, markers: Sequence[int] | None, rate: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities (mm/s) and accelerations (mm/s²) of ``frames`` at resolution ``rate``.

        Central differences with stride s = round(clip rate / rate) samples (s = 2^i for level i),
        clamped to the clip: at clip ends velocities become one-sided and accelerations zero.
        Returns float64 arrays of shape frames.shape + (markers, 3).
        """
        frames = np.asarray(frames, dtype=np.int64)
        flat = frames.ravel()
        clip = self.clip_of(flat)
        lo_bound, hi_bound = self.clips[clip], self.clips[clip + 1] - 1
        clip_rate = self.rates[clip]
        stride = np.maximum(1, np.rint(clip_rate / rate)).astype(np.int64)
        lo = np.maximum(flat - stride, lo_bound)
        hi = np.minimum(flat + stride, hi_bound)
        p, p_lo, p_hi = (self._rows(f, markers) for f in (flat, lo, hi))
        span = (hi - lo) / clip_rate
        with np.errstate(invalid="ignore", divide="ignore"):
            v = (p_hi - p_lo) / span[:, None, None]
        v[span == 0] = 0.0
        symmetric = (flat - lo == stride) & (hi - flat == stride)
        h = (stride / clip_rate)[:, None, None]
        a = np.where(symmetric[:, None, None], (p_hi - 2.0 * p + p_lo) / h ** 2, 0.0)
        shape = frames.shape + p.shape[1:]
        return p.reshape(shape), v.reshape(shape), a.reshape(shape)

    def _rows(self, frames: np.ndarray, markers: Sequence[int] | None) -> np.ndarray:
        """float64 positions of ``frames`` (n,), all markers or only ``markers`` (gathered alone)."""
        if markers is None:
            return self.positions[frames].astype(np.float64)
        return self.positions[frames[:, None], list(markers)].astype(np.float64)

    def subset(self, labels: Sequence[str]) -> "Prior":
        """The same frames with only ``labels`` (a copy of those columns)."""
        cols = self.indices(labels)
        return Prior(tuple(labels), np.ascontiguousarray(self.positions[:, cols]), self.clips.copy(),
                     self.rates.copy(), [dict(s) for s in self.sources], self.levels)


# --------------------------------------------------------------------------------------------- build

def _source_label(take: Take, index: int) -> str:
    return take.source_path or f"take {index}"


def default_labels(takes: Sequence[Take]) -> tuple[str, ...]:
    """CMU41 when every take has it, else the labelled markers common to all takes (first take's order)."""
    if not takes:
        return CMU41
    sets = [set(t.labels) for t in takes]
    if all(set(CMU41) <= s for s in sets):
        return CMU41
    first = takes[0]
    common = [n for i, n in enumerate(first.labels) if not first.unlabelled[i] and all(n in s for s in sets)]
    if not common:
        raise MarkerSetError("the takes share no marker label; they cannot form one prior")
    return tuple(common)


def _complete_runs(complete: np.ndarray, min_length: int) -> list[tuple[int, int]]:
    padded = np.concatenate([[False], complete, [False]]).astype(np.int8)
    edges = np.diff(padded)
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(int(a), int(b)) for a, b in zip(starts, stops) if b - a >= min_length]


@dataclass(frozen=True, eq=False)
class SourcePart:
    """One take's share of a prior: its complete frames in the prior's marker order (``source_part``).

    block: (kept, markers, 3) float32, Z-up; runs: clip lengths (sum = kept); rate: Hz;
    info: the manifest's source entry without its clip range (path, size, mtime, frames, kept, up).
    """

    block: np.ndarray
    runs: tuple[int, ...]
    rate: float
    info: dict


def source_part(take: Take, labels: Sequence[str], index: int = 0, min_clip: int = 3,
                up: int | None = None) -> SourcePart:
    """The complete frames of one take (``index`` names a take without a file in errors).

    The per-file work of a build (after reading): independent of every other take, so a cluster can
    do it per file (``core.batch``) and ``assemble_prior`` gives the same prior as ``build_prior``.
    """
    name = _source_label(take, index)
    missing = [n for n in labels if n not in take.labels]
    if missing:
        raise MarkerSetError(f"{name}: marker set does not fit the prior: no {', '.join(missing)}")
    cols = take.indices(labels)
    # A view when the take's markers are already in prior order (the common case): no copy.
    points = take.positions if cols == list(range(take.n_markers)) else take.positions[:, cols]
    axis = vertical_axis(points[::8], labels) if up is None else up  # every 8th frame is plenty
    points = to_z_up(points, axis)
    n = points.shape[0]
    complete = np.isfinite(points.reshape(n, 3 * len(labels)).sum(axis=1))  # NaN if any sample is (n may be 0)
    runs = _complete_runs(complete, min_clip)
    if len(runs) == 1 and runs[0] == (0, n):
        block = points.astype(np.float32)
    elif runs:
        block = np.concatenate([points[a:b] for a, b in runs]).astype(np.float32)
    else:
        block = np.zeros((0, len(labels), 3), np.float32)
    info = _stat(take.source_path)
    info.update(frames=int(take.n_frames), kept=int(block.shape[0]), up=int(axis))
    return SourcePart(block, tuple(b - a for a, b in runs), float(take.rate), info)


def frames_prior(take: Take, labels: Sequence[str], keep: np.ndarray, up: int, levels: int = DEFAULT_LEVELS,
                 min_clip: int = 3) -> Prior:
    """A prior of the frames of ``take`` where ``keep`` (frames,) holds, every one of them observed
    over ``labels`` (runs of at least ``min_clip``): what ``build_prior`` makes of the take with its
    other frames hidden, in the same memory order, without copying those other frames."""
    cols = take.indices(labels)
    # Only finite samples count as observed, as in build_prior (``missing`` marks NaN only).
    keep = np.asarray(keep, dtype=bool) & take.finite[:, cols].all(axis=1)
    runs = _complete_runs(keep, min_clip)
    if runs:
        rows = np.concatenate([np.arange(a, b) for a, b in runs])
        block = z_up32(take, up)[rows][:, cols]  # in this order: build_prior's memory order (marker-major)
    else:
        block = np.zeros((0, len(labels), 3), np.float32)
    info = _stat(take.source_path)
    info.update(frames=int(take.n_frames), kept=int(block.shape[0]), up=int(up))
    return assemble_prior(labels, [SourcePart(block, tuple(b - a for a, b in runs), float(take.rate), info)], levels)


def z_up32(take: Take, up: int) -> np.ndarray:
    """The take's positions Z-up (``to_z_up``) in float32, read-only, once per take and axis: what a
    prior of its frames is gathered from (the same values as converting the gathered frames).

    A trial take (``TakeCache.origin``) answers with its source's: the two differ only at the
    samples the trial hides, which are not finite in the trial take, and a prior gathers only
    finite samples of it."""
    while take.cache.origin is not None:
        take = take.cache.origin.take
    return take.cache.get(Z_UP32, int(up), lambda: _read_only(to_z_up(take.positions, up).astype(np.float32)))


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _stat(path: str | None) -> dict:
    if path and os.path.isfile(path):
        st = os.stat(path)
        return {"path": os.path.abspath(path), "size": int(st.st_size), "mtime": float(st.st_mtime)}
    return {"path": os.path.abspath(path) if path else None, "size": None, "mtime": None}


def assemble_prior(labels: Sequence[str], parts: Sequence[SourcePart], levels: int = DEFAULT_LEVELS) -> Prior:
    """One prior of the parts, in their order."""
    blocks, lengths, rates, sources = [], [], [], []
    for part in parts:
        info = dict(part.info)
        info = {"path": info.pop("path"), "size": info.pop("size"), "mtime": info.pop("mtime"),
                "clips": [len(lengths), len(lengths) + len(part.runs)], **info}
        sources.append(info)
        blocks.append(part.block)
        lengths.extend(part.runs)
        rates.extend([part.rate] * len(part.runs))
    positions = np.concatenate(blocks) if blocks else np.zeros((0, len(labels), 3), np.float32)
    clips = np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]).astype(np.int64)
    return Prior(tuple(labels), positions, clips, np.asarray(rates, dtype=np.float64), sources, levels)


def build_prior(takes: Sequence[Take], labels: Sequence[str] | None = None, levels: int = DEFAULT_LEVELS,
                min_clip: int = 3, up: int | None = None) -> Prior:
    """A prior from takes: their complete frames (every label observed), matched by label.

    labels: the prior's markers (default ``default_labels``). A take lacking one raises
        ``MarkerSetError`` naming the take's file and the missing markers.
    min_clip: shortest run of complete frames kept (accelerations need 3).
    up: vertical axis of the takes (default: detected per take, see ``normalise.vertical_axis``).
    """
    takes = list(takes)
    labels = tuple(labels) if labels is not None else default_labels(takes)
    return assemble_prior(labels, [source_part(t, labels, i, min_clip, up) for i, t in enumerate(takes)], levels)


def merge_priors(priors: Sequence[Prior], labels: Sequence[str] | None = None) -> Prior:
    """One prior of several, on their common labels (or ``labels``)."""
    priors = [p for p in priors if p is not None]
    if not priors:
        raise ValueError("no prior to merge")
    if labels is None:
        labels = [n for n in priors[0].labels if all(n in p.labels for p in priors)]
        if not labels:
            raise MarkerSetError("the priors share no marker label")
    if len(priors) == 1 and tuple(labels) == priors[0].labels:
        return priors[0]
    parts = [p if p.labels == tuple(labels) else p.subset(labels) for p in priors]
    positions = np.concatenate([p.positions for p in parts])
    offsets = np.cumsum([0] + [p.n_frames for p in parts])
    clips = np.concatenate([[0]] + [p.clips[1:] + o for p, o in zip(parts, offsets)]).astype(np.int64)
    rates = np.concatenate([p.rates for p in parts])
    sources, clip_offset = [], 0
    for p in parts:
        for s in p.sources:
            s = dict(s)
            s["clips"] = [s["clips"][0] + clip_offset, s["clips"][1] + clip_offset]
            sources.append(s)
        clip_offset += p.n_clips
    return Prior(tuple(labels), positions, clips, rates, sources, max(p.levels for p in parts))


# --------------------------------------------------------------------------------------------- files

def c3d_files(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """C3D files of the given files and folders (folders searched recursively), sorted, unique."""
    found: list[Path] = []
    for path in paths:
        path = Path(path)
        if path.is_dir():
            found.extend(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() == ".c3d")
        elif path.is_file():
            found.append(path)
        else:
            raise FileNotFoundError(f"{path}: no such file or folder")
    return sorted({p.resolve() for p in found})


def _read(path: Path) -> Take:
    from .c3d_io import read_c3d  # late import: prior building from takes needs no C3D reader

    return read_c3d(str(path))


def _cache_destination(path: str | os.PathLike) -> str:
    """The cache file to write (a regular file or none yet; its folder is created): ``core.files``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return files.check_destination(path, overwrite=True, what="prior cache")


def save_prior(prior: Prior, path: str | os.PathLike) -> None:
    """Write ``prior`` to a ``.npz`` cache (atomically, ``core.files``), manifest embedded as JSON.
    An existing cache is replaced; anything but a regular file is refused (``ValueError``)."""
    out = _cache_destination(path)
    manifest = {"version": CACHE_VERSION, "saved": time.time(), "levels": prior.levels,
                "labels": list(prior.labels), "sources": prior.sources}
    arrays = dict(positions=prior.positions, clips=prior.clips, rates=prior.rates,
                  manifest=np.array(json.dumps(manifest)))
    files.atomic_write(out, lambda stream: np.savez(stream, **arrays))


# A cache is untrusted input: it is opened only when it is a regular file (a FIFO would block),
# each member's .npy header is checked against its size before any array is allocated, nothing is
# unpickled, and the arrays and the manifest are checked for the invariants ``Prior`` relies on.
MAX_LEVELS = 12  # r_max / 2^11: far below any capture rate; larger values are corruption
_MEMBERS = {"positions": "f", "clips": "iu", "rates": "f", "manifest": "U"}


class _Refused(Exception):
    """A cache that is not valid; the message says why (without the file name)."""


def _open_regular(path: str | os.PathLike):
    """The file opened for reading, refusing anything but a regular file (without blocking on a FIFO)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as error:
        raise _Refused(error.strerror or str(error)) from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise _Refused("not a regular file")
    if hasattr(os, "set_blocking"):
        os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


# Sizes a member may declare, checked before anything is decompressed or allocated: a cache holds
# float32 positions of at most 65,535 markers (a C3D limit) and is written uncompressed, so a
# compressed member larger than MAX_RATIO x its compressed bytes (and above a small floor) is a
# decompression bomb, not a cache.
MAX_MEMBER_BYTES = 16 * 2 ** 30
MAX_MARKERS = 65535
MAX_FRAMES = 2 ** 31 - 1
MAX_RATIO, RATIO_FLOOR = 100, 32 * 2 ** 20


def _check_declared(info: zipfile.ZipInfo, name: str, archive_bytes: int) -> None:
    """Refuse a member whose declared sizes no cache has, before it is read."""
    if info.compress_size > archive_bytes:
        raise _Refused(f"{name}: declares {info.compress_size} bytes in a file of {archive_bytes}")
    if info.file_size > MAX_MEMBER_BYTES:
        raise _Refused(f"{name}: declares {info.file_size} bytes (more than {MAX_MEMBER_BYTES})")
    if (info.compress_type != zipfile.ZIP_STORED and info.file_size > RATIO_FLOOR
            and info.file_size > MAX_RATIO * max(info.compress_size, 1)):
        raise _Refused(f"{name}: {info.compress_size} compressed bytes declare {info.file_size} "
                       "(a decompression bomb, not a cache)")


def _check_shape(name: str, shape: tuple) -> None:
    if name == "positions" and len(shape) == 3 and (shape[0] > MAX_FRAMES or shape[1] > MAX_MARKERS):
        raise _Refused(f"positions: shape {shape} exceeds {MAX_FRAMES} frames or {MAX_MARKERS} markers")


def _read_member(archive: zipfile.ZipFile, name: str, archive_bytes: int) -> np.ndarray:
    """One ``.npy`` member, its declared sizes (zip and .npy headers) checked before reading."""
    try:
        info = archive.getinfo(name + ".npy")
    except KeyError:
        raise _Refused(f"no {name} array") from None
    _check_declared(info, name, archive_bytes)
    with archive.open(info) as stream:
        version = npformat.read_magic(stream)
        readers = {(1, 0): npformat.read_array_header_1_0, (2, 0): npformat.read_array_header_2_0}
        if version not in readers:
            raise _Refused(f"{name}: unsupported .npy version {version}")
        shape, fortran, dtype = readers[version](stream, max_header_size=10_000)
        if dtype.hasobject or dtype.kind not in _MEMBERS[name] or fortran:
            raise _Refused(f"{name}: unexpected array type {dtype.str}")
        _check_shape(name, shape)
        count = int(np.prod(shape, dtype=object))
        header = stream.tell()
        if count * dtype.itemsize != info.file_size - header:
            raise _Refused(f"{name}: shape {shape} does not match its {info.file_size - header} bytes")
        data = stream.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise _Refused(f"{name}: truncated")
    return np.frombuffer(data, dtype=dtype).reshape(shape).copy()  # copy: writeable, owned


def _read_cache(path: str | os.PathLike, names=tuple(_MEMBERS)) -> dict[str, np.ndarray]:
    with _open_regular(path) as stream:
        try:
            size = os.fstat(stream.fileno()).st_size
            with zipfile.ZipFile(stream) as archive:
                return {name: _read_member(archive, name, size) for name in names}
        except _Refused:
            raise
        except Exception as error:  # hostile bytes raise many kinds (BadZipFile, zlib, EOF, struct, ...)
            raise _Refused(f"unreadable ({type(error).__name__}: {error})") from None


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_manifest(array: np.ndarray) -> dict:
    if array.shape != ():
        raise _Refused("manifest is not one string")
    try:
        manifest = json.loads(str(array))
    except ValueError as error:
        raise _Refused(f"manifest is not JSON ({error})") from None
    if not isinstance(manifest, dict):
        raise _Refused(f"manifest is a {type(manifest).__name__}, not an object")
    if manifest.get("version") != CACHE_VERSION:
        raise _Refused(f"cache version {manifest.get('version')!r}, expected {CACHE_VERSION}")
    labels = manifest.get("labels")
    if (not isinstance(labels, list) or not labels or not all(isinstance(n, str) and n for n in labels)
            or len(set(labels)) != len(labels)):
        raise _Refused("manifest has no list of distinct marker labels")
    levels = manifest.get("levels", DEFAULT_LEVELS)
    if not _is_int(levels) or not 1 <= levels <= MAX_LEVELS:
        raise _Refused(f"levels {levels!r} is not an integer in 1..{MAX_LEVELS}")
    sources = manifest.get("sources")
    if not isinstance(sources, list) or not all(isinstance(s, dict) for s in sources):
        raise _Refused("manifest has no list of sources")
    for s in sources:
        clips, path = s.get("clips"), s.get("path")
        if not (isinstance(clips, list) and len(clips) == 2 and all(_is_int(c) for c in clips)):
            raise _Refused("a source has no clip range")
        if path is not None and not isinstance(path, str):
            raise _Refused("a source path is not a string")
    return manifest


def _check_arrays(arrays: dict, manifest: dict) -> None:
    positions, clips, rates = arrays["positions"], arrays["clips"], arrays["rates"]
    n_labels = len(manifest["labels"])
    if positions.ndim != 3 or positions.shape[1:] != (n_labels, 3):
        raise _Refused(f"positions of shape {positions.shape} for {n_labels} labels")
    if clips.ndim != 1 or len(clips) < 1 or clips[0] != 0 or clips[-1] != positions.shape[0]:
        raise _Refused(f"clip offsets do not span the {positions.shape[0]} frames")
    if np.any(np.diff(clips.astype(np.int64)) <= 0):
        raise _Refused("clip offsets are not increasing")
    if rates.shape != (len(clips) - 1,):
        raise _Refused(f"{rates.shape[0] if rates.ndim == 1 else rates.shape} rates for {len(clips) - 1} clips")
    if not np.all(np.isfinite(rates) & (rates > 0)):
        raise _Refused("a clip rate is not a positive number")
    if not np.isfinite(positions).all():
        raise _Refused("positions hold NaN or infinity (prior frames are complete)")
    edge = 0
    for s in manifest["sources"]:
        first, stop = s["clips"]
        if not edge <= first <= stop <= len(rates):
            raise _Refused(f"source clip range {s['clips']} is outside the {len(rates)} clips or overlaps")
        edge = stop


def read_manifest(path: str | os.PathLike) -> dict:
    """The JSON manifest of a cache (without loading its arrays); ValueError naming the file if invalid."""
    try:
        return _check_manifest(_read_cache(path, ("manifest",))["manifest"])
    except _Refused as why:
        raise ValueError(f"{path}: not a prior cache ({why})") from None


def load_prior(path: str | os.PathLike) -> Prior:
    """Read a cache written by ``save_prior``; ValueError with one line naming the file if it is invalid."""
    try:
        arrays = _read_cache(path)
        manifest = _check_manifest(arrays["manifest"])
        _check_arrays(arrays, manifest)
    except _Refused as why:
        raise ValueError(f"{path}: not a prior cache ({why})") from None
    return Prior(tuple(manifest["labels"]), arrays["positions"].astype(np.float32, copy=False),
                 arrays["clips"].astype(np.int64), arrays["rates"].astype(np.float64),
                 manifest["sources"], int(manifest["levels"] if "levels" in manifest else DEFAULT_LEVELS))


def _source_block(prior: Prior, source: dict) -> Prior:
    """The frames of one cached source as a prior of its own (for incremental updates)."""
    c0, c1 = source["clips"]
    f0, f1 = int(prior.clips[c0]), int(prior.clips[c1])
    s = dict(source)
    s["clips"] = [0, c1 - c0]
    return Prior(prior.labels, prior.positions[f0:f1], prior.clips[c0:c1 + 1] - f0, prior.rates[c0:c1],
                 [s], prior.levels)


def _unchanged(source: dict) -> bool:
    path = source.get("path")
    if not path or not os.path.isfile(path):
        return False
    st = os.stat(path)
    return st.st_size == source.get("size") and st.st_mtime == source.get("mtime")


def read_parts(files: Sequence[str], labels: Sequence[str] | None) -> tuple[tuple[str, ...], list[SourcePart]]:
    """Read ``files`` one after another: the prior's labels (``default_labels`` when None) and parts."""
    takes = [_read(Path(f)) for f in files]
    labels = tuple(labels) if labels is not None else default_labels(takes)
    return labels, [source_part(t, labels, i) for i, t in enumerate(takes)]


def update_prior(paths: Iterable[str | os.PathLike], cache: str | os.PathLike,
                 labels: Sequence[str] | None = None, keep_others: bool = True,
                 levels: int = DEFAULT_LEVELS, reader: Callable = read_parts, allow_empty: bool = False) -> Prior:
    """Bring the cache up to date with the C3D files under ``paths`` and save it.

    No C3D file under ``paths`` (and no cache yet) is a ``ValueError`` before any work, and so is a
    prior without frames (no frame has every prior marker) unless ``allow_empty``: nothing is written.

    Sources already in the cache whose size and mtime are unchanged are reused without reading the
    file; new and changed files are read. Cached sources outside ``paths`` are kept while their
    files exist unchanged (``keep_others``), so ``update_prior([new_folder], cache)`` adds a folder.
    reader: ``reader(files, labels) -> (labels, parts)`` as ``read_parts`` (``core.batch`` reads on a
        cluster); the prior is the same whichever reads.
    """
    _cache_destination(cache)  # before any file is read
    cache, paths = Path(cache), list(paths)
    sources = [str(p) for p in c3d_files(paths)]
    old = load_prior(cache) if cache.exists() else None
    if not sources and old is None:
        raise ValueError(f"{cache}: not written: no C3D files under {', '.join(map(str, paths))}")
    if old is not None and labels is not None and tuple(labels) != old.labels:
        old = None  # another marker set: rebuild from the files
    labels = tuple(labels) if labels is not None else (old.labels if old is not None else None)
    reuse: dict[str, Prior] = {}
    if old is not None:
        for source in old.sources:
            path = source.get("path")
            if path and _unchanged(source) and (keep_others or path in sources):
                reuse[path] = _source_block(old, source)
    to_read = [f for f in sources if f not in reuse]
    labels, new_parts = reader(to_read, labels)
    parts = list(reuse.values())
    if new_parts:
        parts.append(assemble_prior(labels, new_parts, levels))
    prior = merge_priors(parts, labels) if parts else build_prior([], labels, levels=levels)
    prior.levels = levels
    if prior.n_frames == 0 and not allow_empty:
        raise ValueError(f"{cache}: not written: no frame of the {len(sources)} C3D file(s) has every one "
                         f"of the {len(labels)} prior markers")
    save_prior(prior, cache)
    return prior


def is_cache(path: str | os.PathLike) -> bool:
    return Path(path).suffix.lower() == ".npz"


# Priors read by ``prior_from_paths`` kept for the process (a library prior can be hundreds of MB).
REUSED_PRIORS = 2
_reused: "OrderedDict[tuple, Prior]" = OrderedDict()
_reused_lock = threading.Lock()


def prior_from_paths(paths: Iterable[str | os.PathLike], labels: Sequence[str] | None = None,
                     levels: int = DEFAULT_LEVELS) -> Prior:
    """One prior from folders of C3D files, C3D files and ``.npz`` caches (merged on common labels).

    Read once per process: asked again for the same files (same paths, sizes and modification
    times; a folder's files listed again), it returns the same ``Prior``, with the search trees
    built for earlier fills (``REUSED_PRIORS`` are kept). A cache file is still the quicker start for
    a new process: a folder is read and normalised anew by each process."""
    paths = list(paths)
    caches = [Path(p) for p in paths if is_cache(p)]
    files = c3d_files([p for p in paths if not is_cache(p)])
    key = (_stamps(caches), _stamps(files), None if labels is None else tuple(labels), levels)
    with _reused_lock:
        if key in _reused:
            _reused.move_to_end(key)
            return _reused[key]
    prior = _prior_from(caches, files, labels, levels)
    with _reused_lock:
        prior = _reused.setdefault(key, prior)
        _reused.move_to_end(key)
        while len(_reused) > REUSED_PRIORS:
            _reused.popitem(last=False)
    return prior


def _stamps(files: Sequence[Path]) -> tuple:
    """What identifies the files' contents for ``prior_from_paths``: path, size and mtime of each."""
    out = []
    for path in files:
        try:
            info = os.stat(path)
        except OSError:
            return (object(),)  # unreadable: never the same key (load_prior says why)
        out.append((str(Path(path).resolve()), info.st_size, info.st_mtime_ns))
    return tuple(out)


def _prior_from(caches: Sequence[Path], files: Sequence[Path], labels, levels: int) -> Prior:
    caches = [load_prior(p) for p in caches]
    takes = [_read(f) for f in files]
    parts = list(caches)
    if takes:
        take_labels = labels if labels is not None else (caches[0].labels if caches else None)
        parts.append(build_prior(takes, take_labels, levels=levels))
    if not parts:
        raise ValueError("no prior source given")
    return merge_priors(parts, labels)


def marker_set_mismatch(prior: Prior, labels: Sequence[str], unlabelled: Sequence[bool] | None = None) -> str | None:
    """Why ``prior`` is of another marker set than a take with ``labels`` (None when it fits).

    It fits when one set holds the other: the take has every prior marker (extra points such as a
    relabelled ``RBAC-1`` or unlabelled ``*0`` do not matter), or the prior has every labelled
    marker of the take. A partial overlap (``squat.c3d``'s 26 of the 41 CMU names) is another set.
    """
    flags = list(unlabelled) if unlabelled is not None else [False] * len(labels)
    markers = {n for n, u in zip(labels, flags) if not u}
    in_take = [n for n in prior.labels if n in markers]
    if len(in_take) == len(prior.labels) or markers <= set(prior.labels):
        return None
    return (f"the prior is of another marker set (the take has {len(in_take)} of its {len(prior.labels)} "
            f"markers and {len(markers - set(prior.labels))} that it lacks)")


def describe(prior: Prior) -> str:
    """A short human-readable summary (``python -m core prior info``)."""
    seconds = float(np.sum(np.diff(prior.clips) / prior.rates)) if prior.n_clips else 0.0
    lines = [
        f"frames: {prior.n_frames} in {prior.n_clips} clips ({seconds:.1f} s), {len(prior.labels)} markers",
        f"rates: r_max {prior.rate:g} Hz; levels {', '.join(f'{r:g}' for r in prior.level_rates)} Hz",
        f"memory: {prior.nbytes / 2 ** 20:.1f} MiB (float32 positions)",
        f"sources: {len(prior.sources)}",
    ]
    for s in prior.sources:
        lines.append(f"  {s.get('path')}: {s.get('kept')} of {s.get('frames')} frames complete")
    return "\n".join(lines)
