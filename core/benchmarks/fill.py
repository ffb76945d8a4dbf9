"""Data-driven fill speed: prior build / cache load, fill time against prior size and gap length,
banded vs gradient solver; with ``--long``, auto end to end on a 10-minute take with real-mask gaps.

The million-frame prior is the c3d41 takes scaled up for this benchmark only: mirrored left/right
(geometry reflected, labels swapped with ``mirror_label``), small scale changes and time-warps.
"""
from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from . import median_time
from ._long_take import add_long_arguments, run_long

DEFAULT_DATA = "../shared/data/c3d41"


def add_arguments(parser) -> None:
    parser.add_argument("--data", default=DEFAULT_DATA, help=f"folder of CMU41 takes (default {DEFAULT_DATA})")
    parser.add_argument("--frames", type=int, default=1_000_000, help="size of the large prior (default 1e6)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per timing (median)")
    parser.add_argument("--sizes", default="10000,100000,1000000", help="prior sizes of the scaling table")
    parser.add_argument("--lengths", default="1,2,4", help="gap lengths (s) of the scaling table")
    parser.add_argument("--take", default="135_02.c3d", help="take that gets the gaps")
    parser.add_argument("--workers", type=int, default=1, help="threads of the kd-tree queries (default 1)")
    add_long_arguments(parser)


def augment(takes, frames: int, seed: int = 0):
    """Mirrored, scaled and time-warped copies of ``takes`` until they hold at least ``frames`` frames."""
    from ..markerset import mirror_label
    from ..take import Take

    rng = np.random.default_rng(seed)
    out, total = [], 0
    while total < frames:
        for take in takes:
            mirror = len(out) % 2 == 1
            scale = rng.uniform(0.93, 1.07)
            warp = rng.uniform(0.8, 1.25)  # playback speed factor
            pos = take.positions
            labels = list(take.labels)
            if mirror:  # reflect x and swap left/right labels: a left-handed copy of the motion
                pos = pos[:, [labels.index(mirror_label(n)) for n in labels]] * np.array([-1.0, 1.0, 1.0])
            n = max(3, int(round(take.n_frames / warp)))
            t = np.linspace(0, take.n_frames - 1, n)
            i0 = np.minimum(np.floor(t).astype(int), take.n_frames - 2)
            f = (t - i0)[:, None, None]
            warped = (1 - f) * pos[i0] + f * pos[i0 + 1]
            out.append(Take(labels, warped * scale, take.rate))
            total += n
            if total >= frames:
                break
    return out


def _median(function, repeats: int) -> float:
    return median_time(function, repeats)[0]


def _gap_take(take, names, start, length):
    positions = take.positions.copy()
    positions[start:start + length, take.indices(names)] = np.nan
    return take.with_positions(positions)


def run(args) -> int:
    if args.long:
        return run_long(args)
    from ..c3d_io import read_c3d
    from ..evaluation import restrict
    from ..markerset import CMU41

    files = sorted(f for f in os.listdir(args.data) if f.lower().endswith(".c3d"))
    takes = [restrict(read_c3d(os.path.join(args.data, f)), CMU41) for f in files]
    target = takes[files.index(args.take)]
    others = [t for f, t in zip(files, takes) if f != args.take]  # the gapped take is not in the prior
    print(f"kd-tree query threads: {args.workers}")
    print(f"takes: {len(takes)} ({sum(t.n_frames for t in takes)} frames at {target.rate:g} Hz); gaps in {args.take}")
    big = _bench_prior(others, args)
    _bench_one_fill(target, big, args)
    _bench_solvers(target, big, args)
    _bench_sizes(target, big, args)
    print("\n(the paper's anchor: about 10 s of compute per 1 s of gap)")
    return 0


def _bench_prior(others, args):
    """The augmented prior: build time, memory, cache save and load; returns it."""
    from ..prior import build_prior, load_prior, save_prior

    began = time.perf_counter()
    big_takes = augment(others, args.frames)
    print(f"augmented prior takes: {len(big_takes)} takes, {sum(t.n_frames for t in big_takes)} frames "
          f"({time.perf_counter() - began:.1f} s to make, not timed below)")
    build_s = _median(lambda: build_prior(big_takes), max(1, min(3, args.repeats)))
    big = build_prior(big_takes)
    per_million = build_s / (big.n_frames / 1e6)
    print(f"prior build: {build_s:.2f} s for {big.n_frames} frames = {per_million:.2f} s per million frames "
          f"(median of {max(1, min(3, args.repeats))})")
    print(f"prior memory: {big.nbytes / 2 ** 20:.0f} MiB (positions float32; velocities and accelerations "
          f"computed on demand)")
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "prior.npz")
        save_s = _median(lambda: save_prior(big, path), 1)
        size = os.path.getsize(path)
        load_s = _median(lambda: load_prior(path), args.repeats)
    print(f"cache: {size / 2 ** 20:.0f} MiB on disk, save {save_s:.2f} s, load {load_s:.2f} s (median)")
    return big


