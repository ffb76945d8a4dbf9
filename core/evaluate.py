"""The evaluation protocol (docs/design.md#evaluation-protocol): remove known samples from real takes, fill them, compare.

Takes are read from a folder, restricted to the CMU41 markers and resampled (30 Hz by default, as in
the paper). For every scenario (one marker, or a body part) and gap length, seeded placements with at
least ``MARGIN_SECONDS`` of observed data of the removed markers on each side are punched into each
take and filled by every method. Methods that use a prior get the other takes (leave-one-take-out),
built once per tested take; the data-driven method adds the tested take's own complete frames
(outside the gap) itself, by default. Metrics pool every removed sample of a (method, scenario, length) cell:
mean and 95th percentile of the Euclidean error in cm, fill time per second of gap, failures (removed
samples left unfilled) and observed samples a method changed (must be 0).
"""
from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from .arrays import window_starts
from .errors import C3DError, MarkerSetError
from .fill import METHODS, fill
from .gaps import Gap, find_gaps
from .markerset import CMU41, SCENARIOS
from .take import Take

DEFAULT_FOLDER = "../shared/data/c3d41"
DEFAULT_RATE = 30.0
DEFAULT_LENGTHS = (0.5, 1.0, 2.0, 4.0)
SCENARIO_NAMES = ("single",) + tuple(SCENARIOS)
MARGIN_SECONDS = 0.5
# Methods that take a prior database; they get every other take (leave-one-take-out).
USES_PRIOR = frozenset({"datadriven", "auto"})
# Table order; methods registered later follow alphabetically.
METHOD_ORDER = ("linear", "spline", "rigid", "pca", "datadriven", "auto")


def ordered_methods(names: Sequence[str] | None = None) -> list[str]:
    """Registered methods (or ``names``) in table order."""
    names = list(METHODS) if names is None else list(names)
    known = [m for m in METHOD_ORDER if m in names]
    return known + sorted(m for m in names if m not in METHOD_ORDER)


# --- takes --------------------------------------------------------------------------------------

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
    from .c3d_io import read_c3d

    folder = Path(folder)
    if not folder.is_dir():
        raise OSError(f"{folder}: no such folder (point --data at a folder of C3D files)")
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


# --- placements ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Placement:
    """Samples [start, stop) of ``markers`` removed from take number ``take``."""

    take: int
    scenario: str
    length: float  # seconds
    start: int
    stop: int
    markers: tuple[int, ...]


def valid_starts(observed: np.ndarray, n_samples: int, margin: int) -> np.ndarray:
    """Starts ``a`` such that ``observed`` (frames,) is True on [a - margin, a + n_samples + margin)."""
    return window_starts(observed, n_samples + 2 * margin) + margin


def spread_choice(starts: np.ndarray, count: int, rng: np.random.Generator) -> list[int]:
    """Up to ``count`` distinct starts, one drawn at random from each of ``count`` equal strata,
    so that placements cover the whole take instead of clustering."""
    if starts.size == 0:
        return []
    count = min(count, starts.size)
    strata = np.array_split(starts, count)
    return sorted(int(rng.choice(s)) for s in strata)


