"""One interface for every fill method: ``fill(take, gaps, method, prior, **options) -> FillResult``.

A method is a function registered by name, with a frozen dataclass of its options, that fills one
gap event::

    @dataclass(frozen=True)
    class SplineOptions:
        window: int = 3

    @register_method("spline", SplineOptions)
    def fill_spline(take, event, prior, options: SplineOptions) -> EventFill: ...

It receives the original take (NaN in every gap, never earlier fills, so results do not depend on
the order of events) and returns values for the event window ``[event.start, event.stop)`` and the
event's markers. Samples it cannot fill stay NaN and carry a reason. ``fill`` copies values only into
missing samples, so observed samples are bit-identical to the input whatever a method returns.
An option no method of the call knows is an error, raised before any work.
"""
from __future__ import annotations

import itertools
import math
import os
import time
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable

import numpy as np

from .confidence import default_confidence, event_confidence
from .gaps import Gap, GapEvent, find_gaps, group_events
from .take import Take
from .threads import blas_limited

__all__ = ["CannotFill", "EventFill", "FillResult", "GapReport", "METHODS", "Method", "default_confidence",
           "fill", "register_method"]


class CannotFill(Exception):
    """Raised by a method for an event it cannot fill; the message is the reason shown to users."""


@dataclass
class EventFill:
    """A method's answer for one event.

    positions: (event.stop - event.start, len(event.markers), 3), NaN where not filled.
    confidence: same shape without the last axis, in [0, 1]; None lets ``fill`` use its default.
    reasons: per marker index, why that marker's gap was not filled (for partially filled events).
    method: the method that produced the values (``auto`` names the one it chose).
    info: extra diagnostics (e.g. validation errors), copied into each gap's report.
    """

    positions: np.ndarray
    confidence: np.ndarray | None = None
    reasons: dict[int, str] = field(default_factory=dict)
    method: str | None = None
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Method:
    """A registered fill method.

    function: ``function(take, event, prior, options)`` -> EventFill, with ``options`` an instance of
        ``options`` (a frozen dataclass); without an options class, ``function(take, event, prior)``.
    delegates: the method runs other methods (``auto``): it also accepts their options and hands
        each of them the ones it knows (``for_method``), in ``options.passed``.
    prepare: ``prepare(take, events, options)`` -> options, called once per ``fill`` before any
        event with every event of the call (``auto`` plans which events share a validation);
        options fields with ``init=False`` are such per-call state, never user options.
    """

    name: str
    function: Callable[..., EventFill]
    options: type | None = None
    delegates: bool = False
    prepare: Callable[..., Any] | None = None

    def own_options(self) -> frozenset[str]:
        if not self.options:
            return frozenset()
        return frozenset(f.name for f in fields(self.options) if f.name != "passed" and f.init)

    def known_options(self) -> frozenset[str]:
        """Option names this method accepts (for ``auto``, also those of every other method)."""
        names = self.own_options()
        if self.delegates:
            names |= {n for m in METHODS.values() if not m.delegates for n in m.own_options()}
        return names

    def parse(self, options: dict) -> Any:
        """The options instance for a dict of keyword options; ValueError naming any unknown one."""
        unknown = sorted(set(options) - self.known_options())
        if unknown:
            known = ", ".join(sorted(self.known_options())) or "none"
            raise ValueError(f"unknown option(s) {', '.join(map(repr, unknown))} for fill method "
                             f"{self.name!r}; known: {known}")
        if self.options is None:
            return None
        own = {k: v for k, v in options.items() if k in self.own_options()}
        if self.delegates:
            return self.options(**own, passed={k: v for k, v in options.items() if k not in own})
        return self.options(**own)

    def run(self, take: Take, event: GapEvent, prior, parsed) -> EventFill:
        if self.options is None:
            return self.function(take, event, prior)
        return self.function(take, event, prior, parsed)

    def __call__(self, take: Take, event: GapEvent, prior=None, **options) -> EventFill:
        return self.run(take, event, prior, self.parse(options))


def for_method(name: str, options: dict) -> dict:
    """The subset of ``options`` that method ``name`` accepts."""
    known = METHODS[name].known_options()
    return {k: v for k, v in options.items() if k in known}


METHODS: dict[str, Method] = {}


def register_method(name: str, options: type | None = None, delegates: bool = False,
                    prepare: Callable[..., Any] | None = None) -> Callable:
    """Decorator registering ``function`` as fill method ``name`` with its options dataclass."""
    def decorate(function: Callable[..., EventFill]) -> Callable[..., EventFill]:
        METHODS[name] = Method(name, function, options, delegates, prepare)
        return function

    return decorate


