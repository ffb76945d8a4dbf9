"""The shoot as the library: each take's prior is every other take of the same session with its marker set.

A studio fills the takes of one session together: same actors, same marker set. ``build_shoot``
reads the takes once and makes one prior per marker set (the takes' labelled markers); for a take,
``ShootPrior.for_file`` is that prior without the take's own frames (leave-self-out), cut from it
without reading anything again. A take alone in its marker set has no shoot prior (None).

With ``cache`` (a folder), each marker set's prior is kept there as a prior cache
(``core.prior.update_prior``: sources whose size and mtime are unchanged are not normalised again).
"""
from __future__ import annotations

import json
import os
import threading
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from . import files as files_module
from .errors import C3DError, first_line
from .prior import (Prior, _source_block, _stat, _unchanged, assemble_prior, default_labels, load_prior, merge_priors,
                    read_manifest, source_part, update_prior)
from .take import Take


def marker_set(take: Take) -> tuple[str, ...]:
    """The take's labelled markers, sorted: takes with the same set share a shoot prior."""
    return tuple(sorted(label for label, unlabelled in zip(take.labels, take.unlabelled) if not unlabelled))


def _path(path: str | os.PathLike | None) -> str | None:
    """Sources are matched by real path (a folder reached through a link is the same folder)."""
    return os.path.realpath(path) if path else None


def leave_out(prior: Prior, path: str | os.PathLike) -> Prior | None:
    """``prior`` without the frames of the source read from ``path`` (None when nothing else is left)."""
    path = _path(path)
    kept = [s for s in prior.sources if _path(s.get("path")) != path]
    if not kept:
        return None
    if len(kept) == len(prior.sources):
        return prior
    return merge_priors([_source_block(prior, s) for s in kept], prior.labels)


@dataclass(frozen=True, eq=False)
class ShootPrior:
    """One prior per marker set of a shoot's takes (``build_shoot``)."""

    priors: tuple[Prior, ...]

    def for_file(self, path: str | os.PathLike) -> Prior | None:
        """The prior of the other takes with the marker set of the take read from ``path``; None when
        the take is not in the shoot or alone in its marker set."""
        path = _path(path)
        for prior in self.priors:
            if any(_path(s.get("path")) == path for s in prior.sources):
                return leave_out(prior, path)
        return None


def build_shoot(takes: Sequence[Take], cache: str | os.PathLike | None = None) -> ShootPrior:
    """The shoot prior of ``takes`` (each read from its file, ``source_path``), grouped by
    ``marker_set``; with ``cache``, each group's prior is also kept as a cache file there."""
    groups: dict[tuple[str, ...], list[Take]] = {}
    for take in takes:
        groups.setdefault(marker_set(take), []).append(take)
    priors = []
    for key, members in groups.items():
        if len(members) < 2:
            continue
        labels = default_labels(members)
        if cache is None:
            parts = [source_part(t, labels, i) for i, t in enumerate(members)]
            priors.append(assemble_prior(labels, parts))
            continue
        Path(cache).mkdir(parents=True, exist_ok=True)
        name = Path(cache) / f"shoot-{zlib.crc32(' '.join(key).encode()):08x}.npz"
        priors.append(update_prior([t.source_path for t in members], name, labels, keep_others=False,
                                   reader=_reader(members), allow_empty=True))
    return ShootPrior(tuple(priors))


def _reader(takes: Sequence[Take]) -> Callable:
    """A ``reader`` for ``update_prior`` that takes the already-read takes instead of reading files."""
    by_path = {_path(t.source_path): t for t in takes}

    def read(files, labels):
        chosen = [by_path[_path(f)] for f in files]
        labels = tuple(labels) if labels is not None else default_labels(chosen)
        return labels, [source_part(t, labels, i) for i, t in enumerate(chosen)]

    return read


def read_shoot(files: Sequence[str | os.PathLike], read: Callable | None = None) -> list[Take]:
    """The takes of ``files`` that can be read (a file that cannot is left to its own fill to report)."""
    from .c3d_io import read_c3d
    from .errors import C3DError

    read = read_c3d if read is None else read
    takes = []
    for path in files:
        try:
            takes.append(read(str(path)))
        except (C3DError, OSError, ValueError):
            continue
    return takes