def make_placements(takes: Sequence[Take], scenarios: Sequence[str] = SCENARIO_NAMES,
                    lengths: Sequence[float] = DEFAULT_LENGTHS, per_take: int = 4, seed: int = 0,
                    margin_seconds: float = MARGIN_SECONDS,
                    groups: Mapping[str, Sequence[str]] = SCENARIOS) -> tuple[list[Placement], list[str]]:
    """Seeded placements for every take, scenario and length, and a message per skipped combination.

    Scenarios are "single" (one marker) or a name of ``groups`` (marker labels removed together;
    default the CMU41 body parts).

    Each (take, scenario, length) draws from its own generator seeded by (seed, take name,
    scenario, length), so a cell's placements do not depend on which other takes, scenarios or
    lengths are run.
    """
    placements, skipped = [], []
    missed: dict[tuple[int, float], list[str]] = {}
    for t, take in enumerate(takes):
        observed = ~take.missing
        for scenario in scenarios:
            if scenario != "single" and scenario not in groups:
                raise ValueError(f"unknown scenario {scenario!r}; known: single, {', '.join(groups)}")
            for length in lengths:
                n = int(round(length * take.rate))
                margin = int(np.ceil(margin_seconds * take.rate))
                key = [seed, zlib.crc32(take_name(take, t).encode()), _scenario_key(scenario),
                       int(round(length * 1000))]
                rng = np.random.default_rng(key)
                found = []
                if scenario == "single":
                    # One marker per placement; each placement draws its marker, then a start in
                    # its own stratum of that marker's valid starts.
                    for k in range(per_take):
                        marker = int(rng.integers(take.n_markers))
                        starts = valid_starts(observed[:, marker], n, margin)
                        if starts.size == 0:
                            continue
                        stratum = np.array_split(starts, per_take)[k] if starts.size >= per_take else starts
                        a = int(rng.choice(stratum))
                        found.append(Placement(t, scenario, float(length), a, a + n, (marker,)))
                else:
                    markers = tuple(take.indices(groups[scenario]))
                    starts = valid_starts(observed[:, list(markers)].all(axis=1), n, margin)
                    found = [Placement(t, scenario, float(length), a, a + n, markers)
                             for a in spread_choice(starts, per_take, rng)]
                if not found:
                    missed.setdefault((t, float(length)), []).append(scenario)
                placements.extend(found)
    for (t, length), names in missed.items():
        what = "every scenario" if len(names) == len(scenarios) else ", ".join(names)
        skipped.append(f"{take_name(takes[t], t)} ({takes[t].duration:.1f} s): {length:g} s gaps skipped for "
                       f"{what} (needs {length + 2 * margin_seconds:g} s of observed data)")
    return placements, skipped


def _scenario_key(scenario: str) -> int:
    """Seed component of a scenario: its index for the CMU41 scenarios (as before), else a hash."""
    return SCENARIO_NAMES.index(scenario) if scenario in SCENARIO_NAMES else zlib.crc32(scenario.encode())


def punch(take: Take, placement: Placement) -> tuple[Take, list[Gap]]:
    """The take with the placement's samples removed, and the gaps to fill (only those)."""
    positions = take.positions.copy()
    mask = np.zeros(take.missing.shape, dtype=bool)
    mask[placement.start:placement.stop, list(placement.markers)] = True
    positions[mask] = np.nan
    return take.with_positions(positions), find_gaps(mask)


# --- running ------------------------------------------------------------------------------------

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


