"""The "filled" marking between the keys and a C3D file: GENERATED keys <-> ``Take.filled`` ranges.

Export: every run of GENERATED keys of a marker becomes a ``FilledRange`` with the method and
confidence of the fill record of the gap it lies in (``core.c3d_io.write_c3d`` then writes those
samples with residual 0 and camera mask 0 and the ranges into its parameter group). Import: the
samples ``read_c3d`` reports as generated get GENERATED keys, and the fill records are rebuilt, so
the gap list shows them as filled with their method and confidence.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.arrays import runs
from ..core.gaps import find_gaps
from ..core.take import Take
from . import key_cache, keys, take_data
from .anim_compat import FILL_KEY, find_fcurve


def filled_ranges(root, take: Take, generated: np.ndarray) -> tuple:
    """``FilledRange``s of the GENERATED samples, method / confidence from the fill records."""
    from ..core.take import FilledRange

    records = take_data.fill_records(root)
    by_marker: dict[int, list] = {}
    for key, record in records.items():
        marker, start, stop = (int(part) for part in key.split("|"))
        by_marker.setdefault(marker, []).append((start, stop, record))
    out = []
    for run in find_gaps(generated):  # runs of True in the generated mask
        record = next((r for s, e, r in by_marker.get(run.marker, ()) if s <= run.start and run.stop <= e), {})
        confidence = record.get("confidence")
        out.append(FilledRange(take.labels[run.marker], run.start, run.stop, str(record.get("method", "")),
                               math.nan if confidence is None else float(confidence)))
    return tuple(out)


def mark_generated(root, generated: np.ndarray) -> int:
    """Give the keys on ``generated`` samples (frames, markers) the GENERATED type; returns how many
    samples were marked (x channel)."""
    start = np.float32(take_data.frame_start(root))
    marked = 0
    for m, obj in enumerate(take_data.markers(root)):
        rows = generated[:, m]
        if not rows.any():
            continue
        for axis in range(3):
            curve = find_fcurve(obj, "location", axis)
            co, kind, interpolation = keys.read(curve)
            index = (co[:, 0] - start).astype(np.int64)
            hit = rows[np.clip(index, 0, len(rows) - 1)] & (index >= 0) & (index < len(rows))
            kind[hit] = FILL_KEY
            keys.write(curve, co, kind, interpolation)
            if axis == 0:
                marked += int(hit.sum())
    key_cache.forget(root.session_uid)  # its rows were stored as all observed by take_data.build
    take_data.tag_update(root)
    return marked


def records_from_ranges(take: Take, generated: np.ndarray) -> dict:
    """Fill records ("marker|start|stop" of each observed gap holding generated samples) from the
    file's ranges: the first range's method, the mean confidence of the ranges that say one."""
    column = {label: m for m, label in enumerate(take.labels)}
    ranges: dict[int, list] = {}
    for r in take.filled:
        if r.marker in column:
            ranges.setdefault(column[r.marker], []).append(r)
    records = {}
    for gap in find_gaps(take.missing | generated):
        if not generated[gap.start:gap.stop, gap.marker].any():
            continue
        inside = [r for r in ranges.get(gap.marker, ()) if r.start < gap.stop and r.stop > gap.start]
        known = [r.confidence for r in inside if not math.isnan(r.confidence)]
        # from_file: a fill of this session keeps these samples (they came with the take) and Remove
        # Fill leaves them; runs: exactly which samples (a later fill of the gap's missing rest gets
        # its own record, and its keys lie within this gap)
        record = {"method": inside[0].method if inside and inside[0].method else "file", "from_file": True,
                  "runs": _runs(generated[gap.start:gap.stop, gap.marker], gap.start)}
        if known:  # another tool's fill (residual 0) says nothing about confidence
            record["confidence"] = float(np.mean(known))
        records[take_data.gap_key(gap.marker, gap.start, gap.stop)] = record
    return records


def _runs(mask: np.ndarray, offset: int) -> list[int]:
    """[start, stop, start, stop, ...] (sample indices + ``offset``) of the runs of True in ``mask``."""
    starts, stops = runs(mask)
    return [int(e) + offset for e in np.column_stack((starts, stops)).ravel()]