"""What the evaluation protocols share: the takes (read, restricted, resampled), the data folders
beside the checkout, the method order, per-cell scores and leave-one-out priors."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..errors import C3DError, MarkerSetError
from ..fill import METHODS
from ..markerset import CMU41
from ..take import Take

# The checkout's root: the default data folders sit beside it (``../shared/data``), wherever the
# command runs from.
CHECKOUT = Path(__file__).resolve().parents[2]


class BesideCheckout(str):
    """A folder name relative to the checkout's root, not the working directory (``data_path``)."""


DEFAULT_FOLDER = BesideCheckout("../shared/data/c3d41")
DEFAULT_RATE = 30.0

# Methods that take a prior database; they get every other take (leave-one-take-out).
USES_PRIOR = frozenset({"datadriven", "auto"})
# Table order; methods registered later follow alphabetically.
METHOD_ORDER = ("linear", "spline", "rigid", "pca", "datadriven", "auto")


def ordered_methods(names: Sequence[str] | None = None) -> list[str]:
    """Registered methods (or ``names``) in table order."""
    names = list(METHODS) if names is None else list(names)
    known = [m for m in METHOD_ORDER if m in names]
    return known + sorted(m for m in names if m not in METHOD_ORDER)


def data_path(folder: str | Path, flag: str = "--data") -> Path:
    """The folder as a path: a ``BesideCheckout`` name resolved against the checkout; OSError naming
    ``flag`` when it is not a folder."""
    path = (CHECKOUT / folder).resolve() if isinstance(folder, BesideCheckout) else Path(folder)
    if path.is_dir():
        return path
    if isinstance(folder, BesideCheckout):
        raise OSError(f"{path}: no such folder (the default data folder, {folder} beside the checkout; "
                      f"point {flag} at a folder of C3D files)")
    raise OSError(f"{path}: no such folder (point {flag} at a folder of C3D files)")


def restrict(take: Take, labels: Sequence[str] = CMU41) -> Take:
    """The take with exactly ``labels`` in that order (selected by name); MarkerSetError if absent."""
    absent = [name for name in labels if name not in take.labels]
    if absent:
        raise MarkerSetError(f"{take.source_path or 'take'}: lacks {len(absent)} of the {len(labels)} "
                             f"markers ({', '.join(absent[:5])}{', ...' if len(absent) > 5 else ''})")
    index = take.indices(labels)
    original = [take.original_labels[i] for i in index]
    return Take(labels=list(labels), positions=take.positions[:, index], rate=take.rate,
                first_frame=take.first_frame, units=take.units, original_labels=original,
                unlabelled=take.unlabelled[index].copy(), source_path=take.source_path)


def resample(take: Take, rate: float) -> Take:
    """The take at ``rate`` Hz.

    When the source rate is an integer multiple of ``rate`` (120 -> 30 Hz) this keeps every k-th
    sample (no filtering, so observed values stay real measurements); otherwise it interpolates
    linearly between the two neighbouring samples (NaN when either is missing).
    """
    if rate <= 0:
        raise ValueError(f"rate must be positive, got {rate:g}")
    if np.isclose(rate, take.rate):
        return take
    ratio = take.rate / rate
    if abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1:
        positions = take.positions[::int(round(ratio))]
    else:
        times = np.arange(0.0, (take.n_frames - 1) / take.rate + 1e-12, 1.0 / rate)
        where = times * take.rate
        below = np.minimum(np.floor(where).astype(int), take.n_frames - 1)
        above = np.minimum(below + 1, take.n_frames - 1)
        frac = (where - below)[:, None, None]
        exact = np.isclose(frac, 0.0)
        # On an exact sample keep it (and its NaN-ness) without mixing in the next one.
        mixed = (1.0 - frac) * take.positions[below] + frac * take.positions[above]
        positions = np.where(exact, take.positions[below], mixed)
    out = take.with_positions(np.ascontiguousarray(positions))
    out.rate = float(rate)
    return out


def resample_note(source_rate: float, rate: float) -> str:
    """How ``resample`` goes from ``source_rate`` to ``rate``, for help texts and reports."""
    if np.isclose(source_rate, rate):
        return f"{rate:g} Hz, no resampling"
    ratio = source_rate / rate
    if abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1:
        return f"{source_rate:g} -> {rate:g} Hz by keeping every {int(round(ratio))}th sample"
    return f"{source_rate:g} -> {rate:g} Hz by linear interpolation"