def score(truth: Take, punched: Take, placement: Placement, positions: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Errors (mm) at the removed samples that got a value, the count left unfilled, and the count of
    other samples that differ from the input (observed ones must be bit-identical, others stay NaN)."""
    removed = np.zeros(positions.shape[:2], dtype=bool)
    removed[placement.start:placement.stop, list(placement.markers)] = True
    return score_mask(truth, punched, removed, positions)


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
        from .prior import build_prior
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


@dataclass(frozen=True)
class Protocol:
    """What one evaluation run removes, from which takes, and how its priors are made.

    scenarios, lengths, per_take, seed, groups: the placements (``make_placements``).
    tested: indices of the takes to test (None: all); every take still serves in the priors of the
        others (``--quick`` tests a few takes against priors of all the rest).
    subjects: one name per take; priors then leave out every take of the tested take's subject.
    prior_methods: the methods that get a prior.
    """

    scenarios: tuple[str, ...] = SCENARIO_NAMES
    lengths: tuple[float, ...] = DEFAULT_LENGTHS
    per_take: int = 4
    seed: int = 0
    groups: Mapping[str, Sequence[str]] = field(default_factory=lambda: SCENARIOS)
    tested: tuple[int, ...] | None = None
    subjects: tuple[str, ...] | None = None
    prior_methods: frozenset[str] = USES_PRIOR

    def __post_init__(self) -> None:
        for name in ("scenarios", "lengths", "tested", "subjects"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, tuple):
                object.__setattr__(self, name, tuple(value))
        object.__setattr__(self, "prior_methods", frozenset(self.prior_methods))
        if self.per_take < 1:
            raise ValueError(f"placements per take must be at least 1, got {self.per_take!r}")


def evaluate(takes: Sequence[Take], methods: Sequence[str], protocol: Protocol = Protocol(),
             build_prior: Callable | None = None, progress: Callable[[str], None] | None = None,
             **options) -> dict:
    """Run the protocol; returns a JSON-ready dict (``cells``, ``placements``, ``skipped``, timings).

    build_prior: ``build_prior(takes) -> prior`` for the protocol's ``prior_methods`` (default
        ``core.prior.build_prior``); called once per tested take with every other take, and the
        result reused for all its placements (so search structures cached in it are reused too).
    options: passed to every ``fill`` call.
    """
    _check_methods(methods)
    began = time.perf_counter()
    p = protocol
    tested = list(range(len(takes))) if p.tested is None else sorted(set(p.tested))
    placements, skipped = make_placements(takes, p.scenarios, p.lengths, p.per_take, p.seed, groups=p.groups)
    placements = [pl for pl in placements if pl.take in tested]
    skipped = [s for s in skipped if any(s.startswith(take_name(takes[t], t) + " (") for t in tested)]
    priors, prior_seconds = [None] * len(takes), []
    if any(m in p.prior_methods for m in methods) and len(takes) > 1:
        priors, prior_seconds = leave_one_out_priors(takes, build_prior, progress, tested, p.subjects)
    cells = {(m, s, float(l)): Cell([]) for m in methods for s in p.scenarios for l in p.lengths}
    records = []
    for t in tested:
        mine = [pl for pl in placements if pl.take == t]
        given = {m: priors[t] if m in p.prior_methods else None for m in methods}
        records.extend(_run_placement(takes[t], t, placement, given, cells, options) for placement in mine)
        if progress:
            progress(f"{take_name(takes[t], t)}: {len(mine)} placements done ({time.perf_counter() - began:.0f} s)")
    rates = sorted({t.rate for t in takes})
    return {
        "config": {"methods": list(methods), "scenarios": list(p.scenarios), "lengths": [float(l) for l in p.lengths],
                   "placements_per_take": p.per_take, "seed": p.seed, "rate": rates[0] if len(rates) == 1 else rates,
                   "margin_seconds": MARGIN_SECONDS, "options": {k: repr(v) for k, v in options.items()}},
        "takes": [{"name": take_name(tk, i), "frames": tk.n_frames, "seconds": round(tk.duration, 3),
                   "tested": i in tested} for i, tk in enumerate(takes)],
        "skipped": skipped,
        "prior_build_seconds": prior_seconds,
        "cells": [{"method": m, "scenario": s, "length": l, **cell.summary()} for (m, s, l), cell in cells.items()],
        "placements": records,
        "seconds": time.perf_counter() - began,
    }


def _check_methods(methods: Sequence[str]) -> None:
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown fill method(s) {', '.join(unknown)}; known: {', '.join(ordered_methods())}")
    list(METHODS.values())  # every method imported now, not in the first timed fill (auto runs them all)


def _run_placement(take: Take, index: int, placement: Placement, priors: Mapping[str, object],
                   cells: dict, options: dict) -> dict:
    """Fill one placement with every method of ``priors`` (method -> its prior or None), add the
    scores to ``cells``; the placement's record."""
    punched, gaps = punch(take, placement)
    record = {"take": take_name(take, index), "scenario": placement.scenario, "length": placement.length,
              "start": placement.start, "stop": placement.stop,
              "markers": [take.labels[m] for m in placement.markers], "mean_cm": {}, "methods": {}}
    for method, prior in priors.items():
        tic = time.perf_counter()
        result = fill(punched, gaps=gaps, method=method, prior=prior, **options)
        seconds = time.perf_counter() - tic
        errors, failures, changed = score(take, punched, placement, result.positions)
        cells[(method, placement.scenario, placement.length)].add(
            errors, failures, changed, seconds, (placement.stop - placement.start) / take.rate)
        record["mean_cm"][method] = float(errors.mean() / 10.0) if errors.size else None
        chosen = sorted({r.method for r in result.reports})
        if chosen != [method]:
            record["methods"][method] = chosen
    return record


