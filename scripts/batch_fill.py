"""Fill every C3D file of a folder into an output folder, with the add-on's import, fill and export
functions (what its operators call).

In Blender (the extension installed and enabled):
    blender -b --python scripts/batch_fill.py -- IN_DIR OUT_DIR [--method auto] [--max-gap 2]
        [--min-confidence 0.3] [--library | --shoot-prior]
With the bpy module (registers this checkout as the add-on):
    python scripts/batch_fill.py IN_DIR OUT_DIR [options]

The arguments are checked once, before any file is read (an unknown method, --library without a
built library, a bad --max-gap: one error line, exit status 2). While a file is filled, a line every
2 s gives the gap events done, the time so far and an estimate of the rest; then one line per file
and a summary; exit status 1 when a file failed. Input files are never replaced: each output goes to
OUT_DIR under the same relative path. ``--shoot-prior`` is the Fill panel's Prior "Other Takes in
This Folder": each file's prior is the other C3D files of its own folder with its marker set (the
file itself left out), read once for the folder and cached beside the library cache.
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[1]


def ensure_addon() -> None:
    """Use the installed add-on, or register this checkout as the package ``mocap_gapfill``."""
    if hasattr(bpy.types, "MOCAP_GAPFILL_OT_import_c3d"):
        return
    import addon_utils

    folder = tempfile.mkdtemp(prefix="mocap_gapfill_addon_")
    os.symlink(ROOT, os.path.join(folder, "mocap_gapfill"))
    sys.path.insert(0, folder)
    addon_utils.enable("mocap_gapfill", default_set=True, handle_error=lambda error: (_ for _ in ()).throw(error))


def c3d_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() == ".c3d")


def remove_take(root) -> None:
    """Delete a take's objects, actions and collection so memory stays flat over many files."""
    collections = list(root.users_collection)
    objects = [root, *root.children]
    actions = [o.animation_data.action for o in objects if o.animation_data and o.animation_data.action]
    for obj in objects:
        bpy.data.objects.remove(obj)
    for action in actions:
        if action.users == 0:
            bpy.data.actions.remove(action)
    for collection in collections:
        if collection.name in bpy.data.collections and not collection.objects:
            bpy.data.collections.remove(collection)


COUNTS = ("gaps", "filled", "samples", "low_confidence", "not_filled")  # per file, from the fill's summary


def addon():
    """The add-on package (installed, or this checkout registered by ``ensure_addon``)."""
    return sys.modules[bpy.types.MOCAP_GAPFILL_OT_fill_gaps.__module__.rsplit(".operators.", 1)[0]]


class Reports:
    """The ``report`` of the add-on's functions: errors are kept (the first is the file's error line)."""

    def __init__(self):
        self.errors: list[str] = []

    def __call__(self, kind: set, message: str) -> None:
        if 'ERROR' in kind:
            self.errors.append(message)

    def check(self, result: set) -> None:
        if result != {'FINISHED'}:
            raise RuntimeError(self.errors[0] if self.errors else "cancelled")


def fill_file(source: Path, target: Path, method: str, max_gap: float, prior: str, min_confidence: float) -> dict:
    """Import, fill, export one file; returns the fill's counts. Raises RuntimeError with the report."""
    package, context, reports = addon(), bpy.context, Reports()
    reports.check(package.operators.import_c3d.load(context, [str(source)], report=reports, set_scene=True))
    root = context.scene.mocap_gapfill.take
    try:
        n_gaps = len(context.scene.mocap_gapfill.gaps)
        counts = dict.fromkeys(COUNTS, 0) | {"gaps": n_gaps}
        if n_gaps:
            progress = package.operators.long_job.ConsoleProgress(lambda done, total: True, "Fill Gaps",
                                                                  "gap events", 2.0)
            result = package.operators.fill.fill(context, method=method.upper(), scope='ALL', max_gap=max_gap,
                                                 prior_source=prior, min_confidence=min_confidence,
                                                 report=reports, progress=progress)
            if result == {'FINISHED'}:
                last = root[package.scene.take_data.LAST_FILL]
                counts.update({k: int(last.get(k, 0)) for k in COUNTS if k != "gaps"})
            elif reports.errors:
                reports.check(result)
        target.parent.mkdir(parents=True, exist_ok=True)
        reports.check(package.operators.export_c3d.save(context, str(target), report=reports))
        return counts
    finally:
        remove_take(root)


