"""The shoot as the library: each take's prior is every other take of the same session with its marker set.

A studio fills the takes of one session together: same actors, same marker set. ``build_shoot``
reads the takes once and makes one prior per marker set (the takes' labelled markers); for a take,
``ShootPrior.for_file`` is that prior without the take's own frames (leave-self-out), cut from it
without reading anything again. A take alone in its marker set has no shoot prior (None).

With ``cache`` (a folder), each marker set's prior is kept there as a prior cache
(``core.prior.update_prior``: sources whose size and mtime are unchanged are not normalised again).
"""
from __future__ import annotations

import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from .prior import Prior, _source_block, assemble_prior, default_labels, merge_priors, source_part, update_prior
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
