"""``make demo``: the gap filler on real data, end to end, in about a minute.

1. A take with real occlusions (``<DATA>/real_gaps/squat.c3d``): its gap table, and a round-tripped
   copy written to ``out/``.
2. A known gap punched into a real CMU41 take (the left arm for 1 s while it moves): filled
   with every method (``datadriven`` and ``auto`` with a prior of the other takes), an error table,
   the ``auto`` fill written as C3D and ``out/demo_fill.png``: one marker's trajectory across the gap,
   truth and each method.
3. The real-gaps take filled with ``auto`` and written to ``out/``.

Without ``<DATA>/c3d41`` (a clone with no ``../shared`` beside it) part 2 runs on the sample take in
``samples/`` with the take's own frames as the prior, and parts 1 and 3 are skipped.

Usage: ``python scripts/demo.py --data ../shared/data [--out out]`` (``make demo DATA=/path``).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REAL_GAPS = ("squat.c3d", "nick_freeform_001.c3d")
KNOWN_TAKE = "01_01.c3d"  # playground jumps
KNOWN_PART = "left_arm"
KNOWN_SECONDS = 1.0
PLOT_MARKER = "LWRA"


def find_data(data: Path) -> tuple[Path | None, Path | None]:
    """The real-gaps take and the CMU41 folder under ``data`` (None where absent)."""
    real = next((data / "real_gaps" / name for name in REAL_GAPS if (data / "real_gaps" / name).is_file()), None)
    if real is None and (data / "real_gaps").is_dir():
        real = next(iter(sorted((data / "real_gaps").glob("*.c3d"))), None)
    c3d41 = data / "c3d41" if (data / "c3d41").is_dir() and any((data / "c3d41").glob("*.c3d")) else None
    return real, c3d41


def gap_table(take, gaps, limit: int = 12) -> str:
    lines = [f"{'marker':<12}{'start':>7}{'stop':>7}{'frames':>8}{'seconds':>9}  edge"]
    for g in sorted(gaps, key=lambda g: -g.length)[:limit]:
        edge = "start" if g.at_start else "end" if g.at_end else ""
        lines.append(f"{take.labels[g.marker]:<12}{g.start:>7}{g.stop:>7}{g.length:>8}{g.length / take.rate:>9.3f}  {edge}")
    if len(gaps) > limit:
        lines.append(f"... {len(gaps) - limit} shorter gaps not shown")
    return "\n".join(lines)


def moving_window(take, markers: list[int], length: int, margin: int, quantile: float = 0.75) -> int:
    """Start of a ``length``-sample window, fully observed with ``margin`` each side, where the
    markers travel more than in ``quantile`` of all such windows: a moving limb (not the most
    extreme moment of the take), at a reproducible place."""
    from core.evaluation import valid_starts

    observed = ~take.missing[:, markers].any(axis=1)
    starts = valid_starts(observed, length, margin)
    if starts.size == 0:
        raise SystemExit(f"demo: {take.source_path}: no {length}-sample stretch of fully observed data")
    step = np.linalg.norm(np.diff(take.positions[:, markers], axis=0), axis=2).sum(axis=1)
    step = np.nan_to_num(step)
    travel = np.concatenate([[0.0], np.cumsum(step)])
    path = travel[starts + length - 1] - travel[starts]
    order = np.argsort(path, kind="stable")
    return int(starts[order[int(quantile * (len(order) - 1))]])


SAMPLE = ROOT / "samples" / "cmu_dribble_shoot_basketball.c3d"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="../shared/data", help="folder with real_gaps/ and c3d41/ (default ../shared/data)")
    parser.add_argument("--out", default="out", help="output folder (default out)")
    args = parser.parse_args(argv)
    data, out = Path(args.data), Path(args.out)
    real_path, c3d41 = find_data(data)
    if c3d41 is None:
        if not SAMPLE.is_file():
            print(f"demo: no c3d41/*.c3d under {data.resolve()} and no sample take at {SAMPLE}.\n"
                  "Point the demo at a folder of C3D files laid out like ../shared/data:\n"
                  "    make demo DATA=/path/to/folder", file=sys.stderr)
            return 2
        print(f"demo: no c3d41/*.c3d under {data.resolve()}: using the sample take {SAMPLE.relative_to(ROOT)} "
              "(prior: its own frames). For the full demo: make demo DATA=/path/to/folder\n")
    from core import C3DError, MarkerSetError

    began = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    try:
        if real_path is not None:
            real = show_real_gaps(real_path, out)
        known_path, others = (SAMPLE, []) if c3d41 is None else pick_known_take(c3d41)
        fill_known_gap(known_path, others, out)
        if real_path is not None:
            fill_real_gaps(real, out)
    except (C3DError, MarkerSetError, OSError, ValueError) as error:
        print(f"demo: error: {error}", file=sys.stderr)
        return 2
    print(f"\ndemo done in {time.perf_counter() - began:.0f} s")
    return 0


def show_real_gaps(real_path: Path, out: Path):
    """Part 1: the gap table of a take with real occlusions, and a round-tripped copy."""
    from core import find_gaps, read_c3d, write_c3d

    real = read_c3d(real_path)
    real_gaps = find_gaps(real.missing)
    print(f"== 1. {real_path.name}: {real.n_markers} markers, {real.n_frames} frames at {real.rate:g} Hz, "
          f"{100 * real.missing.mean():.1f} % missing, {len(real_gaps)} gaps (longest first)")
    print(gap_table(real, real_gaps))
    copy = out / f"{real_path.stem}_roundtrip.c3d"
    write_c3d(real, copy, overwrite=True)
    again = read_c3d(copy)
    same = np.array_equal(np.isnan(again.positions), np.isnan(real.positions)) and np.allclose(
        np.nan_to_num(again.positions), np.nan_to_num(real.positions), atol=1e-3)
    print(f"wrote {copy} (read back: {'same samples and gaps' if same else 'DIFFERS'})\n")
    return real


def pick_known_take(c3d41: Path) -> tuple[Path, list]:
    """The CMU41 take that gets the known gap, and the other takes as its prior."""
    from core import C3DError, MarkerSetError, read_c3d
    from core.evaluation import restrict

    files = sorted(c3d41.glob("*.c3d"))
    known_path = c3d41 / KNOWN_TAKE if (c3d41 / KNOWN_TAKE).is_file() else max(files, key=lambda p: p.stat().st_size)
    others = []
    for path in files:
        if path == known_path:
            continue
        try:
            others.append(restrict(read_c3d(path)))
        except (C3DError, MarkerSetError) as error:
            print(f"prior: skipped {path.name} ({error})")
    return known_path, others


def fill_known_gap(known_path: Path, others: list, out: Path) -> None:
    """Part 2: the left arm removed for 1 s while it moves, filled by every method, scored and plotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from core import find_gaps, read_c3d, write_c3d
    from core.markerset import SCENARIOS
    from core.prior import build_prior

    truth = read_c3d(known_path)
    markers = truth.indices(SCENARIOS[KNOWN_PART])
    length = int(round(KNOWN_SECONDS * truth.rate))
    start = moving_window(truth, markers, length, int(round(0.5 * truth.rate)))
    stop = start + length
    positions = truth.positions.copy()
    positions[start:stop, markers] = np.nan
    punched = truth.with_positions(positions)
    mask = np.zeros(truth.missing.shape, dtype=bool)
    mask[start:stop, markers] = True
    prior = build_prior(others) if others else None
    print(f"== 2. {known_path.name}: {KNOWN_PART} ({len(markers)} markers) removed for {KNOWN_SECONDS:g} s, "
          f"samples {start}-{stop} ({start / truth.rate:.2f}-{stop / truth.rate:.2f} s) at {truth.rate:g} Hz; "
          + (f"prior: {len(others)} other takes, {prior.n_frames} frames" if prior else "prior: the take's own frames"))
    results = score_methods(truth, punched, find_gaps(mask), prior, markers, (start, stop))
    filled_path = out / f"{known_path.stem}_{KNOWN_PART}_auto.c3d"
    write_c3d(truth.with_positions(results["auto"].positions), filled_path, overwrite=True)
    print(f"wrote {filled_path}")
    plot_path = out / "demo_fill.png"
    plot(plt, truth, results, truth.index(PLOT_MARKER), start, stop, plot_path, known_path.name)
    print(f"wrote {plot_path}\n")