def _timed_fill(gapped, prior, args) -> tuple[float, float]:
    """(cold, median of the cached) seconds of a datadriven fill of ``gapped`` with ``prior``."""
    from ..fill import FillSettings, fill

    def once():
        fill(gapped, method="datadriven", prior=prior, search_workers=args.workers,
             settings=FillSettings(workers=1))

    began = time.perf_counter()
    once()
    return time.perf_counter() - began, _median(once, args.repeats)


def _bench_one_fill(target, big, args) -> None:
    """A 4 s left-arm gap at the take's rate with the large prior: cold, then trees cached."""
    from ..markerset import SCENARIOS

    gapped = _gap_take(target, SCENARIOS["left_arm"], target.n_frames // 2, int(round(4 * target.rate)))
    cold, warm = _timed_fill(gapped, big, args)
    print(f"fill 4 s left-arm gap at {target.rate:g} Hz, prior {big.n_frames} frames: cold {cold:.2f} s "
          f"(builds the kd-tree), cached trees {warm:.3f} s = {1000 * warm / 4:.0f} ms per gap-second (median)")


def _bench_solvers(target, big, args) -> None:
    """Banded vs gradient on the same problems (1 / 2 / 4 s left-arm gaps): time and energy."""
    from ..energy import energy
    from ..gaps import find_gaps, group_events
    from ..markerset import SCENARIOS
    from ..methods.datadriven import event_problem
    from ..solvers import solve_banded, solve_gradient

    print("\nsolver comparison (same neighbours, 1 / 2 / 4 s left-arm gaps):")
    print("| gap | banded ms | gradient ms | ratio | energy rel. diff |")
    print("|---|---|---|---|---|")
    for seconds in (1, 2, 4):
        punched = _gap_take(target, SCENARIOS["left_arm"], target.n_frames // 2, int(round(seconds * target.rate)))
        event = group_events(find_gaps(punched.missing))[0]
        setup = event_problem(punched, event, big)
        p = setup.problem
        t_band = _median(lambda: solve_banded(p), args.repeats)
        t_grad = _median(lambda: solve_gradient(p, coarse_targets=setup.coarse), max(1, args.repeats // 2))
        e_band = energy(solve_banded(p), p)[0]
        e_grad = energy(solve_gradient(p, coarse_targets=setup.coarse), p)[0]
        print(f"| {seconds} s | {1000 * t_band:.1f} | {1000 * t_grad:.0f} | {t_grad / t_band:.0f}x "
              f"| {abs(e_grad - e_band) / e_band:.1e} |")


def _bench_sizes(target, big, args) -> None:
    """Fill time against prior size and gap length (trees cached: second call; cold in brackets)."""
    from ..markerset import SCENARIOS

    sizes = [int(s) for s in args.sizes.split(",")]
    lengths = [float(s) for s in args.lengths.split(",")]
    print("\nfill time (s, median, trees cached; cold in brackets) against prior size and gap length:")
    print("| prior frames | " + " | ".join(f"{l:g} s gap" for l in lengths) + " |")
    print("|---|" + "---|" * len(lengths))
    for size in sizes:
        prior = big if size >= big.n_frames else _prefix(big, size)
        cells = []
        for seconds in lengths:
            punched = _gap_take(target, SCENARIOS["left_arm"], target.n_frames // 2, int(round(seconds * target.rate)))
            cold, warm = _timed_fill(punched, prior, args)
            cells.append(f"{warm:.3f} ({cold:.2f})")
        print(f"| {prior.n_frames} | " + " | ".join(cells) + " |")


def _prefix(prior, frames: int):
    """The first ``frames`` frames of a prior (whole clips, the last one cut)."""
    from ..prior import Prior

    clips = prior.clips[prior.clips < frames]
    clips = np.concatenate([clips, [frames]]).astype(np.int64)
    return Prior(prior.labels, prior.positions[:frames], clips, prior.rates[:len(clips) - 1], [], prior.levels)
