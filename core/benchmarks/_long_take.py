"""``bench fill --long``: auto end to end on a 10-minute 120 Hz 41-marker take with real occlusions.

The take: the complete c3d41 takes (restricted to the CMU41 markers) one after another, repeated
until ``--minutes`` are reached, each shifted on the ground plane so that it starts where the one
before ended. The gaps: the missing-sample masks of ``real_gaps/squat.c3d`` and
``nick_freeform_001.c3d`` (26 labels shared with the CMU41 set, 120 Hz), laid by label one after
another over the whole take. Timed: ``fill(take, method="auto", settings=FillSettings(time_limit=None))`` (auto on every
event, no switch to cheap methods) with no library (the data-driven
candidate learns from the take itself); peak memory is the process's peak resident set
(``resource.getrusage``), printed before and after the fill.
"""
from __future__ import annotations

import os
import resource
import sys
import time

import numpy as np

from .realmask import mask_by_label


def add_long_arguments(parser) -> None:
    parser.add_argument("--long", action="store_true",
                        help="instead: auto end to end on a 10-minute take with >= 1000 real-mask gaps")
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the --long take (default 10)")
    parser.add_argument("--real-gaps", default="../shared/data/real_gaps",
                        help="folder with squat.c3d and nick_freeform_001.c3d (masks of --long)")
    parser.add_argument("--fill-workers", type=int, default=None,
                        help="--long: gap events filled in parallel (default: fill's own default)")


def tile_takes(takes, frames: int):
    """``frames`` frames of ``takes`` one after another (repeated), each shifted horizontally to start
    where the previous one ended."""
    from ..normalise import vertical_axis

    up = vertical_axis(takes[0].positions, takes[0].labels)
    horizontal = [a for a in range(3) if a != up]
    parts, total, end = [], 0, None
    while total < frames:
        for take in takes:
            positions = take.positions.copy()
            if end is not None:
                start = np.nanmean(positions[0], axis=0)
                shift = np.zeros(3)
                shift[horizontal] = (end - start)[horizontal]
                positions += shift
            end = np.nanmean(positions[-1], axis=0)
            parts.append(positions)
            total += len(positions)
            if total >= frames:
                break
    return takes[0].with_positions(np.concatenate(parts)[:frames])


def lay_masks(take, masks: list[dict[str, np.ndarray]]):
    """``take`` with the masks laid one after another (by label) until its end."""
    positions = take.positions.copy()
    columns = {label: j for j, label in enumerate(take.labels)}
    at, k = 0, 0
    while at < take.n_frames:
        mask = masks[k % len(masks)]
        length = min(len(next(iter(mask.values()))), take.n_frames - at)
        for label, missing in mask.items():
            if label in columns:
                rows = np.flatnonzero(missing[:length]) + at
                positions[rows, columns[label]] = np.nan
        at += length
        k += 1
    return take.with_positions(positions)


def run_long(args) -> int:
    from ..c3d_io import read_c3d
    from ..evaluation import restrict
    from ..fill import EVENT_OVERLAP, FillSettings, fill
    from ..gaps import find_gaps, group_events
    from ..markerset import CMU41

    files = sorted(f for f in os.listdir(args.data) if f.lower().endswith(".c3d"))
    takes = [restrict(read_c3d(os.path.join(args.data, f)), CMU41) for f in files]
    rate = takes[0].rate
    if any(t.rate != rate for t in takes):
        raise ValueError(f"{args.data}: takes of different rates")
    masks = []
    for name in ("squat.c3d", "nick_freeform_001.c3d"):
        mask, mask_rate = mask_by_label(os.path.join(args.real_gaps, name))
        if mask_rate != rate:
            raise ValueError(f"{name}: mask at {mask_rate:g} Hz for {rate:g} Hz takes")
        masks.append(mask)
    complete = tile_takes(takes, int(round(args.minutes * 60 * rate)))
    gapped = lay_masks(complete, masks)
    gaps = find_gaps(gapped.missing)
    events = group_events(gaps, min_overlap=EVENT_OVERLAP)  # as fill groups them
    mgs = gapped.missing.sum() / rate
    print(f"take: {gapped.n_frames} frames x {gapped.n_markers} markers at {rate:g} Hz "
          f"({gapped.duration / 60:.1f} min) tiled from {len(files)} c3d41 takes; {len(gaps)} gaps in "
          f"{len(events)} events ({mgs:.0f} marker-gap-seconds) from the squat / nick_freeform masks")
    print(f"load before: {os.getloadavg()[0]:.2f} (1-min average), {os.cpu_count()} cores")
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    settings = FillSettings(time_limit=None, workers=args.fill_workers)  # auto throughout
    last = [time.perf_counter()]

    def progress(done: int, total: int) -> bool:
        if time.perf_counter() - last[0] > 10 or done == total:
            last[0] = time.perf_counter()
            print(f"  {done}/{total} events, {last[0] - began:.0f} s", file=sys.stderr, flush=True)
        return True

    began = time.perf_counter()
    result = fill(gapped, method="auto", settings=settings, progress=progress)
    seconds = time.perf_counter() - began
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    hidden = gapped.missing
    error = np.linalg.norm(result.positions - complete.positions, axis=2)[hidden & result.filled]  # NaN where the source takes miss samples
    print(f"auto end to end: {seconds:.1f} s (target <= 60 s) = {1000 * seconds / mgs:.0f} ms per "
          f"marker-gap-second; {result.n_filled_gaps}/{len(gaps)} gaps filled, mean error {np.nanmean(error):.1f} mm")
    print(f"peak memory (max RSS): {rss_after:.0f} MiB (target <= 2048 MiB); {rss_before:.0f} MiB before the fill")
    print(f"load after: {os.getloadavg()[0]:.2f} (1-min average)")
    return 0