# --- reporting ----------------------------------------------------------------------------------

def _cell_text(cell: dict) -> str:
    if cell["mean_cm"] is None:
        return "—" if not cell["failures"] else "failed"
    text = f"{cell['mean_cm']:.2f} ({cell['p95_cm']:.1f})"
    if cell["failures"]:
        text += f" ⚠{cell['failures']}"
    return text


def markdown_table(results: dict) -> str:
    """Rows scenario × method, columns gap lengths: mean error in cm with the p95 in brackets.

    A ⚠n after a cell counts removed samples the method left unfilled (excluded from the errors).
    """
    lengths = results["config"]["lengths"]
    by_key = {(c["method"], c["scenario"], c["length"]): c for c in results["cells"]}
    header = "| scenario | method | " + " | ".join(f"{l:g} s" for l in lengths) + " |"
    lines = [header, "|" + "---|" * (2 + len(lengths))]
    for scenario in results["config"]["scenarios"]:
        for method in results["config"]["methods"]:
            cells = [by_key[(method, scenario, float(l))] for l in lengths]
            lines.append(f"| {scenario} | {method} | " + " | ".join(_cell_text(c) for c in cells) + " |")
    return "\n".join(lines)


def timing_table(results: dict) -> str:
    """ms of fill time per second of gap, per method and gap length (all scenarios pooled)."""
    lengths = results["config"]["lengths"]
    lines = ["| method | " + " | ".join(f"{l:g} s" for l in lengths) + " | failures | observed changed |",
             "|" + "---|" * (3 + len(lengths))]
    for method in results["config"]["methods"]:
        row, failures, changed = [], 0, 0
        for l in lengths:
            cells = [c for c in results["cells"] if c["method"] == method and c["length"] == float(l)]
            seconds = sum(c["fill_seconds"] for c in cells)
            gap_seconds = sum(c["gap_seconds"] for c in cells)
            row.append(f"{1000.0 * seconds / gap_seconds:.1f}" if gap_seconds else "—")
            failures += sum(c["failures"] for c in cells)
            changed += sum(c["changed_observed"] for c in cells)
        lines.append(f"| {method} | " + " | ".join(row) + f" | {failures} | {changed} |")
    return "\n".join(lines)


# --- plausibility on real takes -----------------------------------------------------------------

RIGID_STD_MM = 5.0  # the yardstick's rigid pairs: distance std at most this where both are seen
SHORT_GAP_SECONDS = 2.0
REAL_GAPS_FOLDER = "../shared/data/real_gaps"


def plausibility(take: Take, positions: np.ndarray, filled: np.ndarray) -> dict:
    """Plausibility of a fill of a real take (no ground truth).

    Rigid pairs: labelled marker pairs whose distance varies by at most ``RIGID_STD_MM`` where both are
    observed in ``take``. Deviation: |distance - its observed mean| at every frame where one of the
    pair is filled and both have a value. Returns the 95th percentile and maximum of the deviations
    (mm), and the share (%) of missing samples filled, overall and in interior gaps of at most
    ``SHORT_GAP_SECONDS``.
    """
    from .segments import find_segments, pair_distances

    rigid = find_segments(take, RIGID_STD_MM, RIGID_STD_MM)
    d = pair_distances(positions, rigid.pairs)
    touched = filled[:, rigid.pairs[:, 0]] | filled[:, rigid.pairs[:, 1]]
    deviation = np.abs(d - rigid.mean)[touched & np.isfinite(d)]
    missing = take.missing
    short = np.zeros(missing.shape, dtype=bool)
    for gap in find_gaps(missing):
        if not gap.is_edge and gap.length <= SHORT_GAP_SECONDS * take.rate:
            short[gap.start:gap.stop, gap.marker] = True
    share = lambda mask: float(100.0 * filled[mask].mean()) if mask.any() else None  # noqa: E731
    return {
        "p95_deviation_mm": float(np.percentile(deviation, 95)) if deviation.size else None,
        "max_deviation_mm": float(deviation.max()) if deviation.size else None,
        "checked_samples": int(deviation.size),
        "filled_percent": share(missing),
        "short_interior_filled_percent": share(short),
        "missing_samples": int(missing.sum()),
        "short_interior_samples": int(short.sum()),
    }


