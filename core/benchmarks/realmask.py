"""Real occlusion masks on complete takes: auto / datadriven / plain kNN reference, time per marker-gap-second.

The missing-sample masks of real takes (``real_gaps/squat.c3d`` and ``nick_freeform_001.c3d``, 120 Hz,
26 labels shared with the CMU41 set) are laid by label on the first frames of complete c3d41 takes at
120 Hz; each method fills the result with a prior of the other c3d41 takes (built once, not timed).
Times are medians of ``--repeats`` runs (the first run of each method builds the library's search
trees; every run fills a new ``Take``, whose per-take cache starts empty),
per marker-gap-second (missing samples laid / rate); the ratios against the kNN reference
(``knn_reference``) are taken per case in the same run.
"""
from __future__ import annotations

import os
import statistics
import time

import numpy as np

from ..evaluation import lay_mask, mask_by_label  # noqa: F401  (shared with evaluate --masks)

DEFAULT_DATA = "../shared/data"
MASKS = ("squat.c3d", "nick_freeform_001.c3d")
TAKES = ("135_02.c3d", "HDM_dg_01-03_02_120.c3d")


def add_arguments(parser) -> None:
    parser.add_argument("--data", default=DEFAULT_DATA, help=f"shared data folder (default {DEFAULT_DATA})")
    parser.add_argument("--masks", default=",".join(MASKS), help="real_gaps files whose masks are laid")
    parser.add_argument("--takes", default=",".join(TAKES), help="c3d41 takes that get the masks")
    parser.add_argument("--repeats", type=int, default=3, help="runs per timing (median)")


def _median_seconds(function, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        began = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - began)
    return statistics.median(times), result


def run(args) -> int:
    from ..c3d_io import read_c3d
    from ..evaluation import restrict
    from ..fill import fill
    from ..gaps import find_gaps
    from ..markerset import CMU41
    from ..prior import build_prior
    from .knn_reference import knn_fill

    folder = os.path.join(args.data, "c3d41")
    files = sorted(f for f in os.listdir(folder) if f.lower().endswith(".c3d"))
    takes = {f: restrict(read_c3d(os.path.join(folder, f)), CMU41) for f in files}
    print(f"load before: {os.getloadavg()[0]:.2f} (1-min average), {os.cpu_count()} cores; "
          f"repeats {args.repeats} (median)")
    print("| take | mask | marker-gap-s | gaps | auto s/mgs | datadriven s/mgs | kNN ref s/mgs "
          "| auto / kNN | datadriven / kNN | error mm auto / dd / kNN |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ratios: dict[str, list[float]] = {"auto": [], "datadriven": []}
    per_mgs: dict[str, list[float]] = {"auto": [], "datadriven": [], "knn": []}
    for name in args.takes.split(","):
        library = build_prior([t for f, t in takes.items() if f != name])
        trees: dict = {}
        for mask_name in args.masks.split(","):
            mask, rate = mask_by_label(os.path.join(args.data, "real_gaps", mask_name))
            truth = takes[name]
            if rate != truth.rate:
                raise ValueError(f"{mask_name}: {rate:g} Hz mask for a {truth.rate:g} Hz take")
            gapped = lay_mask(truth, mask)
            hidden = gapped.missing
            mgs = hidden.sum() / rate
            row, errors = {}, {}
            for method in ("auto", "datadriven", "knn"):
                if method == "knn":
                    seconds, out = _median_seconds(lambda: knn_fill(gapped, library, trees=trees), args.repeats)
                else:
                    # A new Take each run: its per-take cache starts empty, as in a new process.
                    seconds, result = _median_seconds(
                        lambda: fill(gapped.with_positions(gapped.positions), method=method, prior=library),
                        args.repeats)
                    out = result.positions
                row[method] = seconds / mgs
                per_mgs[method].append(row[method])
                err = np.linalg.norm(out - truth.positions[:gapped.n_frames], axis=2)[hidden]
                errors[method] = float(np.nanmean(err))
            for method in ratios:
                ratios[method].append(row[method] / row["knn"])
            n_gaps = len(find_gaps(hidden))
            print(f"| {name} | {mask_name} | {mgs:.1f} | {n_gaps} | {row['auto']:.3f} | {row['datadriven']:.3f} "
                  f"| {row['knn']:.3f} | {row['auto'] / row['knn']:.2f} | {row['datadriven'] / row['knn']:.2f} "
                  f"| {errors['auto']:.1f} / {errors['datadriven']:.1f} / {errors['knn']:.1f} |", flush=True)
    print(f"\nmedians over cases: auto {statistics.median(per_mgs['auto']):.3f}, datadriven "
          f"{statistics.median(per_mgs['datadriven']):.3f}, kNN reference {statistics.median(per_mgs['knn']):.3f} "
          "s per marker-gap-second")
    print(f"ratio to the kNN reference (median over cases): auto {statistics.median(ratios['auto']):.2f}x "
          f"(target <= 0.25x), datadriven {statistics.median(ratios['datadriven']):.2f}x (target <= 0.1x)")
    print(f"load after: {os.getloadavg()[0]:.2f} (1-min average)")
    return 0
