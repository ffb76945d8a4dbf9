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
from typing import Callable, Mapping, Sequence

import numpy as np

from ..arrays import window_starts
from ..fill import fill
from ..gaps import Gap, find_gaps
from ..markerset import SCENARIOS
from ..take import Take
from .common import USES_PRIOR, Cell, check_methods, leave_one_out_priors, score_mask, take_name

DEFAULT_LENGTHS = (0.5, 1.0, 2.0, 4.0)
SCENARIO_NAMES = ("single",) + tuple(SCENARIOS)
MARGIN_SECONDS = 0.5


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


def score(truth: Take, punched: Take, placement: Placement, positions: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Errors (mm) at the removed samples that got a value, the count left unfilled, and the count of
    other samples that differ from the input (observed ones must be bit-identical, others stay NaN)."""
    removed = np.zeros(positions.shape[:2], dtype=bool)
    removed[placement.start:placement.stop, list(placement.markers)] = True
    return score_mask(truth, punched, removed, positions)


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
    check_methods(methods)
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
