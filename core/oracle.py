"""Headroom of ``auto``'s choice: every candidate's error on every evaluation event, and the best in hindsight.

For the placements of an evaluation protocol (``core.evaluation``: same takes, seeds and priors), each
event is filled by every candidate method on its own and by ``auto``; per event and marker the mean
error over the removed samples is kept. From these, per (scenario, length) cell, pooled over the
removed samples like the evaluation's cells:

- each candidate's and ``auto``'s mean error;
- the *event oracle*: per event the one candidate with the lowest error over all the event's
  samples (among those that filled all of them);
- the *marker oracle*: per event and marker the best candidate for that marker (what a perfect
  per-marker choice, the granularity of ``auto``'s blend, would give);
- how many events even the marker oracle leaves above ``BAD_CM`` (no candidate is good there).

A candidate that leaves a removed sample of a marker unfilled is not eligible for that marker (nor
for the event oracle of that event); ``auto`` hands such samples on to its next candidate. Where no
candidate filled a marker completely, the mean error of the one that filled most of it stands in.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .evaluation import Protocol, leave_one_out_priors, make_placements, punch, take_name
from .fill import METHODS, fill
from .take import Take

CANDIDATES = ("linear", "spline", "rigid", "pca", "datadriven")
USES_PRIOR = frozenset({"datadriven", "auto"})
BAD_CM = 5.0  # an event whose best candidate is this far off (mean over its samples) has no good candidate


@dataclass(frozen=True)
class EventErrors:
    """One placement: per method, (markers,) error sums (mm) over the removed samples it filled and
    how many it filled; and the removed samples per marker."""

    take: str
    scenario: str
    length: float
    markers: tuple[str, ...]
    samples: np.ndarray  # (markers,)
    sums: dict[str, np.ndarray]  # method -> (markers,)
    filled: dict[str, np.ndarray]  # method -> (markers,)

    def complete(self, method: str) -> np.ndarray:
        """(markers,) error sums, inf where ``method`` left a removed sample of the marker unfilled."""
        return np.where(self.filled[method] == self.samples, self.sums[method], np.inf)


def event_errors(truth: Take, placement, methods: Sequence[str], priors: dict,
                 options: dict | None = None) -> EventErrors:
    """Punch one placement into ``truth``, fill it with each method (``priors``: method -> prior,
    ``options``: method -> its options) and keep the per-marker error sums."""
    options = options or {}
    punched, gaps = punch(truth, placement)
    markers = list(placement.markers)
    rows = slice(placement.start, placement.stop)
    expected = truth.positions[rows][:, markers]
    sums, filled = {}, {}
    for method in methods:
        result = fill(punched, gaps=gaps, method=method, prior=priors.get(method), **options.get(method, {}))
        got = result.positions[rows][:, markers]
        error = np.linalg.norm(got - expected, axis=2)  # (frames, markers), NaN where unfilled
        sums[method] = np.nansum(error, axis=0)
        filled[method] = np.isfinite(error).sum(axis=0)
    return EventErrors(take_name(truth), placement.scenario, placement.length,
                       tuple(truth.labels[m] for m in markers),
                       np.full(len(markers), placement.stop - placement.start), sums, filled)


def collect(takes: Sequence[Take], protocol: Protocol, candidates: Sequence[str] = CANDIDATES,
            build_prior: Callable | None = None, options: dict | None = None,
            progress: Callable[[str], None] | None = None, with_auto: bool = True) -> list[EventErrors]:
    """``event_errors`` of every placement of the protocol's tested takes, for ``candidates`` and
    (``with_auto``) ``auto`` (``options``: method -> its options). Priors: leave-one-take-out, as
    ``evaluate``."""
    methods = [m for m in candidates if m in METHODS] + (["auto"] if with_auto else [])
    p = protocol
    tested = list(range(len(takes))) if p.tested is None else sorted(set(p.tested))
    placements, _ = make_placements(takes, p.scenarios, p.lengths, p.per_take, p.seed, groups=p.groups)
    priors, _ = leave_one_out_priors(takes, build_prior, progress, tested, p.subjects)
    out = []
    for t in tested:
        mine = [pl for pl in placements if pl.take == t]
        given = {m: priors[t] for m in methods if m in USES_PRIOR}
        out.extend(event_errors(takes[t], placement, methods, given, options) for placement in mine)
        if progress:
            progress(f"{take_name(takes[t], t)}: {len(mine)} events")
    return out


def merged(runs: Sequence[Sequence[EventErrors]]) -> list[EventErrors]:
    """The events of runs over the same placements (same protocol), with every run's methods."""
    out = []
    for same in zip(*runs):
        first = same[0]
        if any((e.take, e.scenario, e.length, e.markers) != (first.take, first.scenario, first.length, first.markers)
               for e in same):
            raise ValueError("runs over different placements cannot be merged")
        sums = {k: v for e in same for k, v in e.sums.items()}
        filled = {k: v for e in same for k, v in e.filled.items()}
        out.append(EventErrors(first.take, first.scenario, first.length, first.markers, first.samples, sums, filled))
    return out