def fill_with_shoot(job, method: str, prior: ShootPrior | None = None, settings=None) -> dict:
    """``core.batch.fill_task`` with the shoot prior of the job's file (leave-self-out)."""
    from .batch import fill_task

    return fill_task(job, method, prior.for_file(job.source) if prior is not None else None, settings)


# ------------------------------------------------------------------------ the other takes of a folder

FOLDER_PRIORS_KEPT = 2  # left-out priors kept for the process, with the search trees earlier fills built
_folder_priors: "OrderedDict[tuple, Prior]" = OrderedDict()  # owner: ``folder_prior``
_folder_lock = threading.Lock()


@dataclass(frozen=True)
class FolderPrior:
    """``folder_prior``'s answer: the prior of the other takes of the folder (None when none is
    usable, ``reason`` says why; ``stopped`` when the caller asked to stop), how many takes it
    holds, and whether the cache was reused as it was."""

    prior: Prior | None
    folder: str
    takes: int
    cached: bool
    reason: str = ""
    stopped: bool = False


def folder_files(path: str | os.PathLike) -> list[str]:
    """The C3D files directly in the folder of ``path`` (not its subfolders: another session), sorted."""
    folder = os.path.dirname(os.path.abspath(path))
    with os.scandir(folder) as entries:
        found = [e.path for e in entries if e.name.lower().endswith(".c3d") and e.is_file()]
    return sorted(found)


def other_takes(path: str | os.PathLike) -> list[str]:
    """``folder_files`` without the file read from ``path`` itself."""
    own = _path(path)
    return [f for f in folder_files(path) if _path(f) != own]


def _cache_stem(folder: str, key: tuple[str, ...], cache: str | os.PathLike) -> Path:
    crc = zlib.crc32
    return Path(cache) / f"folder-{crc(os.path.abspath(folder).encode()):08x}-{crc(' '.join(key).encode()):08x}"


def _same(record: dict | None) -> bool:
    """Whether the file of a cached record (path, size, mtime) is still as it was."""
    return record is not None and _unchanged(record)


def _read_index(path: Path) -> dict[str, dict]:
    """The files a folder prior left out (another marker set, unreadable), by real path; {} if none."""
    try:
        records = json.loads(path.read_text(encoding="utf-8"))["skipped"]
        return {r["path"]: r for r in records if isinstance(r, dict) and isinstance(r.get("path"), str)}
    except (OSError, ValueError, KeyError, TypeError):
        return {}  # no index or a broken one: the files it named are read again


def _read_new(files: Sequence[str], key: tuple[str, ...], read: Callable,
              progress: Callable[[int, int], bool]) -> tuple[list[Take], dict[str, dict]] | None:
    """Of ``files`` (real paths), the takes with the marker set ``key``, and why each other file is
    left out; None when ``progress`` asked to stop."""
    members, skipped = [], {}
    for path in files:
        if progress(0, 0) is False:  # (0, 0): no steps counted, only asked whether to go on
            return None
        try:
            take = read(path)
        except (C3DError, OSError, ValueError) as error:
            skipped[path] = {**_stat(path), "path": path, "why": f"unreadable ({first_line(error)})"}
            continue
        if marker_set(take) == key:
            take.source_path = path
            members.append(take)
        else:
            skipped[path] = {**_stat(path), "path": path, "why": "another marker set"}
    return members, skipped