@dataclass
class GapReport:
    """What happened to one gap."""

    marker: str
    start: int
    stop: int
    method: str
    filled: bool
    seconds: float
    reason: str = ""
    info: dict = field(default_factory=dict)


@dataclass
class FillResult:
    positions: np.ndarray  # (frames, markers, 3) mm; observed samples identical to the input
    filled: np.ndarray  # (frames, markers) bool: True only where a missing sample got a value
    confidence: np.ndarray  # (frames, markers) in [0, 1]; 1 for observed samples, 0 where still missing
    reports: list[GapReport]

    @property
    def n_filled_gaps(self) -> int:
        return sum(r.filled for r in self.reports)

    @property
    def unfilled(self) -> list[GapReport]:
        return [r for r in self.reports if not r.filled]


# Seconds of take each side of a gap event that its method sees. A method's cost per event grows with
# the take (PCA training frames, the data-driven fill's own-take prior, auto's trial takes), so on long
# takes the cost would grow with the square of the length; 60 s keeps every take of up to 2 minutes,
# and so every c3d41 take of the evaluation, whole.
CONTEXT_SECONDS = 60.0


@blas_limited  # one BLAS thread per fill: see core.threads
def fill(
    take: Take,
    gaps: list[Gap] | None = None,
    method: str = "auto",
    prior=None,
    max_gap: float | None = None,
    progress: Callable[[int, int], bool] | None = None,
    workers: int | None = None,
    context: float | None = CONTEXT_SECONDS,
    **options,
) -> FillResult:
    """Fill ``gaps`` (default: every gap of the take) with ``method``.

    max_gap: seconds; longer gaps stay missing with a reason.
    progress: called as ``progress(done_events, total_events)``; returning False stops early,
        leaving the remaining gaps unfilled with reason "cancelled".
    workers: gap events filled at once on a thread pool (default ``default_workers()``: all cores
        but one); the result is identical to ``workers=1`` (see ``_answers``).
    context: seconds of take each side of an event that its method sees (None: the whole take);
        bounds the cost per event on long takes (see ``CONTEXT_SECONDS``).
    """
    if method not in METHODS:
        raise ValueError(f"unknown fill method {method!r}; known: {', '.join(sorted(METHODS))}")
    if max_gap is not None and not (max_gap > 0 and math.isfinite(max_gap)):
        raise ValueError(f"max gap must be a positive number of seconds, got {max_gap!r}")
    workers = default_workers() if workers is None else workers
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    if context is not None and not context > 0:
        raise ValueError(f"context must be a positive number of seconds or None, got {context!r}")
    spec = METHODS[method]
    parsed = spec.parse(options)
    missing = take.missing
    if gaps is None:
        gaps = find_gaps(missing)
    positions = take.positions.copy()
    filled = np.zeros(missing.shape, dtype=bool)
    confidence = (~missing).astype(np.float64)
    reports: list[GapReport] = []

    too_long = [g for g in gaps if max_gap is not None and g.length > max_gap * take.rate]
    for gap in too_long:
        reports.append(GapReport(take.labels[gap.marker], gap.start, gap.stop, method, False, 0.0,
                                 f"longer than max gap {max_gap:g} s ({gap.length / take.rate:.2f} s)"))
    skipped = set(too_long)  # Gap is frozen (hashable): O(1) membership for takes with many gaps
    events = group_events([g for g in gaps if g not in skipped])
    if spec.prepare is not None:
        parsed = spec.prepare(take, events, parsed)
    cancelled = False
    frames = None if context is None else int(math.ceil(context * take.rate))
    answers = _answers(spec, take, events, prior, parsed, workers, frames)
    try:
        for done, event in enumerate(events):
            if progress is not None and not cancelled and progress(done, len(events)) is False:
                cancelled = True
                answers.close()  # cancels the events not started
            if cancelled:
                reports.extend(_reports(take, event, method, 0.0, None, filled, missing, "cancelled"))
                continue
            answer, reason, seconds = next(answers)
            if answer is not None:
                _apply(take, event, answer, missing, positions, filled, confidence)
            reports.extend(_reports(take, event, method, seconds, answer, filled, missing, reason))
    finally:
        answers.close()
    if progress is not None and not cancelled:
        progress(len(events), len(events))
    reports.sort(key=lambda r: (take.labels.index(r.marker), r.start))
    return FillResult(positions, filled, confidence, reports)


