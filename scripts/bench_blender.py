"""Blender-side speed figures (docs/speed.md#in-blender), printed as medians; not a timed test.

    .venv/bin/python scripts/bench_blender.py [--repeats 5] [--source ../shared/data/c3d41/85_12.c3d]

1. import: ``bpy.ops.mocap_gapfill.import_c3d`` of a 10-minute take (72,000 frames, 41 markers,
   120 Hz) tiled from a real one and written to a temporary C3D file. Two figures: the operator's own
   work (read + build, inside ``execute``) and the whole ``bpy.ops`` call, which adds Blender's
   view-layer update (the depsgraph's first evaluation of 8.9 million keys).
2. write back: the GENERATED keys of a fill written into the keys of that take
   (``operators.fill.write_result``), for the gaps of one body part (left arm, 6 markers) and for gaps
   on all 41 markers: 1,000 gaps of 0.5 s either way, placed with a fixed seed, filled by ``linear``;
   beside it the floor of that work in the same run (one foreach_get + foreach_set of the co of every
   key of the touched curves).
3. gap list: ``scene.gap_list.refresh`` (kept key masks -> ``core.gaps`` -> UIList rows) of that
   take with 1,000 gaps (all 41 markers) after the write-back, the same reading every curve again
   (what Refresh Gaps does), and of a 1-minute take (7,200 frames) with 1,000 gaps.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from batch_fill import ensure_addon, remove_take  # noqa: E402

FRAMES = 72_000


def tiled_file(source: Path, folder: str, frames: int = FRAMES) -> str:
    from mocap_gapfill.core import read_c3d, write_c3d

    take = read_c3d(str(source))
    reps = -(-frames // take.n_frames)
    big = take.with_positions(np.tile(take.positions, (reps, 1, 1))[:frames])
    path = os.path.join(folder, f"tiled_{frames}.c3d")
    write_c3d(big, path, overwrite=True)
    return path


def clear() -> None:
    for root in [o for o in bpy.context.scene.objects if o.get("mocap_gapfill_take") is not None]:
        remove_take(root)


def punch(take, markers: list[int], n_gaps: int, length: int, seed: int = 0):
    """The take with ``n_gaps`` non-overlapping gaps per marker list (each ``length`` samples)."""
    rng = np.random.default_rng(seed)
    positions = take.positions.copy()
    slots = (take.n_frames - 2 * length) // (2 * length)
    per_marker = -(-n_gaps // len(markers))
    placed = 0
    for m in markers:
        for slot in rng.choice(slots, size=min(per_marker, n_gaps - placed), replace=False):
            start = length + 2 * length * int(slot)
            positions[start:start + length, m] = np.nan
            placed += 1
    return take.with_positions(positions)


class Clock:
    """Wall and CPU (this process) time; on a shared machine CPU time is the steadier figure."""

    def __init__(self):
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def __enter__(self):
        self._wall, self._cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall.append(time.perf_counter() - self._wall)
        self.cpu.append(time.process_time() - self._cpu)

    def __str__(self):
        return f"{statistics.median(self.wall):.3f} s wall, {statistics.median(self.cpu):.3f} s CPU"


def key_access_floor(root, markers: list[int], repeats: int) -> Clock:
    """Blender's cost of reading and writing every key position of the curves a write-back touches
    once (a rewrite cannot do less: inserting keys shifts every later key of the curve)."""
    from mocap_gapfill.scene import take_data

    objects = take_data.markers(root)
    curves = [take_data.find_fcurve(objects[m], "location", axis) for m in markers for axis in range(3)]
    buffers = [np.empty(2 * len(c.keyframe_points), dtype=np.float32) for c in curves]
    clock = Clock()
    for _ in range(repeats):
        with clock:
            for curve, buffer in zip(curves, buffers):
                curve.keyframe_points.foreach_get("co", buffer)
                curve.keyframe_points.foreach_set("co", buffer)
    return clock


def timed(repeats: int, work) -> Clock:
    clock = Clock()
    for _ in range(repeats):
        with clock:
            work()
    return clock


def bench_import(path: str, repeats: int) -> None:
    """The operator's own work (wrapping ``execute``) and the whole ``bpy.ops`` call."""
    from mocap_gapfill.core import read_c3d
    from mocap_gapfill.operators import import_c3d
    from mocap_gapfill.scene import take_data

    inner, outer = Clock(), Clock()
    operator = import_c3d.MOCAP_GAPFILL_OT_import_c3d
    execute = operator.execute

    def timed_execute(self, context):
        with inner:
            return execute(self, context)

    operator.execute = timed_execute
    try:
        for _ in range(repeats):
            clear()
            with outer:
                bpy.ops.mocap_gapfill.import_c3d(filepath=path)
    finally:
        operator.execute = execute
    root = bpy.context.scene.mocap_gapfill.take
    n_keys = sum(len(c.keyframe_points) for o in take_data.markers(root)
                 for c in [take_data.find_fcurve(o, "location", a) for a in range(3)])
    print(f"import {FRAMES} frames x 41 markers ({n_keys:,} location keys): operator work (execute) {inner}; "
          f"whole bpy.ops call {outer}")
    print(f"  of which reading the C3D file (core.read_c3d): {timed(repeats, lambda: read_c3d(path))}")


