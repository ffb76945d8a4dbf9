"""Limb quality variants of the data-driven fill (docs/evaluation.md#limb-quality), measured on the evaluation protocols.

    .venv/bin/python scripts/limb_quality.py c3d41 --rate 30 --quick --variants default,ridge
    .venv/bin/python scripts/limb_quality.py masks --variants default,ridge
    .venv/bin/python scripts/limb_quality.py gait --variants default,ridge

Each variant runs ``datadriven`` and ``auto`` with its options, its data-driven variant
(``datadriven_variants.variant``: align, pose_model) and its prior builder on the same
placements as ``python -m core evaluate`` (same seeds, takes and ``--quick`` choice). The baselines
(spline, pca, the paper's plain configuration of datadriven; rigid on gait) run once per protocol
and are cached in ``out/limbs/``. Ratios are of mean errors against the best baseline of each
(scenario, length) cell; "pooled" is Σ n·mean / Σ n·best over the cells, n the samples the
variant filled.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from datadriven_variants import variant as dd_variant  # noqa: E402

from core import evaluation as ev  # noqa: E402
from core.markerset import mirror_label  # noqa: E402
from core.prior import build_prior  # noqa: E402
from core.take import Take  # noqa: E402

# The paper's configuration: these options with its heading alignment (a variant, not an option).
PLAIN = dict(kernel=False, w_smooth=1.0, spread=None, library_penalty=1.0)
PLAIN_VARIANT = dict(align="heading")
VARIANT_KEYS = ("align", "pose_model", "bones", "part")
MASKS = ("../shared/data/real_gaps/squat.c3d", "../shared/data/real_gaps/nick_freeform_001.c3d")
QUICK_TAKES, QUICK_MASK_TAKES, PLACEMENTS = 2, 4, 3


def mirrored(take: Take) -> Take:
    """A left-handed copy: x reflected and left/right labels swapped (as the benchmark prior's)."""
    labels = list(take.labels)
    pos = take.positions[:, [labels.index(_counterpart(n, labels)) for n in labels]] * np.array([-1.0, 1.0, 1.0])
    return Take(labels, pos, take.rate)


def _counterpart(label: str, labels) -> str:
    """``mirror_label`` for CMU41; for other marker sets the L/R-prefixed label that exists."""
    other = mirror_label(label)
    if other == label and label[:1] in ("L", "R"):
        swapped = ("R" if label[0] == "L" else "L") + label[1:]
        other = swapped if swapped in labels else label
    return other


def mirror_prior(takes):
    return build_prior(list(takes) + [mirrored(t) for t in takes])


WINDOW_SECONDS = 0.1


def _stacked(data: np.ndarray, clips: np.ndarray, offset: int) -> np.ndarray:
    """Features of frames j - offset, j, j + offset side by side (clamped to each frame's clip)."""
    j = np.arange(len(data))
    clip = np.searchsorted(clips, j, side="right") - 1
    lo, hi = clips[clip], clips[clip + 1] - 1
    return np.concatenate([data[np.clip(j - offset, lo, hi)], data, data[np.clip(j + offset, lo, hi)]], axis=1)


def window_search(query, options):
    """Measurement-only variant of ``datadriven.search``: the k nearest prior frames by the features
    of the frames WINDOW_SECONDS before, at and after (short windows of visible-marker trajectories)."""
    from scipy.spatial import cKDTree
    from core.methods import datadriven as dd
    from core.normalise import normalise
    from core.search import get_index

    L = len(query.window)
    fcols = [query.labels.index(f) for f in query.features]
    qfeat = normalise(query.window[:, fcols], query.centres, query.rotations).reshape(L, -1)
    found = []
    for src in query.sources:
        index = get_index(src, query.features, query.visible, reduce=None)
        offset = max(1, int(round(WINDOW_SECONDS * src.rates[0])))
        key = ("window tree", query.features, index.nset, offset)
        if key not in src.cache:
            src.cache[key] = cKDTree(_stacked(np.asarray(index.tree.data), src.clips, offset))
        qoff = max(1, int(round(WINDOW_SECONDS * query.rate)))
        qs = _stacked(qfeat, np.array([0, L]), qoff)
        dist, idx = src.cache[key].query(qs, k=min(options.k, src.n_frames))
        dist = dist / np.sqrt(3.0)
        if src is query.library:
            dist = dist * options.library_penalty
        found.append((dist, idx, src, index))
    return dd.merge_sources(found, np.arange(L), options)  # every frame searched


def use_window_search(on: bool) -> None:
    from core.methods import datadriven as dd
    if not hasattr(dd, "_plain_search"):
        dd._plain_search = dd.search
    dd.search = window_search if on else dd._plain_search


CONTINUITY_GAIN = 1.0


def continuity_weights(neighbours, tolerance: int = 1) -> np.ndarray:
    """Neighbour weights times 1 + CONTINUITY_GAIN x (share of the adjacent query frames whose
    neighbours hold this neighbour's continuation: same source, prior frame j ± 1 within tolerance)."""
    L, k = neighbours.weights.shape
    source = np.zeros((L, k), dtype=int)
    frame = np.zeros((L, k), dtype=np.int64)
    for number, pick in enumerate(neighbours.picks):
        source[pick.rows, pick.slots] = number
        frame[pick.rows, pick.slots] = pick.frames
    score = np.zeros((L, k))
    for step in (-1, 1):
        lo, hi = max(0, -step), L - max(0, step)
        a, b = slice(lo, hi), slice(lo + step, hi + step)
        same = source[a][:, :, None] == source[b][:, None, :]
        near = np.abs(frame[a][:, :, None] + step - frame[b][:, None, :]) <= tolerance
        score[a] += 0.5 * (same & near).any(axis=2)
    w = neighbours.weights * (1.0 + CONTINUITY_GAIN * score)
    return w / w.sum(axis=1, keepdims=True)


def use_continuity(on: bool) -> None:
    from dataclasses import replace as _replace
    from core.methods import datadriven as dd
    if not hasattr(dd, "_plain_mean_targets"):
        dd._plain_mean_targets = dd.mean_targets
    plain = dd._plain_mean_targets

    def reweighted(query, neighbours, options, rate):
        return plain(query, _replace(neighbours, weights=continuity_weights(neighbours)), options, rate)

    dd.mean_targets = reweighted if on else plain


VARIANTS = {
    "default": ({}, None),
    "ridge": ({"pose_model": "ridge"}, None),
    "mirror": ({}, mirror_prior),
    "ridge+mirror": ({"pose_model": "ridge"}, mirror_prior),
    "marker": ({"mode": "marker"}, None),
    "ridge+marker": ({"pose_model": "ridge", "mode": "marker"}, None),
    "event": ({"mode": "event"}, None),
    "window": ({}, None),
    "continuity": ({}, None),
    "kinematic": ({"candidates": ("linear", "spline", "rigid", "pca", "datadriven", "kinematic")}, None),
    "pattern": ({"candidates": ("linear", "spline", "rigid", "pca", "datadriven", "pattern")}, None),
    "part1": ({"part": 1}, None),
    "part2": ({"part": 2}, None),
}
AUTO_ONLY = ("mode", "candidates")  # auto's own options; the others go to datadriven too


def _quick(takes, count, shortest=0.0):
    fits = sorted((i for i, t in enumerate(takes) if t.duration >= shortest), key=lambda i: takes[i].duration)
    return sorted(fits[:count] or range(min(count, len(takes))))


def run_protocol(kind: str, args, methods, options: dict, builder):
    """ev.evaluate / evaluate_masks on the protocol ``kind`` with these methods and options."""
    auto_only = {k: v for k, v in options.items() if k in AUTO_ONLY}
    dd = {k: v for k, v in options.items() if k not in (*AUTO_ONLY, *VARIANT_KEYS)}
    out = []
    for method in methods:
        opts = dict(dd, **auto_only) if method == "auto" else (dict(dd) if method == "datadriven" else {})
        chosen = {k: v for k, v in options.items() if k in VARIANT_KEYS and method in ("auto", "datadriven")}
        if method == "plain":
            method, opts, chosen = "datadriven", dict(PLAIN), dict(PLAIN_VARIANT)
        with dd_variant(**chosen):
            res = _one(kind, args, method, opts, builder)
        for cell in res["cells"]:
            cell["method"] = "plain" if opts == PLAIN else cell["method"]
        out.append(res)
    return out


def _one(kind, args, method, opts, builder):
    if kind == "masks":
        masks = {Path(p).name: ev.mask_by_label(p)[0] for p in MASKS}
        takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, 120.0)
        tested = _quick(takes, QUICK_MASK_TAKES) if args.quick else None
        return ev.evaluate_masks(takes, masks, [method], build_prior=builder, tested=tested, **opts)
    if kind == "gait":
        takes, subjects, _ = ev.load_gait(ev.GAIT_FOLDER)
        lengths = list(ev.GAIT_LENGTHS)
        tested = _quick(takes, QUICK_TAKES, max(lengths) + 2 * ev.MARGIN_SECONDS) if args.quick else None
        protocol = ev.Protocol(list(ev.GAIT_LIMBS), lengths, 1 if args.quick else PLACEMENTS, 0,
                               groups=ev.GAIT_LIMBS, tested=tested, subjects=subjects)
        return ev.evaluate(takes, [method], protocol, build_prior=builder, **opts)
    takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, args.rate)
    lengths = list(ev.DEFAULT_LENGTHS)
    tested = _quick(takes, QUICK_TAKES, max(lengths) + 2 * ev.MARGIN_SECONDS) if args.quick else None
    per_take = args.placements or (1 if args.quick else PLACEMENTS)
    protocol = ev.Protocol(list(ev.SCENARIO_NAMES), lengths, per_take, 0, tested=tested)
    return ev.evaluate(takes, [method], protocol, build_prior=builder, **opts)


