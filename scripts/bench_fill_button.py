"""Fill Gaps / Auto in Blender, timed by stage; figures printed, not a test.

    blender -b --factory-startup --python scripts/bench_fill_button.py -- [--repeats 3] [--refill]
        [--site DIR] FILE.c3d ...
    .venv/bin/python scripts/bench_fill_button.py [...] FILE.c3d ...     # the bpy module

Each run imports the file (``bpy.ops.mocap_gapfill.import_c3d``), presses Fill Gaps with Auto
(``bpy.ops.mocap_gapfill.fill_gaps``) and removes the take again; the operator's stages are timed by
wrapping them: reading the keys into a take (``take_data.read_for_fill``), ``core.fill``, writing the
GENERATED keys (``operators.fill.write_result``) and the gap list refresh; the rest of the operator
is what remains. ``--refill`` then removes the fill and fills again (an unchanged take: the take's
cache is reused). ``--site`` puts a folder with scipy first on ``sys.path`` (a Blender whose own
Python lacks it: unpack the extension's wheel there). Medians of ``--repeats`` runs.
"""
from __future__ import annotations

import argparse
import importlib
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGES = (("scene.take_data", "read_for_fill", "read keys"), ("operators.fill", "core_fill", "core.fill"),
          ("operators.fill", "write_result", "write keys"), ("scene.gap_list", "refresh", "gap list refresh"))


def _arguments() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--refill", action="store_true", help="remove the fill and fill again, timed")
    parser.add_argument("--site", help="folder put first on sys.path (scipy for a Blender without it)")
    return parser.parse_args(argv)


def _wrap(spent: dict) -> None:
    """Time each stage function of the add-on into ``spent`` (label -> seconds)."""
    for module_name, name, label in STAGES:
        module = importlib.import_module(f"mocap_gapfill.{module_name}")
        original = getattr(module, name)

        def timed(*args, _original=original, _label=label, **kwargs):
            began = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                spent[_label] = spent.get(_label, 0.0) + time.perf_counter() - began

        setattr(module, name, timed)


def _press(bpy, spent: dict) -> tuple[float, dict]:
    spent.clear()
    began = time.perf_counter()
    bpy.ops.mocap_gapfill.fill_gaps(method='AUTO')
    return time.perf_counter() - began, dict(spent)


def main() -> int:
    args = _arguments()
    if args.site:
        sys.path.insert(0, args.site)
    import bpy

    sys.path.insert(0, str(ROOT / "scripts"))
    from batch_fill import ensure_addon, remove_take

    ensure_addon()
    spent: dict = {}
    _wrap(spent)
    for path in args.files:
        runs, refills = [], []
        for _ in range(args.repeats):
            bpy.ops.mocap_gapfill.import_c3d(filepath=path)
            runs.append(_press(bpy, spent))
            if args.refill:
                bpy.ops.mocap_gapfill.remove_fill()
                refills.append(_press(bpy, spent)[0])
            remove_take(next(o for o in bpy.context.scene.objects if o.get("mocap_gapfill_take") is not None))
        total = statistics.median(t for t, _ in runs)
        print(f"{os.path.basename(path)}: Fill Gaps / Auto {total:.2f} s (median of {[round(t, 2) for t, _ in runs]}, "
              f"load {os.getloadavg()[0]:.1f})" + (f"; again after Remove Fill {statistics.median(refills):.2f} s"
                                                   if refills else ""))
        rest = total
        for _, _, label in STAGES:
            seconds = statistics.median(stages.get(label, 0.0) for _, stages in runs)
            rest -= seconds
            print(f"  {label:18s} {seconds:7.2f} s {100 * seconds / total:5.1f} %")
        print(f"  {'rest of the button':18s} {rest:7.2f} s {100 * rest / total:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