def evaluate_real(paths: Sequence[str | Path], methods: Sequence[str],
                  progress: Callable[[str], None] | None = None, **options) -> dict:
    """``plausibility`` of every method's fill (no prior, default options) on every take of ``paths``."""
    from .c3d_io import read_c3d

    rows = []
    for path in paths:
        take = read_c3d(str(path))
        for method in methods:
            began = time.perf_counter()
            result = fill(take, method=method, **options)
            seconds = time.perf_counter() - began
            row = {"file": Path(path).name, "method": method, "seconds": seconds,
                   "low_confidence_gaps": sum(bool(r.info.get("low_confidence")) for r in result.reports),
                   **plausibility(take, result.positions, result.filled)}
            rows.append(row)
            if progress:
                progress(f"{row['file']} {method}: p95 {row['p95_deviation_mm']} mm, filled "
                         f"{row['filled_percent']} %, short interior {row['short_interior_filled_percent']} % "
                         f"({seconds:.1f} s)")
    return {"rows": rows, "rigid_std_mm": RIGID_STD_MM, "short_gap_seconds": SHORT_GAP_SECONDS}


def plausibility_table(results: dict) -> str:
    """Rows file × method: p95 rigid-pair deviation of the filled samples (mm), share of missing
    samples filled (%), overall and in interior gaps ≤ 2 s, and the fill time."""
    fmt = lambda v, spec: "—" if v is None else format(v, spec)  # noqa: E731
    lines = ["| file | method | p95 deviation mm | filled % | interior ≤ 2 s filled % | seconds |",
             "|---|---|---|---|---|---|"]
    for r in results["rows"]:
        lines.append(f"| {r['file']} | {r['method']} | {fmt(r['p95_deviation_mm'], '.1f')} | "
                     f"{fmt(r['filled_percent'], '.1f')} | {fmt(r['short_interior_filled_percent'], '.1f')} | "
                     f"{r['seconds']:.1f} |")
    return "\n".join(lines)


# --- real occlusion masks -----------------------------------------------------------------------

MASK_FOLDER = "../shared/data/real_gaps"
DEFAULT_MASKS = ("squat.c3d", "nick_freeform_001.c3d")


def mask_by_label(path: str | Path) -> tuple[dict[str, np.ndarray], float]:
    """Per label, the missing-sample mask (frames,) of a real take, and its rate."""
    from .c3d_io import read_c3d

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
    _check_methods(methods)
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


def mask_table(results: dict) -> str:
    """Rows mask × method: mean error in cm (p95) over what the method filled and over the samples
    every method filled, share of removed samples filled, ms per marker-gap-second."""
    lines = ["| mask | method | mean cm (p95) | on samples all filled: mean cm (p95) | filled % "
             "| ms per marker-gap-second | observed changed |",
             "|---|---|---|---|---|---|---|"]
    for c in results["cells"]:
        filled = 100.0 * (1 - c["failures"] / c["removed_samples"]) if c["removed_samples"] else None
        error = "—" if c["mean_cm"] is None else f"{c['mean_cm']:.2f} ({c['p95_cm']:.1f})"
        shared = "—" if c["common_mean_cm"] is None else f"{c['common_mean_cm']:.2f} ({c['common_p95_cm']:.1f})"
        lines.append(f"| {Path(c['mask']).stem} | {c['method']} | {error} | {shared} | "
                     f"{'—' if filled is None else format(filled, '.1f')} | "
                     f"{c['ms_per_gap_second']:.1f} | {c['changed_observed']} |")
    return "\n".join(lines)


# --- a second marker set: Plug-in-Gait + Oxford foot model (gait_pig) -----------------------------