def default_workers() -> int:
    """All cores this process may use but one (at least 1)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, cores - 1)


def _solve_event(spec: Method, take: Take, event: GapEvent, prior, parsed, frames: int | None):
    """(answer or None, reason, seconds) for one event, on the take cropped to ``frames`` around it."""
    began = time.perf_counter()
    local, local_event = local_view(take, event, frames)
    try:
        answer, reason = spec.run(local, local_event, prior, parsed), ""
    except CannotFill as error:
        answer, reason = None, str(error)
    return answer, reason, time.perf_counter() - began


def _answers(spec: Method, take: Take, events: list[GapEvent], prior, parsed, workers: int,
             frames: int | None) -> Iterator[tuple[EventFill | None, str, float]]:
    """Each event's ``_solve_event`` result, in event order.

    With ``workers`` > 1 the events run on a thread pool (numpy and scipy release the GIL), at most
    ``2 * workers`` ahead of the one consumed. Every method sees the original take, never another
    event's fill, so the answers, applied in event order, are the serial ones bit for bit. Closing
    the generator cancels the events not started.
    """
    if workers == 1 or len(events) < 2:
        for event in events:
            yield _solve_event(spec, take, event, prior, parsed, frames)
        return
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fill")
    pending: deque = deque()
    upcoming = iter(events)
    try:
        for event in itertools.islice(upcoming, 2 * workers):
            pending.append(pool.submit(_solve_event, spec, take, event, prior, parsed, frames))
        while pending:
            result = pending.popleft().result()
            for event in itertools.islice(upcoming, 1):
                pending.append(pool.submit(_solve_event, spec, take, event, prior, parsed, frames))
            yield result
    finally:
        for future in pending:
            future.cancel()
        pool.shutdown(wait=True)


def local_view(take: Take, event: GapEvent, frames: int | None) -> tuple[Take, GapEvent]:
    """The take cropped to ``frames`` samples each side of the event (a view, not a copy) and the event
    in its frame numbers; the take itself when the crop would keep all of it. Edge gaps stay edge
    gaps: the crop only ends early where the take goes on beyond ``frames`` of data."""
    lo = 0 if frames is None else max(0, event.start - frames)
    hi = take.n_frames if frames is None else min(take.n_frames, event.stop + frames)
    if lo == 0 and hi == take.n_frames:
        return take, event
    local = take.with_positions(take.positions[lo:hi])
    local.first_frame = take.first_frame + lo  # frame numbers stay those of the take
    gaps = tuple(replace(g, start=g.start - lo, stop=g.stop - lo, take_frames=hi - lo) for g in event.gaps)
    return local, GapEvent(gaps)


def _apply(take: Take, event: GapEvent, answer: EventFill, missing, positions, filled, confidence) -> None:
    """Copy the answer into the event's missing samples. ``missing`` is the take's mask, computed once
    per ``fill`` call: recomputing it per event made long takes with many gaps quadratic."""
    window = slice(event.start, event.stop)
    markers = list(event.markers)
    values = np.asarray(answer.positions, dtype=np.float64)
    expected = (event.stop - event.start, len(markers), 3)
    if values.shape != expected:
        raise ValueError(f"method returned shape {values.shape} for an event of shape {expected}")
    gap_mask = event.mask()
    # Only samples that are really missing: a caller's gap list covering observed samples must not
    # let a method overwrite them.
    usable = gap_mask & np.isfinite(values).all(axis=2) & missing[window][:, markers]
    if answer.confidence is not None:
        conf = np.clip(np.asarray(answer.confidence, dtype=np.float64), 0.0, 1.0)
    else:
        conf = event_confidence(event, take.rate)
    target = positions[window][:, markers]
    target[usable] = values[usable]
    positions[window, markers] = target
    filled_window = filled[window][:, markers]
    filled_window |= usable
    filled[window, markers] = filled_window
    conf_window = confidence[window][:, markers]
    conf_window[usable] = conf[usable]
    confidence[window, markers] = conf_window


def _reports(take, event, method, seconds, answer, filled, missing, reason) -> list[GapReport]:
    """A gap is done when each of its samples is filled or observed (a gap given over observed samples
    is done when its missing ones are)."""
    reports = []
    for gap in event.gaps:
        rows = slice(gap.start, gap.stop)
        done = answer is not None and bool((filled[rows, gap.marker] | ~missing[rows, gap.marker]).all())
        why = reason
        if answer is not None and not done:
            why = answer.reasons.get(gap.marker, "method returned no value for some samples")
        reports.append(GapReport(
            marker=take.labels[gap.marker], start=gap.start, stop=gap.stop,
            method=(answer.method if answer is not None and answer.method else method),
            filled=done, seconds=seconds, reason="" if done else why,
            info=dict(answer.info) if answer is not None else {},
        ))
    return reports