def score_methods(truth, punched, gaps, prior, markers: list[int], span: tuple[int, int]) -> dict:
    """Fill ``gaps`` of ``punched`` with every method; print error against ``truth`` over ``span``."""
    from core import fill
    from core.evaluation import ordered_methods
    from core.fill import METHODS

    start, stop = span
    print(f"{'method':<12}{'mean cm':>9}{'p95 cm':>9}{'max cm':>9}{'filled':>8}{'ms':>9}  chosen")
    results = {}
    for method in ordered_methods(list(METHODS)):
        tic = time.perf_counter()
        result = fill(punched, gaps=gaps, method=method, prior=prior)
        ms = 1000 * (time.perf_counter() - tic)
        got = result.positions[start:stop][:, markers]
        err = np.linalg.norm(got - truth.positions[start:stop][:, markers], axis=2) / 10.0
        done = np.isfinite(err)
        results[method] = result
        chosen = ""
        if method == "auto":
            choice = result.reports[0].info.get("auto_choice", {})
            chosen = ", ".join(f"{k}:{v}" for k, v in choice.items())
        stats = (f"{err[done].mean():>9.2f}{np.percentile(err[done], 95):>9.2f}{err[done].max():>9.2f}"
                 if done.any() else f"{'—':>9}{'—':>9}{'—':>9}")
        print(f"{method:<12}{stats}{100 * done.mean():>7.0f}%{ms:>9.0f}  {chosen}")
    return results