def bench_write_back(take, repeats: int):
    """Write-back of 1,000 linear-filled gaps on the left arm and on all 41 markers; returns the last
    take's root (all 41 markers filled)."""
    from mocap_gapfill.core import fill, find_gaps
    from mocap_gapfill.operators import fill as fill_ops
    from mocap_gapfill.scene import take_data

    left_arm = take.indices(["LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN"])
    for name, markers in (("left arm, 6 markers", left_arm), ("all 41 markers", list(range(take.n_markers)))):
        gappy = punch(take, markers, 1000, 60)
        gaps = find_gaps(gappy.missing)
        result = fill(gappy, gaps, method="linear")
        clock = Clock()
        for _ in range(repeats):
            clear()
            root = take_data.build(bpy.context, gappy, "bench")
            with clock:
                fill_ops.write_result(root, gappy, gaps, result)
        print(f"write back a fill of {len(gaps)} gaps ({int(result.filled.sum()):,} samples, {name}): {clock}")
        print(f"  floor, same take: one foreach_get + foreach_set of every key's co on the "
              f"{3 * len(markers)} touched curves: {key_access_floor(root, markers, repeats)}")
    return root


def bench_gap_list(take, root, repeats: int) -> None:
    from mocap_gapfill.scene import gap_list, take_data

    scene = bpy.context.scene
    clock = timed(repeats, lambda: gap_list.refresh(scene, root))
    print(f"gap list of {len(scene.mocap_gapfill.gaps)} gaps ({FRAMES} frames x 41 markers): {clock}")
    clock = timed(repeats, lambda: (take_data.key_masks(root, fresh=True), gap_list.refresh(scene, root)))
    print(f"  the same with every curve read again (Refresh Gaps after editing keys by hand): {clock}")
    short = punch(take.with_positions(take.positions[:7200]), list(range(take.n_markers)), 1000, 3)
    clear()
    root = take_data.build(bpy.context, short, "bench")
    clock = timed(repeats, lambda: gap_list.refresh(scene, root))
    print(f"gap list of {len(scene.mocap_gapfill.gaps)} gaps (7200 frames x 41 markers): {clock}")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "c3d41" / "85_12.c3d")
    args = parser.parse_args(argv)
    if not args.source.is_file():
        print(f"error: {args.source}: not found (place the shared data folder beside the checkout)", file=sys.stderr)
        return 2
    ensure_addon()
    from mocap_gapfill.core import read_c3d

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bpy {bpy.app.version_string}; source {args.source.name}; medians of {args.repeats} runs; "
          f"{os.cpu_count()} CPUs, load average {load:.1f} at start")
    path = tiled_file(args.source, tempfile.mkdtemp(prefix="mocap_gapfill_bench_"))
    bench_import(path, args.repeats)
    take = read_c3d(path)
    root = bench_write_back(take, args.repeats)
    bench_gap_list(take, root, args.repeats)
    clear()
    if hasattr(os, "getloadavg"):
        print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