def folder_prior(take: Take, cache: str | os.PathLike, read: Callable | None = None,
                 progress: Callable[[int, int], bool] | None = None) -> FolderPrior:
    """The prior of the other takes in the folder of ``take``'s file with its marker set, the take
    itself left out, kept as a cache in the folder ``cache`` (never in the take's folder).

    The cache holds every take of the folder with that marker set (so it serves each of them) and
    an index of the files left out; while no file of the folder is new, changed (size, mtime) or
    gone, nothing is read again. ``read`` reads a C3D file (``core.c3d_io.read_c3d``); ``progress``
    is asked before each file is read and returning False stops (no prior, nothing written)."""
    if not take.source_path:
        return FolderPrior(None, "", 0, False, "the take has no source file, so no folder")
    folder = os.path.dirname(os.path.abspath(take.source_path))
    if not other_takes(take.source_path):
        return FolderPrior(None, folder, 0, False, f"no other C3D take in {folder}")
    key = marker_set(take)
    stem = _cache_stem(folder, key, cache)
    npz, index = stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")
    files = sorted({_path(f) for f in folder_files(take.source_path)})
    try:
        manifest = read_manifest(npz) if npz.is_file() else None
    except ValueError:
        manifest = None  # a broken cache of ours is rebuilt
        npz.unlink()
    cached = {s["path"]: s for s in manifest["sources"]} if manifest else {}
    skipped = _read_index(index)
    unchanged = {f for f in files if _same(cached.get(f)) or _same(skipped.get(f))}
    reused = len(unchanged) == len(files) and set(cached) | set(skipped) <= set(files)
    if reused and manifest is not None:
        return _left_out(lambda: load_prior(npz), npz, take, folder, True, skipped)
    answer = _read_new([f for f in files if f not in unchanged], key, read or _read_c3d,
                       progress or (lambda done, total: True))
    if answer is None:
        return FolderPrior(None, folder, 0, False, f"stopped while reading the takes in {folder}", stopped=True)
    members, new_skipped = answer
    skipped = {f: r for f, r in skipped.items() if f in unchanged} | new_skipped
    keep = [f for f in files if f in unchanged and f in cached] + [t.source_path for t in members]
    labels = tuple(manifest["labels"]) if manifest and any(f in cached for f in keep) else (
        default_labels(members) if members else None)
    prior = None
    if keep:
        prior = update_prior(keep, npz, labels, keep_others=False, reader=_reader(members), allow_empty=True)
    elif npz.exists():
        npz.unlink()  # no take of the set is left: an older cache must not be found again
    files_module.atomic_write(str(index), [json.dumps({"folder": folder, "skipped": list(skipped.values())},
                                                      indent=1).encode()])
    return _left_out(lambda: prior, npz, take, folder, False, skipped)


def _left_out(load: Callable[[], Prior | None], npz: Path, take: Take, folder: str, reused: bool,
              skipped: dict[str, dict]) -> FolderPrior:
    """The folder's prior (``load()``, called only when the process has not kept the answer) without
    ``take``'s own frames, or why there is none."""
    own = _path(take.source_path)
    kept, labels = None, ()
    if npz.is_file():
        info = os.stat(npz)
        stamp = (str(npz), info.st_mtime_ns, info.st_size, own)
        with _folder_lock:
            kept = _folder_priors.get(stamp)
            if kept is not None:
                _folder_priors.move_to_end(stamp)
        if kept is None:
            prior = load()
            labels = prior.labels if prior is not None else ()
            kept = leave_out(prior, own) if prior is not None else None
            if kept is not None and kept.n_frames > 0:
                with _folder_lock:
                    kept = _folder_priors.setdefault(stamp, kept)
                    while len(_folder_priors) > FOLDER_PRIORS_KEPT:
                        _folder_priors.popitem(last=False)
    if kept is not None and kept.n_frames > 0:
        return FolderPrior(kept, folder, len(kept.sources), reused)
    if kept is not None:
        return FolderPrior(None, folder, 0, reused, f"no frame of the other takes in {folder} has every "
                                                    f"one of the {len(labels)} prior markers")
    left = sorted(skipped.values(), key=lambda r: r["path"])
    listed = "".join(f"; {os.path.basename(r['path'])}: {r['why']}" for r in left[:3])
    more = f" and {len(left) - 3} more" if len(left) > 3 else ""
    return FolderPrior(None, folder, 0, reused, f"no other take in {folder} has this take's marker set "
                                                f"({len(marker_set(take))} markers{listed}{more})")


def _read_c3d(path: str) -> Take:
    from .c3d_io import read_c3d

    return read_c3d(path)