def cells_of(results) -> dict:
    out = {}
    for res in results:
        for c in res["cells"]:
            key = (c["method"], c.get("scenario", c.get("mask")), c.get("length"))
            out[key] = dict(c, seconds_total=res["seconds"])
    return out


def ratios(cells: dict, method: str, kind: str) -> dict:
    """Per-cell and pooled ratios of ``method`` against the protocol's baselines."""
    if kind == "masks":
        groups = {"masks": ([k for k in cells if k[0] == method], ("pca",))}
    else:
        base = ("spline", "pca", "rigid") if kind == "gait" else ("spline", "pca", "plain")
        limb = [k for k in cells if k[0] == method and k[1] != "single" and (kind == "gait" or k[2] >= 1.0)]
        groups = {"limbs": (limb, base)}
        if kind != "gait":
            groups["single"] = ([k for k in cells if k[0] == method and k[1] == "single"], ("pca",))
    out = {}
    for name, (keys, base) in groups.items():
        num = den = 0.0
        per = []
        for key in keys:
            c = cells[key]
            best = min((cells[(b,) + key[1:]]["mean_cm"] for b in base
                        if (b,) + key[1:] in cells and cells[(b,) + key[1:]]["mean_cm"] is not None), default=None)
            if c["mean_cm"] is None or best is None:
                continue
            n = c["removed_samples"] - c["failures"]
            num += n * c["mean_cm"]
            den += n * best
            per.append(c["mean_cm"] / best)
        out[name] = {"pooled": num / den if den else None, "median": float(np.median(per)) if per else None,
                     "max": max(per) if per else None, "cells": len(per)}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("c3d41", "masks", "gait"))
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--placements", type=int, default=None)
    parser.add_argument("--variants", default="default,ridge")
    parser.add_argument("--methods", default="datadriven,auto")
    args = parser.parse_args()
    rate = {"c3d41": f"_{args.rate:g}", "masks": "_120", "gait": "_100"}[args.kind]
    tag = f"{args.kind}{rate}{'_quick' if args.quick else ''}{'_p' + str(args.placements) if args.placements else ''}"
    folder = Path("out/limbs")
    folder.mkdir(parents=True, exist_ok=True)
    base_file = folder / f"baselines_{tag}.json"
    base_methods = {"c3d41": ["spline", "pca", "plain"], "masks": ["pca"], "gait": ["spline", "pca", "rigid"]}[args.kind]
    if base_file.exists():
        baselines = json.loads(base_file.read_text())
    else:
        began = time.perf_counter()
        baselines = run_protocol(args.kind, args, base_methods, {}, None)
        base_file.write_text(json.dumps(baselines))
        print(f"baselines {time.perf_counter() - began:.0f} s", file=sys.stderr, flush=True)
    for variant in args.variants.split(","):
        options, builder = VARIANTS[variant]
        use_window_search(variant == "window")
        use_continuity(variant == "continuity")
        began = time.perf_counter()
        results = run_protocol(args.kind, args, args.methods.split(","), options, builder)
        (folder / f"{variant}_{tag}.json").write_text(json.dumps(results))
        cells = cells_of(baselines + results)
        for method in args.methods.split(","):
            seconds = sum(c["fill_seconds"] for k, c in cells.items() if k[0] == method)
            gap = sum(c["gap_seconds"] for k, c in cells.items() if k[0] == method)
            print(f"{tag} {variant:14s} {method:10s} {json.dumps(ratios(cells, method, args.kind))} "
                  f"fill {1000 * seconds / max(gap, 1e-9):.1f} ms/gap-s", flush=True)
        print(f"  ({time.perf_counter() - began:.0f} s)", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
