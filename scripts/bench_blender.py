"""Blender-side speed figures (DESIGN / issue 5 benchmark), printed as medians; not a timed test.

    .venv/bin/python scripts/bench_blender.py [--repeats 5] [--source ../shared/data/c3d41/85_12.c3d]

1. import: ``bpy.ops.mocap_gapfill.import_c3d`` of a 10-minute take (72,000 frames, 41 markers,
   120 Hz) tiled from a real one and written to a temporary C3D file. Two figures: the operator's own
   work (read + build, inside ``execute``) and the whole ``bpy.ops`` call, which adds Blender's
   view-layer update (the depsgraph's first evaluation of 8.9 million keys).
2. write back: the GENERATED keys of a fill written into the keys of that take
   (``operators.fill.write_result``), for the gaps of one body part (left arm, 6 markers) and for gaps
   on all 41 markers: 1,000 gaps of 0.5 s either way, placed with a fixed seed, filled by ``linear``.
3. gap list: ``scene.gap_list.refresh`` (keys -> masks -> ``core.gaps`` -> UIList rows) of that
   take with 1,000 gaps (all 41 markers), and of a 1-minute take (7,200 frames) with 1,000 gaps.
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


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "c3d41" / "85_12.c3d")
    args = parser.parse_args(argv)
    if not args.source.is_file():
        print(f"error: {args.source}: not found (place the shared data folder beside the checkout)", file=sys.stderr)
        return 2
    ensure_addon()
    from mocap_gapfill.core import fill, find_gaps, read_c3d
    from mocap_gapfill.operators import fill as fill_ops, import_c3d
    from mocap_gapfill.scene import gap_list, take_data

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bpy {bpy.app.version_string}; source {args.source.name}; medians of {args.repeats} runs; "
          f"{os.cpu_count()} CPUs, load average {load:.1f} at start")
    folder = tempfile.mkdtemp(prefix="mocap_gapfill_bench_")
    path = tiled_file(args.source, folder)

    # 1. import: time execute() alone (wrapping it) and the whole bpy.ops call.
    inner, outer = Clock(), Clock()
    execute = import_c3d.MOCAP_GAPFILL_OT_import_c3d.execute

    def timed_execute(self, context):
        with inner:
            return execute(self, context)

    import_c3d.MOCAP_GAPFILL_OT_import_c3d.execute = timed_execute
    try:
        for _ in range(args.repeats):
            clear()
            with outer:
                bpy.ops.mocap_gapfill.import_c3d(filepath=path)
    finally:
        import_c3d.MOCAP_GAPFILL_OT_import_c3d.execute = execute
    root = bpy.context.scene.mocap_gapfill.take
    n_keys = sum(len(c.keyframe_points) for o in take_data.markers(root)
                 for c in [take_data.find_fcurve(o, "location", a) for a in range(3)])
    print(f"import {FRAMES} frames x 41 markers ({n_keys:,} location keys): operator work (execute) {inner}; "
          f"whole bpy.ops call {outer}")
    reading = Clock()
    for _ in range(args.repeats):
        with reading:
            read_c3d(path)
    print(f"  of which reading the C3D file (core.read_c3d): {reading}")

    # 2. write back a fill, 3. gap list: the tiled take with gaps, re-imported.
    take = read_c3d(path)
    left_arm = take.indices(["LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN"])
    for name, markers in (("left arm, 6 markers", left_arm), ("all 41 markers", list(range(take.n_markers)))):
        gappy = punch(take, markers, 1000, 60)
        gaps = find_gaps(gappy.missing)
        result = fill(gappy, gaps, method="linear")
        clock = Clock()
        for _ in range(args.repeats):
            clear()
            root = take_data.build(bpy.context, gappy, "bench")
            with clock:
                fill_ops.write_result(root, gappy, gaps, result)
        print(f"write back a fill of {len(gaps)} gaps ({int(result.filled.sum()):,} samples, {name}): {clock}")
    clock = Clock()
    for _ in range(args.repeats):
        with clock:
            gap_list.refresh(bpy.context.scene, root)
    print(f"gap list of {len(bpy.context.scene.mocap_gapfill.gaps)} gaps ({FRAMES} frames x 41 markers): {clock}")
    # The same on a 1-minute take: the list's cost is mostly reading every key of every marker.
    short = punch(take.with_positions(take.positions[:7200]), list(range(take.n_markers)), 1000, 3)
    clear()
    root = take_data.build(bpy.context, short, "bench")
    clock = Clock()
    for _ in range(args.repeats):
        with clock:
            gap_list.refresh(bpy.context.scene, root)
    print(f"gap list of {len(bpy.context.scene.mocap_gapfill.gaps)} gaps (7200 frames x 41 markers): {clock}")
    clear()
    if hasattr(os, "getloadavg"):
        print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