def fill_real_gaps(real, out: Path) -> None:
    """Part 3: the real-gaps take filled with auto, with the dominant method per gap and the reasons."""
    from core import fill, write_c3d

    tic = time.perf_counter()
    result = fill(real, method="auto")
    seconds = time.perf_counter() - tic
    chosen: dict[str, int] = {}
    for report in result.reports:
        if report.filled:
            # The dominant method of the marker's blend (auto_choice lists it first).
            name = (report.info.get("auto_choice", {}).get(report.marker) or report.method).split("+")[0]
            chosen[name] = chosen.get(name, 0) + 1
    print(f"== 3. {Path(real.source_path).name} filled with auto: {result.n_filled_gaps} of {len(result.reports)} "
          f"gaps in {seconds:.1f} s; dominant method per gap: "
          + ", ".join(f"{k} {v}" for k, v in sorted(chosen.items(), key=lambda kv: -kv[1])))
    reasons: dict[str, int] = {}
    for report in result.unfilled:
        reasons[report.reason] = reasons.get(report.reason, 0) + 1
    for reason, count in reasons.items():
        print(f"  not filled ({count} gaps): {reason}")
    real_out = out / f"{Path(real.source_path).stem}_auto.c3d"
    write_c3d(real.with_positions(result.positions), real_out, overwrite=True)
    print(f"wrote {real_out}")


def plot(plt, truth, results: dict, marker: int, start: int, stop: int, path: Path, title: str) -> None:
    """Truth and each method's fill of one marker, x/y/z against time, around the gap."""
    pad = int(round(0.75 * truth.rate))
    lo, hi = max(0, start - pad), min(truth.n_frames, stop + pad)
    t = (np.arange(lo, hi)) / truth.rate
    inside = np.arange(start - 1, stop + 1)  # include the borders so lines meet the data
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for axis, ax in enumerate(axes):
        ax.axvspan(start / truth.rate, (stop - 1) / truth.rate, color="0.92", zorder=0)
        ax.plot(t, truth.positions[lo:hi, marker, axis] / 10.0, color="black", lw=2.2, label="truth")
        for colour, (name, result) in zip(colours, results.items()):
            ax.plot(inside / truth.rate, result.positions[inside, marker, axis] / 10.0, color=colour,
                    lw=1.8 if name == "auto" else 1.2, ls="-" if name in ("auto", "datadriven") else "--", label=name)
        ax.set_ylabel(f"{'xyz'[axis]} (cm)")
    axes[0].set_title(f"{title}: {truth.labels[marker]} across a {(stop - start) / truth.rate:g} s gap "
                      f"of the whole left arm (grey)")
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(ncol=4, fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
