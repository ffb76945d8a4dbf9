"""One interface for every fill method: ``fill(take, gaps, method, prior, settings, **options) -> FillResult``.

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
An option no method of the call knows is an error, and so is a value outside the constraints its
options class declares (``_parameter_constraints``, ``core.constraints``): both raised before any work.
"""
from __future__ import annotations

import importlib
import itertools
import math
import os
import threading
import time
from collections import deque
from collections.abc import Iterator, MutableMapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields, replace
from numbers import Integral, Real
from typing import Any, Callable, ClassVar

import numpy as np

from .confidence import default_confidence, event_confidence, plausibility_factor
from .constraints import Interval, validate
from .gaps import Gap, GapEvent, find_gaps, group_events
from .plausible import allowed, partner_counts, project, range_excess, seconds_to_data
from .take import Take
from .threads import blas_limited

__all__ = ["CannotFill", "EventFill", "FillResult", "FillSettings", "GapReport", "METHODS", "Method", "default_confidence",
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
    prepare: ``prepare(take, events, options)`` -> one value per event, handed to ``function`` in
        place of the options; called once per ``fill`` before any event (``auto`` plans which
        events share a validation: per-call state, kept out of the frozen options).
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
        """The options instance for a dict of keyword options, checked before any work: ValueError
        naming any unknown option, or a value outside its declared constraints. For ``auto``, an
        option of the other methods must suit at least one that declares it (``rigid`` and
        ``pattern`` both have ``donors``); each refuses what it does not accept when auto runs it."""
        unknown = sorted(set(options) - self.known_options())
        if unknown:
            raise self._unknown(unknown)
        if self.options is None:
            return None
        own = {k: v for k, v in options.items() if k in self.own_options()}
        validate(self.options, own, f"fill method {self.name!r} option")
        if self.delegates:
            passed = {k: v for k, v in options.items() if k not in own}
            for name, value in passed.items():
                _check_passed(name, value)
            return self.options(**own, passed=passed)
        return self.options(**own)

    def declaring(self, name: str) -> list["Method"]:
        """The methods whose options classes declare option ``name``: this one, or for ``auto`` the
        other methods that own it; ValueError as ``parse`` for an unknown name."""
        if name in self.own_options():
            return [self]
        owners = [other for other in METHODS.values()
                  if self.delegates and not other.delegates and name in other.own_options()]
        if not owners:
            raise self._unknown([name])
        return owners

    def _unknown(self, names: list[str]) -> ValueError:
        known = ", ".join(sorted(self.known_options())) or "none"
        return ValueError(f"unknown option(s) {', '.join(map(repr, names))} for fill method {self.name!r}; "
                          f"known: {known}")

    def run(self, take: Take, event: GapEvent, prior, parsed) -> EventFill:
        if self.options is None:
            return self.function(take, event, prior)
        return self.function(take, event, prior, parsed)

    def __call__(self, take: Take, event: GapEvent, prior=None, **options) -> EventFill:
        return self.run(take, event, prior, self.parse(options))


def _check_passed(name: str, value) -> None:
    """ValueError (the first owner's) when no method declaring option ``name`` accepts ``value``."""
    errors = []
    for other in METHODS.values():
        if other.options is not None and not other.delegates and name in other.own_options():
            try:
                validate(other.options, {name: value}, f"fill method {other.name!r} option")
                return
            except ValueError as error:
                errors.append(error)
    if errors:
        raise errors[0]


def for_method(name: str, options: dict) -> dict:
    """The subset of ``options`` that method ``name`` accepts."""
    known = METHODS[name].known_options()
    return {k: v for k, v in options.items() if k in known}


class MethodRegistry(MutableMapping):
    """The fill methods by name. A method declared with ``declare(name, module)`` is imported on
    first use (``METHODS[name]``, ``.values()``), so ``import core`` loads none; listing or testing
    names (``in``, iteration, ``sorted``) imports nothing. Importing a module registers its methods
    (``register_method``)."""

    def __init__(self):
        self._methods: dict[str, Method] = {}
        self._modules: dict[str, str] = {}  # declared, not imported yet: name -> module
        self._lock = threading.RLock()  # events on a thread pool may ask for a method first together

    def declare(self, name: str, module: str) -> None:
        if name not in self._methods:
            self._modules[name] = module

    def __getitem__(self, name: str) -> Method:
        if name not in self._methods and name in self._modules:
            with self._lock:
                module = self._modules.get(name)  # None once another thread has imported it
                if name not in self._methods and module is not None:
                    importlib.import_module(module)
                    if name not in self._methods:
                        raise ImportError(f"{module} does not register fill method {name!r}")
        return self._methods[name]

    def __setitem__(self, name: str, method: Method) -> None:
        self._methods[name] = method
        self._modules.pop(name, None)

    def __delitem__(self, name: str) -> None:
        if name not in self._methods and name not in self._modules:
            raise KeyError(name)
        self._methods.pop(name, None)
        self._modules.pop(name, None)

    def __contains__(self, name) -> bool:
        return name in self._methods or name in self._modules

    def __iter__(self):
        methods, modules = list(self._methods), list(self._modules)  # copies: other threads register
        return iter(methods + [n for n in modules if n not in methods])

    def __len__(self) -> int:
        return len(set(self._methods) | set(self._modules))

    def import_in_background(self) -> threading.Thread:
        """Import every declared method on a background thread, returned so the caller can wait for
        it (an application that will fill soon, e.g. the Blender add-on when it is enabled, then does
        not pay the import on its first fill)."""
        thread = threading.Thread(target=self._import_all, name="import fill methods")  # not a daemon: an exit waits for it
        thread.start()
        return thread

    def _import_all(self) -> None:
        for name in list(self):
            try:
                self[name]
            except Exception:  # noqa: BLE001 (it fails again, with its message, where the method is used)
                continue


METHODS = MethodRegistry()
# The built-in methods, declared here so that any way into the fill machinery knows them all; each
# module of core.methods registers its method when it is imported (in this order they are listed).
for _name in ("datadriven", "kinematic", "linear", "pattern", "pca", "rigid", "spline", "auto"):
    METHODS.declare(_name, f"{__package__}.methods.{_name}")
del _name


def register_method(name: str, options: type | None = None, delegates: bool = False,
                    prepare: Callable[..., Any] | None = None) -> Callable:
    """Decorator registering ``function`` as fill method ``name`` with its options dataclass."""
    def decorate(function: Callable[..., EventFill]) -> Callable[..., EventFill]:
        METHODS[name] = Method(name, function, options, delegates, prepare)
        return function

    return decorate


@dataclass
class GapReport:
    """What happened to one gap.

    low_confidence: filled, but its mean confidence is below ``LOW_CONFIDENCE`` (info holds the
    numbers: ``confidence_mean``, ``confidence_min``, ``range_excess_max_mm``, ``unsupported_samples``).
    """

    marker: str
    start: int
    stop: int
    method: str
    filled: bool
    seconds: float
    reason: str = ""
    info: dict = field(default_factory=dict)
    low_confidence: bool = False


@dataclass
class FillResult:
    positions: np.ndarray  # (frames, markers, 3) mm; observed samples identical to the input
    filled: np.ndarray  # (frames, markers) bool: True only where a missing sample got a value
    confidence: np.ndarray  # (frames, markers) in [0, 1]; 1 for observed samples, 0 where still missing
    reports: list[GapReport]
    notes: list[str] = field(default_factory=list)  # e.g. the time limit was reached

    @property
    def n_filled_gaps(self) -> int:
        return sum(r.filled for r in self.reports)

    @property
    def unfilled(self) -> list[GapReport]:
        return [r for r in self.reports if not r.filled]

    @property
    def low_confidence(self) -> list[GapReport]:
        return [r for r in self.reports if r.filled and r.low_confidence]


DEFAULT_TIME_LIMIT = 600.0  # seconds; then the remaining events get ``LATE_METHODS``
LATE_METHODS = ("rigid", "linear")  # cheap, and with the projection plausible
LOW_CONFIDENCE = 0.3
EVENT_OVERLAP = 0.5  # gaps share an event when they overlap by half the longer one (``group_events``)
BREAK_MM = 10.0  # filled samples still this far outside a rigid-pair range after the projection stay missing

# Seconds of take each side of a gap event that its method sees. A method's cost per event grows with
# the take (PCA training frames, the data-driven fill's own-take prior, auto's trial takes), so on long
# takes the cost would grow with the square of the length; 60 s keeps every take of up to 2 minutes,
# and so every c3d41 take of the evaluation, whole.
CONTEXT_SECONDS = 60.0


@dataclass(frozen=True)
class FillSettings:
    """How one ``fill`` runs, whatever the method (validated here, before any work).

    max_gap: seconds; longer gaps stay missing with a reason (None: no limit).
    time_limit: seconds; events started after it get the cheap ``LATE_METHODS`` (noted in the
        reports and ``FillResult.notes``). None: no limit.
    min_confidence: gaps whose mean confidence is below it stay unfilled (with the numbers).
    workers: gap events filled at once on a thread pool (None: ``default_workers()``, all cores but
        one); the result is identical to ``workers=1`` (see ``_answers``).
    context: seconds of take each side of an event that its method sees (None: the whole take);
        bounds the cost per event on long takes (see ``CONTEXT_SECONDS``).
    """

    _parameter_constraints: ClassVar[dict] = {
        "max_gap": [Interval(Real, 0, None, closed="neither"), None],
        "time_limit": [Interval(Real, 0, None, closed="left"), None],
        "min_confidence": [Interval(Real, 0, 1, closed="both"), None],
        "workers": [Interval(Integral, 1, None, closed="left"), None],
        "context": [Interval(Real, 0, None, closed="neither"), None],
    }

    max_gap: float | None = None
    time_limit: float | None = DEFAULT_TIME_LIMIT
    min_confidence: float | None = None
    workers: int | None = None
    context: float | None = CONTEXT_SECONDS

    def __post_init__(self) -> None:
        validate(FillSettings, {f.name: getattr(self, f.name) for f in fields(self)}, "fill setting")

    def context_frames(self, rate: float) -> int | None:
        return None if self.context is None else int(math.ceil(self.context * rate))


@blas_limited  # one BLAS thread per fill: see core.threads
def fill(take: Take, gaps: list[Gap] | None = None, method: str = "auto", prior=None,
         settings: FillSettings | None = None, progress: Callable[[int, int], bool] | None = None,
         **options) -> FillResult:
    """Fill ``gaps`` (default: every gap of the take) with ``method``.

    Only the samples the segment model supports are given to the method (``core.plausible``: no
    free extrapolation; an edge gap is cut to its supported part next to the data, the rest stays
    missing with a reason). All fills are then projected onto the take's rigid-pair distance
    ranges; samples the projection cannot bring within ``BREAK_MM`` of them stay missing; each
    sample's confidence falls with the remaining range excess and, in edge gaps, the distance from
    support.

    settings: gap length limit, time limit, minimum confidence, workers, context (``FillSettings``;
        None: the defaults).
    progress: called as ``progress(done_events, total_events)``; returning False stops early,
        leaving the remaining gaps unfilled with reason "cancelled".
    options: the method's options (see its options class); unknown ones raise ValueError.
    """
    if method not in METHODS:
        raise ValueError(f"unknown fill method {method!r}; known: {', '.join(sorted(METHODS))}")
    settings = FillSettings() if settings is None else settings
    if not isinstance(settings, FillSettings):
        raise TypeError(f"settings must be a FillSettings, got {type(settings).__name__}")
    spec = METHODS[method]
    parsed = spec.parse(options)
    canvas = Canvas(take, method)
    if gaps is None:
        gaps = find_gaps(canvas.missing)
    if settings.max_gap is not None:
        for gap in gaps:
            if gap.length > settings.max_gap * take.rate:
                canvas.skip(gap, f"longer than max gap {settings.max_gap:g} s ({gap.length / take.rate:.2f} s)")
    events = group_events(canvas.plan(gaps), min_overlap=EVENT_OVERLAP)
    per_event = spec.prepare(take, events, parsed) if spec.prepare is not None else [parsed] * len(events)
    clock = _Clock(settings.time_limit, len(events))
    workers = default_workers() if settings.workers is None else settings.workers
    answers = _answers(spec, canvas, events, prior, per_event, workers, settings.context_frames(take.rate), clock)
    _record_answers(canvas, events, answers, progress)
    return FillResult(*canvas.finish(settings.min_confidence), notes=clock.notes)


def _record_answers(canvas: "Canvas", events: list[GapEvent], answers: Iterator, progress) -> None:
    """Record each event's answer in order, asking ``progress`` before each; a False answer cancels
    the events not started."""
    try:
        for done, event in enumerate(events):
            if progress is not None and progress(done, len(events)) is False:
                answers.close()  # cancels the events not started
                for rest in events[done:]:
                    canvas.record(rest, None, 0.0, "cancelled")
                return
            answer, reason, seconds = next(answers)
            canvas.record(event, answer, seconds, reason)
        if progress is not None:
            progress(len(events), len(events))
    finally:
        answers.close()


def default_workers() -> int:
    """All cores this process may use but one (at least 1)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, cores - 1)


class _Clock:
    """The time limit of one ``fill``: whether an event starting now is late, and the note saying so."""

    def __init__(self, time_limit: float | None, total: int):
        self.time_limit, self.total = time_limit, total
        self.began = time.perf_counter()
        self.notes: list[str] = []
        self._lock = threading.Lock()  # events may start on several threads

    def late(self, index: int) -> bool:
        if self.time_limit is None or time.perf_counter() - self.began <= self.time_limit:
            return False
        with self._lock:
            if not self.notes:
                self.notes.append(f"time limit of {self.time_limit:g} s reached after {index} of {self.total} "
                                  f"events: the rest filled with {' then '.join(LATE_METHODS)}")
        return True


def _solve_event(spec: Method, canvas: "Canvas", event: GapEvent, prior, parsed, frames: int | None,
                 clock: _Clock, index: int) -> tuple[EventFill | None, str, float]:
    """(answer or None, reason, seconds) for one event, on the take cropped to ``frames`` around it."""
    tic = time.perf_counter()
    late = clock.late(index)
    view, shifted = local_view(*canvas.view(event), frames)
    answer, reason = _late_answer(view, shifted) if late else _answer(spec, view, shifted, prior, parsed)
    if late and answer is not None:
        answer.info["note"] = clock.notes[0]
    return answer, reason, time.perf_counter() - tic


def _answers(spec: Method, canvas: "Canvas", events: list[GapEvent], prior, per_event: list, workers: int,
             frames: int | None, clock: _Clock) -> Iterator[tuple[EventFill | None, str, float]]:
    """Each event's ``_solve_event`` result, in event order.

    With ``workers`` > 1 the events run on a thread pool (numpy and scipy release the GIL), at most
    ``2 * workers`` ahead of the one consumed. Every method sees the original take, never another
    event's fill, so the answers, recorded in event order, are the serial ones bit for bit (unless
    the time limit is reached, which depends on timing anyway). Closing the generator cancels the
    events not started.
    """
    def job(i: int):
        return _solve_event(spec, canvas, events[i], prior, per_event[i], frames, clock, i)

    if workers == 1 or len(events) < 2:
        for i in range(len(events)):
            yield job(i)
        return
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fill")
    pending: deque = deque()
    upcoming = iter(range(len(events)))
    try:
        for i in itertools.islice(upcoming, 2 * workers):
            pending.append(pool.submit(job, i))
        while pending:
            result = pending.popleft().result()
            for i in itertools.islice(upcoming, 1):
                pending.append(pool.submit(job, i))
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
    local = take.crop(lo, hi)
    gaps = tuple(replace(g, start=g.start - lo, stop=g.stop - lo, take_frames=hi - lo) for g in event.gaps)
    return local, GapEvent(gaps)


def _answer(spec: Method, take: Take, event: GapEvent, prior, parsed) -> tuple[EventFill | None, str]:
    try:
        return spec.run(take, event, prior, parsed), ""
    except CannotFill as error:
        return None, str(error)


def _late_answer(take: Take, event: GapEvent) -> tuple[EventFill | None, str]:
    """``LATE_METHODS`` in turn, each filling what the ones before left missing."""
    out, why, used = None, "", []
    for name in LATE_METHODS:
        answer, reason = _answer(METHODS[name], take, event, None, METHODS[name].parse({}))
        if answer is None:
            why = why or reason
            continue
        values = np.asarray(answer.positions, dtype=np.float64)
        if out is None:
            out = np.full(values.shape, np.nan)
        todo = ~np.isfinite(out).all(axis=2) & np.isfinite(values).all(axis=2)
        if todo.any():
            out[todo] = values[todo]
            used.append(name)
    if out is None:
        return None, why
    return EventFill(out, method="+".join(used) or LATE_METHODS[0]), ""


@dataclass
class _Record:
    """What happened to one requested gap (filled in as its planned part is filled)."""

    gap: Gap
    method: str
    reason: str = ""  # why samples stay missing (support, max gap, the method's own reason)
    seconds: float = 0.0
    info: dict = field(default_factory=dict)
    edge_seconds: np.ndarray | None = None  # seconds from data per sample, edge gaps only


class Canvas:
    """The fill under way: which part of each gap is filled (``plan``), the events' answers
    (``record``), then the projection, confidence and reports (``finish``).

    ``missing`` is the take's mask, computed once per ``fill`` call (per event made long takes with
    many gaps quadratic); every event's answer is judged against the original take.
    """

    def __init__(self, take: Take, method: str):
        self.take, self.method = take, method
        self.missing = take.missing
        self.observed = ~self.missing
        self.segments = take.segments
        self.positions = take.positions.copy()
        self.filled = np.zeros(self.missing.shape, dtype=bool)
        self.confidence = self.observed.astype(np.float64)
        self.records: dict[Gap, _Record] = {}
        self.planned: dict[Gap, Gap] = {}  # planned part -> requested gap
        self.holes: dict[Gap, np.ndarray] = {}  # planned part -> samples not to fill (interior gaps)

    def skip(self, gap: Gap, reason: str) -> None:
        self.records[gap] = _Record(gap, self.method, reason)

    def plan(self, gaps: list[Gap]) -> list[Gap]:
        """The parts of ``gaps`` that may be filled: an edge gap is cut to its supported run next to
        the data; an interior gap keeps its extent, its unsupported samples noted as holes."""
        planned = []
        for gap in gaps:
            if gap in self.records:
                continue
            ok, why = allowed(self.segments, self.observed, gap, self.take.rate, self.take.first_frame)
            record = self.records[gap] = _Record(gap, self.method, why)
            if gap.is_edge:
                record.edge_seconds = seconds_to_data(gap, self.take.rate)
            part = _supported_part(gap, ok)
            if part is None:
                continue
            self.planned[part] = gap
            if not gap.is_edge and not ok.all():
                self.holes[part] = ~ok
            planned.append(part)
        return planned

    def view(self, event: GapEvent) -> tuple[Take, GapEvent]:
        """The take as the method sees it for ``event``: cropped so that an edge gap cut short still
        touches the take's edge, and the event in the cropped frames."""
        n = self.take.n_frames
        lo = min([g.start for g in event.gaps if self.planned[g].at_start and not g.at_start], default=0)
        hi = max([g.stop for g in event.gaps if self.planned[g].at_end and not g.at_end], default=n)
        if lo == 0 and hi == n:
            return self.take, event
        lo, hi = min(lo, event.start), max(hi, event.stop)
        view = self.take.crop(lo, hi)
        shifted = GapEvent(tuple(Gap(g.marker, g.start - lo, g.stop - lo, hi - lo) for g in event.gaps))
        return view, shifted

    def record(self, event: GapEvent, answer: EventFill | None, seconds: float, reason: str) -> None:
        """Write the answer's values into the missing, supported samples of the event's gaps."""
        markers = list(event.markers)
        values = conf = None
        if answer is not None:
            values = np.asarray(answer.positions, dtype=np.float64)
            expected = (event.stop - event.start, len(markers), 3)
            if values.shape != expected:
                raise ValueError(f"method returned shape {values.shape} for an event of shape {expected}")
            conf = np.clip(np.asarray(answer.confidence, dtype=np.float64), 0.0, 1.0) \
                if answer.confidence is not None else event_confidence(event, self.take.rate)
        for part in event.gaps:
            record = self.records[self.planned[part]]
            record.seconds, record.method = seconds, (answer.method or self.method) if answer else self.method
            if answer is None:
                record.reason = reason + (f"; {record.reason}" if reason and record.reason else record.reason)
                continue
            record.info = dict(answer.info)
            column, rows = markers.index(part.marker), slice(part.start - event.start, part.stop - event.start)
            got = values[rows, column]
            ok = np.isfinite(got).all(axis=1) & self.missing[part.start:part.stop, part.marker]
            if part in self.holes:
                ok &= ~self.holes[part]
            own = answer.reasons.get(part.marker, "")
            if not ok.any() and own:  # the method's reason first, then why the rest is not tried
                record.reason = own + (f"; {record.reason}" if record.reason else "")
            elif not ok.all() and not record.reason:
                record.reason = own
            frames = np.arange(part.start, part.stop)[ok]
            self.positions[frames, part.marker] = got[ok]
            self.filled[frames, part.marker] = True
            self.confidence[frames, part.marker] = conf[rows, column][ok]

    def finish(self, min_confidence: float | None):
        """Project every fill onto the distance ranges, lower the confidence, report every gap."""
        markers = np.flatnonzero(self.filled.any(axis=0))
        self.positions = project(self.positions, self.filled, self.segments, markers)
        over = range_excess(self.positions, self.segments, markers, frames=self.filled.any(axis=1))  # filled samples only matter
        broken = self.filled & (over > BREAK_MM)
        if broken.any():  # no fill of these samples keeps the learned distances: never output one
            self.positions[broken] = np.nan
            self.filled[broken] = False
            self.confidence[broken] = 0.0
            for record in self.records.values():
                gap = record.gap
                hit = broken[gap.start:gap.stop, gap.marker]
                if hit.any() and not record.reason:
                    first = gap.start + int(np.flatnonzero(hit)[0]) + self.take.first_frame
                    record.reason = (f"{int(hit.sum())} sample(s) from frame {first} on would break the "
                                     f"distances to its segment by more than {BREAK_MM:g} mm: left missing")
        reports = [self._report(record, over, min_confidence) for record in self.records.values()]
        reports.sort(key=lambda r: (self.take.labels.index(r.marker), r.start))
        return self.positions, self.filled, self.confidence, reports

    def _report(self, record: _Record, over: np.ndarray, min_confidence: float | None) -> GapReport:
        gap = record.gap
        rows = slice(gap.start, gap.stop)
        filled = self.filled[rows, gap.marker]
        info = dict(record.info)
        if filled.any():
            counts = partner_counts(self.segments, self.observed, gap.marker, rows)
            seconds = record.edge_seconds if record.edge_seconds is not None else np.zeros(gap.length)
            conf = self.confidence[rows, gap.marker] * plausibility_factor(over[rows, gap.marker], counts, seconds)
            self.confidence[rows, gap.marker] = np.where(filled, conf, self.confidence[rows, gap.marker])
            info.update(confidence_mean=round(float(conf[filled].mean()), 4),
                        confidence_min=round(float(conf[filled].min()), 4),
                        range_excess_max_mm=round(float(over[rows, gap.marker][filled].max()), 3),
                        unsupported_samples=int((counts[filled] == 0).sum()))
            info["low_confidence"] = info["confidence_mean"] < LOW_CONFIDENCE
            if min_confidence is not None and info["confidence_mean"] < min_confidence:
                record.reason = (f"confidence {info['confidence_mean']:.2f} is below the minimum "
                                 f"{min_confidence:g}: left unfilled")
                frames = np.arange(gap.start, gap.stop)[filled]
                self.positions[frames, gap.marker] = np.nan
                self.filled[frames, gap.marker] = False
                self.confidence[frames, gap.marker] = 0.0
        done = bool((self.filled[rows, gap.marker] | self.observed[rows, gap.marker]).all())
        reason = "" if done else (record.reason or "method returned no value for some samples")
        return GapReport(self.take.labels[gap.marker], gap.start, gap.stop, record.method, done, record.seconds,
                         reason, info, low_confidence=bool(done and info.get("low_confidence")))


def _supported_part(gap: Gap, ok: np.ndarray) -> Gap | None:
    """The gap, or for an edge gap the run of ``ok`` samples next to the observed side (None if empty)."""
    if ok.all():
        return gap
    if gap.at_start and gap.at_end:
        return None
    if gap.at_start:
        bad = np.flatnonzero(~ok)[-1]
        start, stop = gap.start + bad + 1, gap.stop
    elif gap.at_end:
        bad = np.flatnonzero(~ok)[0]
        start, stop = gap.start, gap.start + bad
    else:
        return gap
    return Gap(gap.marker, int(start), int(stop), gap.take_frames) if stop > start else None