def load_takes(folder: str | Path, rate: float = DEFAULT_RATE,
               labels: Sequence[str] = CMU41) -> tuple[list[Take], list[str], list[str]]:
    """Every C3D file of ``folder`` restricted to ``labels`` and resampled to ``rate``.

    Returns the takes (sorted by file name), one message per file that was skipped, and how each
    source rate was resampled (``resample_note``).
    """
    from ..c3d_io import read_c3d

    folder = data_path(folder)
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".c3d")
    if not files:
        raise OSError(f"{folder}: no C3D files")
    takes, skipped, notes = [], [], []
    for path in files:
        try:
            take = restrict(read_c3d(path), labels)
        except (C3DError, MarkerSetError) as error:
            skipped.append(f"{path.name}: skipped ({error})")
            continue
        note = resample_note(take.rate, rate)
        if note not in notes:
            notes.append(note)
        takes.append(resample(take, rate))
    return takes, skipped, notes


def take_name(take: Take, index: int = 0) -> str:
    return Path(take.source_path).stem if take.source_path else f"take{index}"


@dataclass
class Cell:
    """Accumulated results of one (method, scenario, length)."""

    errors: list  # arrays of per-sample errors in mm (filled removed samples)
    seconds: float = 0.0
    gap_seconds: float = 0.0
    placements: int = 0
    removed: int = 0
    failures: int = 0
    changed_observed: int = 0

    def add(self, errors: np.ndarray, failures: int, changed: int, seconds: float, gap_seconds: float) -> None:
        """Pool one fill's scores (``score`` / ``score_mask``) and its time."""
        self.errors.append(errors)
        self.seconds += seconds
        self.gap_seconds += gap_seconds
        self.placements += 1
        self.removed += errors.size + failures
        self.failures += failures
        self.changed_observed += changed

    def summary(self) -> dict:
        errors = np.concatenate(self.errors) if self.errors else np.zeros(0)
        return {
            "mean_cm": float(errors.mean() / 10.0) if errors.size else None,
            "p95_cm": float(np.percentile(errors, 95) / 10.0) if errors.size else None,
            "ms_per_gap_second": 1000.0 * self.seconds / self.gap_seconds if self.gap_seconds else None,
            "fill_seconds": self.seconds,
            "gap_seconds": self.gap_seconds,
            "placements": self.placements,
            "removed_samples": self.removed,
            "failures": self.failures,
            "changed_observed": self.changed_observed,
        }


def score_mask(truth: Take, punched: Take, removed: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, int, int]:
    """``score`` for any (frames, markers) mask of removed samples (all observed in ``truth``)."""
    got = positions[removed]
    done = np.isfinite(got).all(axis=1)
    errors = np.linalg.norm(got[done] - truth.positions[removed][done], axis=1)
    same = (positions == punched.positions) | (np.isnan(positions) & np.isnan(punched.positions))
    changed = int((~same.all(axis=2) & ~removed).sum())
    return errors, int((~done).sum()), changed


def leave_one_out_priors(takes: Sequence[Take], build_prior: Callable | None = None,
                         progress: Callable[[str], None] | None = None,
                         tested: Sequence[int] | None = None,
                         subjects: Sequence[str] | None = None) -> tuple[list, list[float]]:
    """For each take (or each index in ``tested``; None for the others), a prior built from every
    other take (with ``subjects``, one name per take: every take of another subject); and the build
    time of each (s)."""
    if build_prior is None:
        from ..prior import build_prior
    priors, seconds = [None] * len(takes), []
    for t, take in enumerate(takes):
        if tested is not None and t not in tested:
            continue
        others = [other for o, other in enumerate(takes)
                  if (o != t if subjects is None else subjects[o] != subjects[t])]
        began = time.perf_counter()
        priors[t] = build_prior(others)
        seconds.append(time.perf_counter() - began)
        if progress:
            progress(f"prior without {take_name(take, t)}: {sum(o.n_frames for o in others)} frames, "
                     f"{seconds[-1]:.2f} s")
    return priors, seconds


def check_methods(methods: Sequence[str]) -> None:
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown fill method(s) {', '.join(unknown)}; known: {', '.join(ordered_methods())}")
    list(METHODS.values())  # every method imported now, not in the first timed fill (auto runs them all)
