"""Fill Gaps with the Prior "Other Takes in This Folder" in Blender: the first fill (the folder's prior
built) against later ones (the cache reused); figures printed, not a test.

    .venv/bin/python scripts/bench_folder_prior.py [--data ../shared/data/c3d41] [--take HDM_dg_01-03_01_120.c3d]
        [--shoot HDM_dg_] [--gaps 20] [--seconds 1.0] [--method AUTO] [--repeats 3]

A temporary folder holds links to the other takes of the shoot (``--shoot``: file names starting so)
and ``--take`` with ``--gaps`` gaps of ``--seconds`` hidden (random markers and places, seeded); the
take is imported and filled (``bpy.ops.mocap_gapfill.fill_gaps``) with the folder prior. Each repeat
starts from an empty cache folder and times: the first fill (prior built from the files), the same
fill again in the same session (Remove Fill first: the left-out prior is kept with its search trees,
the take's derived quantities too), a fill as in a new session (the process's kept priors and take
caches dropped: the cache file is read, no C3D file is) and, for reference, the same fill in a new
session with the Prior "This Take". The folder prior's own share of each fill
(``core.shoot.folder_prior``) is timed by wrapping it. Medians of ``--repeats``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "c3d41"))
    parser.add_argument("--take", default="HDM_dg_01-03_01_120.c3d")
    parser.add_argument("--shoot", default="HDM_dg_")
    parser.add_argument("--gaps", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--method", default="AUTO")
    parser.add_argument("--repeats", type=int, default=3)
    return parser.parse_args()


def _addon():
    link = tempfile.mkdtemp(prefix="mocap_gapfill_addon_")
    os.symlink(ROOT, os.path.join(link, "mocap_gapfill"))
    sys.path.insert(0, link)
    import bpy  # first: it puts Blender's own modules (addon_utils) on the path
    import addon_utils

    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy, addon_utils.enable("mocap_gapfill", default_set=True)


def _gappy(core, data: Path, args, folder: Path) -> Path:
    take = core.read_c3d(str(data / args.take))
    rng = np.random.default_rng(0)
    positions = take.positions.copy()
    length = int(round(args.seconds * take.rate))
    for _ in range(args.gaps):
        start = int(rng.integers(1, take.n_frames - length - 1))
        positions[start:start + length, int(rng.integers(len(take.labels)))] = np.nan
    path = folder / args.take
    core.write_c3d(take.with_positions(positions), str(path))
    return path


def _fill(bpy, addon, prior_source: str, method: str) -> tuple[float, np.ndarray]:
    """Seconds of one Fill Gaps, and the positions it left (the fill is then removed)."""
    began = time.perf_counter()
    assert bpy.ops.mocap_gapfill.fill_gaps(method=method, prior_source=prior_source) == {'FINISHED'}
    seconds = time.perf_counter() - began
    positions = addon.scene.take_data.read(bpy.context.scene.mocap_gapfill.take)[0].positions
    assert bpy.ops.mocap_gapfill.remove_fill() == {'FINISHED'}
    return seconds, positions


def main() -> None:
    args = _arguments()
    bpy, addon = _addon()
    core, data = addon.core, Path(args.data)
    folder = Path(tempfile.mkdtemp(prefix="shoot_")) / "session"
    folder.mkdir()
    others = sorted(p.name for p in data.glob(f"{args.shoot}*.c3d") if p.name != args.take)
    for name in others:
        os.symlink(data / name, folder / name)
    path = _gappy(core, data, args, folder)
    spent = []
    build = core.shoot.folder_prior

    def timed(*a, **k):
        began = time.perf_counter()
        try:
            return build(*a, **k)
        finally:
            spent.append(time.perf_counter() - began)

    core.shoot.folder_prior = timed
    rows: dict[str, list[tuple[float, float]]] = {}
    fills: dict[str, list[np.ndarray]] = {}
    runs = (("first (prior built)", 'FOLDER', True), ("same session again", 'FOLDER', False),
            ("new session (cache file)", 'FOLDER', True), ("This Take, new session", 'TAKE', True))
    for _ in range(args.repeats):
        os.environ["MOCAP_GAPFILL_PRIOR_DIR"] = tempfile.mkdtemp(prefix="prior_")
        bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
        for label, prior_source, cold in runs:
            if cold:  # what a new Blender session has not: kept priors, the take's derived quantities
                core.shoot._folder_priors.clear()
                core.take_cache._shared.clear()
            spent.clear()
            seconds, positions = _fill(bpy, addon, prior_source, args.method)
            rows.setdefault(label, []).append((seconds, sum(spent)))
            fills.setdefault(prior_source, []).append(positions)
        bpy.ops.object.select_all(action='SELECT')
        bpy.ops.object.delete()
    print(f"{args.take} with {args.gaps} gaps of {args.seconds:g} s, {args.method}; folder prior of "
          f"{len(others)} other takes ({', '.join(others)}); medians of {args.repeats}; load {os.getloadavg()[0]:.2f}")
    same = all(np.array_equal(f, fills['FOLDER'][0], equal_nan=True) for f in fills['FOLDER'])
    print(f"  every fill with the folder prior identical (bit for bit): {'yes' if same else 'NO'}")
    for label, values in rows.items():
        print(f"  {label:<24} fill {statistics.median(v[0] for v in values):6.2f} s, "
              f"of which folder prior {statistics.median(v[1] for v in values):6.3f} s")


if __name__ == "__main__":
    main()
