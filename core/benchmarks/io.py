"""C3D read/write speed on a 10-minute take (72,000 frames, 41 markers, 120 Hz, tiled from a real one).

Prints medians of several runs for read_c3d and write_c3d (targets: read <= 1 s, write <= 1 s),
and, for comparison, bare ezc3d 1.7.2 reading the same file (unless --no-ezc3d).
"""
from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def add_arguments(parser) -> None:
    parser.add_argument("--source", default=str(ROOT.parent / "shared" / "data" / "c3d41" / "135_02.c3d"),
                        help="a real 41-marker take to tile")
    parser.add_argument("--frames", type=int, default=72_000)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--no-ezc3d", action="store_true", help="skip the ezc3d comparison")


def _median_time(fn, runs: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def run(args) -> int:
    from ..c3d_io import read_c3d, write_c3d

    if not os.path.isfile(args.source):
        print(f"source take not found: {args.source} (pass --source)", file=sys.stderr)
        return 1
    take = read_c3d(args.source)
    reps = -(-args.frames // take.n_frames)
    long_take = take.with_positions(np.tile(take.positions, (reps, 1, 1))[:args.frames])
    print(f"take: {long_take.n_frames} frames x {long_take.n_markers} markers at {long_take.rate:g} Hz "
          f"({long_take.duration / 60:.1f} min), tiled from {os.path.basename(args.source)}; "
          f"{long_take.missing.mean() * 100:.2f} % missing")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "long.c3d")
        write_c3d(long_take, path)  # warm-up (page cache, imports)
        size = os.path.getsize(path)
        read_c3d(path)
        write_median, write_times = _median_time(lambda: write_c3d(long_take, path, overwrite=True), args.runs)
        read_median, read_times = _median_time(lambda: read_c3d(path), args.runs)
        back = read_c3d(path)
        assert back.n_frames == long_take.n_frames
        load = f"machine load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else "machine"
        print(f"file: {size / 1e6:.1f} MB; {load} on {os.cpu_count()} cores (timings are wall clock)")
        print(f"read_c3d   median {read_median:.3f} s of {args.runs} runs  (target <= 1 s)  "
              f"[{', '.join(f'{t:.3f}' for t in read_times)}]")
        print(f"write_c3d  median {write_median:.3f} s of {args.runs} runs  (target <= 1 s)  "
              f"[{', '.join(f'{t:.3f}' for t in write_times)}]")
        if not args.no_ezc3d:
            try:
                import ezc3d
            except ImportError:
                return 0
            ez_median, _ = _median_time(lambda: ezc3d.c3d(path), min(args.runs, 3))
            c = ezc3d.c3d(path)
            frames = c["data"]["points"].shape[2]
            print(f"ezc3d read  median {ez_median:.3f} s of {min(args.runs, 3)} runs (for comparison; "
                  f"{frames} frames)")
            out = os.path.join(tmp, "ezc3d.c3d")
            ez_write, _ = _median_time(lambda: c.write(out), min(args.runs, 3))
            print(f"ezc3d write median {ez_write:.3f} s of {min(args.runs, 3)} runs (for comparison)")
    return 0