def _error_text(error: Exception) -> str:
    text = str(error).strip().splitlines()
    lines = [line[len("Error: "):] if line.startswith("Error: ") else line for line in text]
    return lines[0] if lines else type(error).__name__


def unit_interval(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text}: not a confidence between 0 and 1 (0: off)")
    return value


def seconds(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"{text}: not a number of seconds >= 0 (0: no limit)")
    return value


def fill_methods() -> list[str]:
    """The methods the installed add-on's Fill Gaps operator offers."""
    enum = bpy.ops.mocap_gapfill.fill_gaps.get_rna_type().properties["method"].enum_items
    return [item.identifier.lower() for item in enum if item.identifier != "NONE"]


def library_cache() -> Path:
    """The add-on's prior library cache file (it may not exist)."""
    package = bpy.types.MOCAP_GAPFILL_OT_fill_gaps.__module__.rsplit(".operators.", 1)[0]
    return Path(importlib.import_module(f"{package}.scene.library").cache_path(create=False))


def argument_error(args) -> str | None:
    """What is wrong with the arguments, checked once before any file is read; None when nothing."""
    methods = fill_methods()
    if args.method.lower() not in methods:
        return f"--method {args.method}: unknown fill method (choose from {', '.join(methods)})"
    if args.library and not library_cache().is_file():
        return (f"--library: no prior library built ({library_cache()} does not exist; build it in "
                "Preferences > Add-ons > Mocap Gap Fill > Build / Update Prior)")
    if not args.input.is_dir():
        return f"{args.input}: not a folder"
    if args.output.resolve() == args.input.resolve():
        return "the output folder must differ from the input folder (inputs are never replaced)"
    return None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="batch_fill.py", description=__doc__.splitlines()[0])
    parser.add_argument("input", type=Path, help="folder of C3D files (searched recursively)")
    parser.add_argument("output", type=Path, help="folder for the filled files")
    parser.add_argument("--method", default="auto", help="fill method (default: auto)")
    parser.add_argument("--max-gap", type=seconds, default=0.0, help="leave gaps longer than this many seconds (0: no limit)")
    parser.add_argument("--min-confidence", type=unit_interval, default=0.0,
                        help="leave gaps whose fill has a lower mean confidence unfilled (0: off, the default)")
    priors = parser.add_mutually_exclusive_group()
    priors.add_argument("--library", action="store_true", help="use the prior library (Preferences) + each take")
    priors.add_argument("--shoot-prior", action="store_true",
                        help="use the other C3D takes in each file's folder with its marker set (the file left "
                             "out) + each take: the Fill panel's Prior Other Takes in This Folder")
    args = parser.parse_args(argv)
    ensure_addon()
    problem = argument_error(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    inputs = args.input.resolve()
    outputs = args.output.resolve()
    # An output folder inside the input folder holds earlier runs' results: never inputs.
    files = [f for f in c3d_files(inputs) if outputs not in f.parents]
    if not files:
        print(f"error: {args.input}: no C3D files", file=sys.stderr)
        return 2
    total = dict.fromkeys(COUNTS, 0)
    failed = 0
    began = time.perf_counter()
    for number, source in enumerate(files, 1):
        target = outputs / source.relative_to(inputs)
        start = time.perf_counter()
        prefix = f"[{number}/{len(files)}] {source.relative_to(inputs)}"
        try:
            prior = 'LIBRARY' if args.library else 'FOLDER' if args.shoot_prior else 'TAKE'
            counts = fill_file(source, target, args.method, args.max_gap, prior, args.min_confidence)
        except (RuntimeError, TypeError) as error:  # operator error reports; a method not available
            failed += 1
            print(f"{prefix}: error: {_error_text(error)}", flush=True)
            continue
        for key in total:
            total[key] += counts[key]
        print(f"{prefix}: {counts['gaps']} gaps, {counts['filled']} filled ({counts['samples']} samples), "
              f"{counts['low_confidence']} low confidence, {counts['not_filled']} not filled, "
              f"{time.perf_counter() - start:.1f} s -> {target}", flush=True)
    print(f"{len(files)} files: {len(files) - failed} written, {failed} failed; {total['gaps']} gaps, "
          f"{total['filled']} filled ({total['samples']} samples), {total['low_confidence']} low confidence, "
          f"{total['not_filled']} not filled; {time.perf_counter() - began:.1f} s", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