def _oracles(event: EventErrors, candidates: Sequence[str]) -> tuple[float, float]:
    """(event oracle, marker oracle) error sums of one event (inf when no candidate qualifies)."""
    names = [c for c in candidates if c in event.sums]
    table = np.array([event.complete(c) for c in names])  # (candidates, markers)
    marker = table.min(axis=0)
    whole = float(table.sum(axis=1).min())
    # Where no candidate filled every sample of a marker, the mean of the one that filled most
    # (auto included) stands in for all its samples.
    filled = np.array([event.filled[c] for c in names + ["auto"]])
    most = filled.argmax(axis=0)
    sums = np.array([event.sums[c] for c in names + ["auto"]])
    columns = np.arange(len(event.samples))
    stand_in = sums[most, columns] / np.maximum(filled[most, columns], 1) * event.samples
    marker = np.where(np.isfinite(marker), marker, stand_in)
    return (whole if np.isfinite(whole) else float(marker.sum())), float(marker.sum())


def headroom(events: Sequence[EventErrors], candidates: Sequence[str] = CANDIDATES) -> list[dict]:
    """Per (scenario, length) cell: mean error (cm) of every method, of both oracles, ``auto`` over the
    marker oracle, the share of events where auto is within 5 % of the event oracle, and the events
    whose marker oracle is above ``BAD_CM``. Means pool the removed samples of the cell's events."""
    cells: dict[tuple, list[EventErrors]] = {}
    for event in events:
        cells.setdefault((event.scenario, event.length), []).append(event)
    rows = []
    for (scenario, length), group in cells.items():
        names = [c for c in candidates if c in group[0].sums] + ["auto"]
        n = float(sum(e.samples.sum() for e in group))
        row = {"scenario": scenario, "length": length, "events": len(group), "samples": n}
        for name in names:  # over the samples the method filled, as the evaluation's cells
            done = sum(float(e.filled[name].sum()) for e in group)
            row[name] = sum(float(e.sums[name].sum()) for e in group) / done / 10.0 if done else None
            row[name + "_filled"] = done / n
        oracle = np.array([_oracles(e, names[:-1]) for e in group])
        auto = np.array([float(e.complete("auto").sum()) for e in group])
        row["oracle_event"] = float(oracle[:, 0].sum()) / n / 10.0
        row["oracle_marker"] = float(oracle[:, 1].sum()) / n / 10.0
        row["auto_over_oracle"] = row["auto"] / row["oracle_marker"] if row["oracle_marker"] else None
        row["auto_near_oracle"] = float(np.mean(auto <= 1.05 * oracle[:, 0]))
        per_sample = oracle[:, 1] / np.array([e.samples.sum() for e in group]) / 10.0
        row["no_good"] = int((per_sample > BAD_CM).sum())
        row["best_counts"] = _best_counts(group, names[:-1])
        rows.append(row)
    return sorted(rows, key=lambda r: (r["scenario"] != "single", r["scenario"], r["length"]))


def _best_counts(group: Sequence[EventErrors], candidates: Sequence[str]) -> dict[str, int]:
    """How often each candidate is the event oracle's choice."""
    counts = {c: 0 for c in candidates}
    for e in group:
        whole = [float(e.complete(c).sum()) for c in candidates]
        if np.isfinite(min(whole)):
            counts[candidates[int(np.argmin(whole))]] += 1
    return counts


def pooled(rows: Sequence[dict], keys: Sequence[str], where: Callable[[dict], bool]) -> dict[str, float]:
    """Means of ``keys`` over the rows selected by ``where``, weighted by the cells' removed samples."""
    chosen = [r for r in rows if where(r)]
    out = {}
    for key in keys:
        values = [(r[key], r["samples"]) for r in chosen if r.get(key) is not None]
        out[key] = sum(v * n for v, n in values) / sum(n for _, n in values) if values else None
    return out


def _share(filled: float | None) -> str:
    return "" if filled is None or filled >= 0.995 else f" ({100 * filled:.0f} % filled)"


def headroom_table(rows: Sequence[dict], candidates: Sequence[str] = CANDIDATES) -> str:
    """Markdown: per cell the candidates' and auto's mean cm (over what each filled, with the share
    filled when below 100 %), both oracles, auto ÷ marker oracle,
    the share of events where auto is within 5 % of the event oracle, and events with no good
    candidate."""
    names = [c for c in candidates if any(r.get(c) is not None for r in rows)]
    fmt = lambda v: "—" if v is None else f"{v:.2f}"  # noqa: E731
    lines = ["| scenario | length | events | " + " | ".join(names) + " | auto | oracle event | oracle marker "
             f"| auto ÷ oracle | auto within 5 % | best > {BAD_CM:g} cm | oracle picks |",
             "|" + "---|" * (len(names) + 10)]
    for r in rows:
        picks = ", ".join(f"{k} {v}" for k, v in r["best_counts"].items() if v)
        lines.append(f"| {r['scenario']} | {r['length']:g} s | {r['events']} | "
                     + " | ".join(fmt(r.get(c)) + _share(r.get(c + "_filled")) for c in names)
                     + f" | {fmt(r['auto'])} | {fmt(r['oracle_event'])} | {fmt(r['oracle_marker'])} | "
                     f"{fmt(r['auto_over_oracle'])} | {100 * r['auto_near_oracle']:.0f} % | {r['no_good']} | {picks} |")
    return "\n".join(lines)
