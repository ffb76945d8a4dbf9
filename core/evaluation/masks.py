"""Real occlusion masks laid by label over complete takes: filled and scored at the masked samples."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from ..fill import fill
from ..gaps import find_gaps
from ..take import Take
from .common import USES_PRIOR, BesideCheckout, Cell, check_methods, leave_one_out_priors, score_mask, take_name

MASK_FOLDER = BesideCheckout("../shared/data/real_gaps")
DEFAULT_MASKS = ("squat.c3d", "nick_freeform_001.c3d")


def mask_by_label(path: str | Path) -> tuple[dict[str, np.ndarray], float]:
    """Per label, the missing-sample mask (frames,) of a real take, and its rate."""
    from ..c3d_io import read_c3d

    take = read_c3d(str(path))
    missing = take.missing
    return {label: missing[:, j] for j, label in enumerate(take.labels)}, take.rate


def lay_mask(take: Take, mask: Mapping[str, np.ndarray]) -> Take:
    """The first frames of ``take`` (as many as the mask has) with the mask's missing samples
    removed from the markers of the same label (other markers untouched)."""
    frames = len(next(iter(mask.values())))
    if take.n_frames < frames:
        raise ValueError(f"take of {take.n_frames} frames is shorter than the {frames}-frame mask")
    positions = take.positions[:frames].copy()
    for j, label in enumerate(take.labels):
        if label in mask:
            positions[mask[label], j] = np.nan
    return take.with_positions(positions)


def fit_mask(mask: Mapping[str, np.ndarray], frames: int) -> dict[str, np.ndarray]:
    """The mask cropped to ``frames``, or tiled (repeated end to end) when shorter."""
    return {label: np.resize(m, frames) for label, m in mask.items()}


def masked(take: Take, mask: Mapping[str, np.ndarray]) -> tuple[Take, np.ndarray]:
    """The whole take with ``mask`` (cropped or tiled to its length) laid by label, and the removed
    samples: masked there and observed in the take (the only ones scored)."""
    gapped = lay_mask(take, fit_mask(mask, take.n_frames))
    return gapped, gapped.missing & ~take.missing


def evaluate_masks(takes: Sequence[Take], masks: Mapping[str, Mapping[str, np.ndarray]], methods: Sequence[str],
                   build_prior: Callable | None = None, progress: Callable[[str], None] | None = None,
                   tested: Sequence[int] | None = None, **options) -> dict:
    """Each named mask laid over each tested take (``masked``), filled by every method, scored at the
    removed samples; priors leave the tested take out. Cells pool (method, mask) over the takes.

    Methods leave different samples unfilled, so each cell also has ``common_mean_cm``: the mean
    error over the removed samples that every method filled (the same samples for all methods)."""
    check_methods(methods)
    began = time.perf_counter()
    tested = list(range(len(takes))) if tested is None else sorted(set(tested))
    priors, prior_seconds = [None] * len(takes), []
    if any(m in USES_PRIOR for m in methods) and len(takes) > 1:
        priors, prior_seconds = leave_one_out_priors(takes, build_prior, progress, tested)
    cells = {(m, name): Cell([]) for m in methods for name in masks}
    common: dict[tuple[str, str], list[np.ndarray]] = {key: [] for key in cells}
    for t in tested:
        take = takes[t]
        for name, mask in masks.items():
            gapped, removed = masked(take, mask)
            gaps = find_gaps(removed)
            every: dict[str, np.ndarray] = {}
            for method in methods:
                tic = time.perf_counter()
                result = fill(gapped, gaps=gaps, method=method,
                              prior=priors[t] if method in USES_PRIOR else None, **options)
                seconds = time.perf_counter() - tic
                errors, failures, changed = score_mask(take, gapped, removed, result.positions)
                cells[(method, name)].add(errors, failures, changed, seconds, removed.sum() / take.rate)
                every[method] = np.linalg.norm(result.positions[removed] - take.positions[removed], axis=1)
            shared = np.all([np.isfinite(e) for e in every.values()], axis=0)
            for method, e in every.items():
                common[(method, name)].append(e[shared])
            if progress:
                progress(f"{take_name(take, t)} + {name}: {int(removed.sum())} samples in {len(gaps)} gaps "
                         f"({time.perf_counter() - began:.0f} s)")
    return {
        "config": {"methods": list(methods), "masks": list(masks), "rate": takes[tested[0]].rate if tested else None,
                   "options": {k: repr(v) for k, v in options.items()}},
        "takes": [{"name": take_name(tk, i), "frames": tk.n_frames, "tested": i in tested} for i, tk in enumerate(takes)],
        "prior_build_seconds": prior_seconds,
        "cells": [{"method": m, "mask": n, **cell.summary(), **_common_summary(common[(m, n)])}
                  for (m, n), cell in cells.items()],
        "seconds": time.perf_counter() - began,
    }


def _common_summary(errors: list[np.ndarray]) -> dict:
    errors = np.concatenate(errors) if errors else np.zeros(0)
    return {"common_mean_cm": float(errors.mean() / 10.0) if errors.size else None,
            "common_p95_cm": float(np.percentile(errors, 95) / 10.0) if errors.size else None,
            "common_samples": int(errors.size)}