GAIT_FOLDER = "../shared/data/gait_pig"
GAIT_FIRST_MARKER = "LFHD"  # the labels before it are Plug-in-Gait model outputs (bone origins, axes)
# Model outputs after the markers: the first of them ends the marker run, as do the labels listed
# under POINT:ANGLES / FORCES / MOMENTS / POWERS.
GAIT_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS")
GAIT_FIRST_OUTPUTS = ("CentreOfMass",)
GAIT_STATIC_FRAMES = 300  # static calibrations: exactly 300 frames, or fewer than GAIT_MIN_FRAMES
GAIT_MIN_FRAMES = 100
GAIT_LENGTHS = (0.5, 1.0, 2.0)
GAIT_LIMBS: dict[str, tuple[str, ...]] = {
    "left_leg": ("LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE"),
    "right_leg": ("RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE"),
    "left_arm": ("LELB", "LWRA", "LWRB", "LFIN"),
    "right_arm": ("RELB", "RWRA", "RWRB", "RFIN"),
}
GAIT_METHODS = ("spline", "rigid", "pca", "datadriven", "auto")


def gait_markers(labels: Sequence[str], outputs: Sequence[str] = ()) -> list[str]:
    """The marker labels of a Plug-in-Gait take: from ``GAIT_FIRST_MARKER`` up to the first model
    output (``GAIT_FIRST_OUTPUTS`` or a label in ``outputs``, the POINT:ANGLES... lists)."""
    if GAIT_FIRST_MARKER not in labels:
        return []
    stop = set(GAIT_FIRST_OUTPUTS) | set(outputs)
    markers = []
    for label in labels[list(labels).index(GAIT_FIRST_MARKER):]:
        if label in stop:
            break
        markers.append(label)
    return markers


def _gait_outputs(path: Path) -> list[str]:
    from . import c3d_format as fmt

    c3d = fmt.parse(str(path))
    names = []
    for group in GAIT_OUTPUT_GROUPS:
        param = c3d.param("POINT", group)
        names += [n.strip() for n in param.strings()] if param is not None else []
    return names


def subject_of(path: str | Path) -> str:
    """The subject of a gait_pig file name (``HC002D25.c3d`` -> ``HC002``)."""
    return Path(path).stem[:5]


def load_gait(folder: str | Path = GAIT_FOLDER) -> tuple[list[Take], list[str], list[str]]:
    """The walking trials of ``folder`` restricted to the markers every one of them has (in the
    first trial's order); their subjects; one message per skipped file (static trials, no markers)."""
    from .c3d_io import read_c3d

    folder = Path(folder)
    if not folder.is_dir():
        raise OSError(f"{folder}: no such folder (point --gait at the gait_pig folder)")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".c3d")
    loaded, skipped = [], []
    for path in files:
        take = read_c3d(path)
        if take.n_frames == GAIT_STATIC_FRAMES or take.n_frames < GAIT_MIN_FRAMES:
            skipped.append(f"{path.name}: skipped (static trial, {take.n_frames} frames)")
            continue
        markers = gait_markers(take.labels, _gait_outputs(path))
        if not markers:
            skipped.append(f"{path.name}: skipped (no {GAIT_FIRST_MARKER} label)")
            continue
        loaded.append((path, take, markers))
    if not loaded:
        raise OSError(f"{folder}: no walking trials with Plug-in-Gait markers")
    common = majority_markers([markers for _, _, markers in loaded])
    takes, subjects = [], []
    for path, take, markers in loaded:
        absent = [m for m in common if m not in markers]
        if absent:
            skipped.append(f"{path.name}: skipped (lacks {', '.join(absent)} of the {len(common)} markers)")
            continue
        takes.append(restrict(take, common))
        subjects.append(subject_of(path))
    return takes, subjects, skipped


def majority_markers(marker_lists: Sequence[Sequence[str]]) -> list[str]:
    """Labels in more than half of the lists, in order of first appearance: the marker set of the
    trials (a few lack a marker; a few label runs carry extra model outputs)."""
    counts: dict[str, int] = {}
    for markers in marker_lists:
        for m in dict.fromkeys(markers):
            counts[m] = counts.get(m, 0) + 1
    return [m for m, n in counts.items() if 2 * n > len(marker_lists)]
