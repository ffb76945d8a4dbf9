"""``auto``: per gap event, the method that fills the same gap best in nearby observed data.

Self-validation: the event's gap pattern (same markers, same lengths, same relative timing) is
hidden in up to ``trials`` windows of the same take, as close as possible to the event, where those
markers are observed throughout with at least ``TRIAL_MARGIN_SECONDS`` of data each side (for an
edge event the take is cropped so that the trial touches the same edge). Every registered candidate
(linear, spline, rigid, pca, datadriven, and kinematic for a one-marker event unless the markers
carrying it deform across the event by more than ``DEFORMATION_RATIO`` times the most they did in
any trial; unregistered ones are skipped) fills every trial, and its
error there (mean Euclidean distance to the hidden truth, per marker) ranks it.

``mode``:
- ``"blend"`` (default): per marker, the validated candidates' fills averaged with weights
  error ** -4 (``BLEND_POWER``): the clearly best candidate dominates, close ones share. The error
  of a candidate is its mean over all the event's markers (per-marker errors from three short
  trials are noisy), or the marker's own where the candidate failed another marker;
- ``"marker"``: each marker of the event takes the candidate with the lowest validation error for
  that marker (a candidate that left any of its trial samples unfilled ranks last): no averaging,
  every filled sample holds one method's values and the report (and the file's fill record) names
  that method, for work that must state how each sample was made;
- ``"event"``: the same with one candidate for the whole event, the lowest error over all its
  trial samples.
Both were measured as accurate as the blend on c3d41 limbs and a little less on real occlusion
masks and gait_pig (docs/measurements.md), so ``blend`` stays the default.
Samples the chosen candidates cannot fill (CannotFill, edge gaps) go to the next candidate in that
marker's ranking; interior samples no candidate filled are interpolated linearly at the end (always
possible with data on both sides). Validated candidates are ranked by their validation error plus
``PLAUSIBILITY_WEIGHT`` times their fill's mean excess over the take's rigid-pair distance ranges
on the event (``core.segments``).

When no window fits the event's pattern, the trials use a uniform block of the event's markers of
half the length (then a quarter, down to ``MIN_TRIAL_SECONDS``) and the diagnostics say so; such
shortened trials only rule out candidates that fail them, and the others are used in the fixed
fallback order (``FALLBACK``, or ``FALLBACK_SINGLE`` for one marker), so the candidates are tried in
that order and those after the first one that fills every trial are not tried; when even that
fails the candidates are used in that order.

Candidates are ranked and weighted by their validation errors times ``CALIBRATION`` (a prior
preference); diagnostics and confidence use the errors as measured. The measurements behind
``FALLBACK``, ``GROWTH``, ``CALIBRATION``, ``BLEND_POWER``, the blend and the pooling:
docs/measurements.md.

Confidence per filled sample is ``exp(-e / confidence_scale)`` with ``e`` the chosen candidate's
validation error in mm at the same position of the gap (averaged over the trials), so 2 cm of
expected error gives 0.37 with the default 20 mm scale. Errors of shortened trials are extrapolated
to the event's length as ``error * (event length / trial length) ** GROWTH[method]``; without any trial, ``fill``'s default distance-to-border confidence is halved.

Diagnostics (``EventFill.info``): ``auto_choice`` (marker -> methods holding its values, dominant
first), ``auto_weights`` (marker -> blend weights), ``auto_validation_mm`` (method ->
mean trial error, None where it failed a trial or was not tried), ``auto_validation_mm_per_marker``, ``auto_trials``,
``auto_trial_seconds`` and ``auto_note`` (fallbacks, candidate failures).
"""
from __future__ import annotations

import threading
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from numbers import Integral, Real
from typing import Callable, ClassVar

import numpy as np

from ..arrays import column_runs, window_starts
from ..confidence import from_error, unvalidated
from ..constraints import Interval, Labels, StrOptions
from ..fill import METHODS, CannotFill, EventFill, for_method, register_method
from ..gaps import Gap, GapEvent, group_events
from ..plausible import range_excess
from ..take import Take
from ..take_cache import ANSWERS, VALIDATIONS
from .linear import fill_linear

CANDIDATES = ("linear", "spline", "rigid", "pca", "datadriven")
# One-marker events also try the kinematic fill (the marker's segment turned relative to its parent
# across the gap): better single-marker fills at 30 and 120 Hz, no worse elsewhere; for events of
# several markers it made some cells worse (docs/measurements.md).
CANDIDATES_SINGLE = CANDIDATES + ("kinematic",)
# Used without validation (and to break ties), best first on the c3d41 evaluation at 30 Hz.
FALLBACK = ("datadriven", "pca", "rigid", "spline", "linear")
FALLBACK_SINGLE = ("rigid", "pca", "datadriven", "spline", "linear")
TRIALS = 3
TRIAL_MARGIN_SECONDS = 0.25
MIN_TRIAL_SECONDS = 0.25
CONFIDENCE_SCALE_MM = 20.0
# How each method's error grows with gap length, error ~ length**g, used only to extrapolate
# shortened trials to the event's length.
GROWTH = {"linear": 0.85, "spline": 1.3, "rigid": 0.7, "pca": 0.0, "datadriven": -0.2}
DEFAULT_GROWTH = 0.5
# Ranking and blend weights use validation errors multiplied by these: a prior preference (three
# short trials give noisy errors). Re-measure when a candidate changes.
CALIBRATION = {"datadriven": 0.65}
MODES = ("blend", "marker", "event")
# blend weights error ** -BLEND_POWER: the clearly best candidate dominates, close ones share.
BLEND_POWER = 4.0
# Candidates whose validation error is above RULE_OUT x the best one's for every marker skip the later
# trials and the event (their blend weight would be below RULE_OUT ** -BLEND_POWER = 0.4 % of the
# best's); when one candidate is left, validation stops. Judged from RULE_OUT_AFTER trials: after one,
# errors of 0.5 s trials are too noisy (c3d41 --quick, 85_02 right leg 0.5 s: spline ruled out,
# auto 1.54 -> 3.69 cm).
RULE_OUT = 4.0
RULE_OUT_AFTER = 2
# mm: a candidate this close to the hidden truth in every trial (every marker) ends the search for a
# better one: the candidates after it in CANDIDATES (the costlier ones) are not tried. About the noise
# of optical markers; gaps of a few samples (squat.c3d: 16 of its 28 events are 1-3 frames) then cost
# the interpolators only. Judged on the first trial alone it picked linear for a foot marker that was
# still in that trial but not in the gap (c3d41 --quick 30 Hz, 85_02 RMT5 0.5 s: 0.38 -> 9.6 cm).
GOOD_ENOUGH_MM = 1.0
# Ranking adds this many mm of score per mm of a candidate's mean excess over the take's rigid-pair
# distance ranges on the event: validation error and plausibility together.
PLAUSIBILITY_WEIGHT = 1.0
# The kinematic fill carries a marker whose segment is seen with the segment's other markers, as if
# rigid. Where those deform across a one-marker event by more than this times the most they did
# across any trial, the trials understate its error there and it is left out (docs/evaluation.md).
DEFORMATION_RATIO = 1.5


@dataclass(frozen=True)
class Trial:
    """The event's pattern shifted to start at ``start`` in the take cropped to [lo, hi)."""

    start: int
    lo: int
    hi: int


def find_trials(take: Take, event: GapEvent, span: int, count: int = TRIALS,
                margin: int | None = None) -> list[Trial]:
    """Up to ``count`` non-overlapping windows of ``span`` samples, closest to the event first, where
    the event's markers are observed throughout with ``margin`` samples of data each side (only on
    the sides the event itself has data: an edge event's trials are cropped to the same edge)."""
    if margin is None:
        margin = max(2, int(round(TRIAL_MARGIN_SECONDS * take.rate)))
    n = take.n_frames
    at_start, at_end = event.start == 0, event.stop == n
    if at_start and at_end:
        return []
    before = 0 if at_start else margin
    after = 0 if at_end else margin
    observed = ~take.missing[:, list(event.markers)].any(axis=1)
    starts = window_starts(observed, before + span + after) + before
    if at_start:  # the crop starts at the trial; keep the real event out of it
        starts = starts[starts >= event.stop]
    if at_end:
        starts = starts[starts + span <= event.start]
    if starts.size == 0:
        return []
    distance = np.where(starts + span <= event.start, event.start - (starts + span), starts - event.stop)
    chosen: list[int] = []
    for a in starts[np.argsort(distance, kind="stable")]:
        if all(abs(int(a) - b) >= span for b in chosen):
            chosen.append(int(a))
            if len(chosen) == count:
                break
    return [Trial(a, a if at_start else 0, a + span if at_end else n) for a in chosen]


def _run(name: str, take: Take, event: GapEvent, prior, options: dict) -> tuple[np.ndarray | None, str]:
    """A candidate's positions for the event window (NaN where unfilled), or None and why."""
    try:
        answer = METHODS[name](take, event, prior=prior, **for_method(name, options))
    except CannotFill as error:
        return None, str(error)
    except Exception as error:  # a candidate's failure must not stop auto; it is reported
        return None, f"{type(error).__name__}: {error}"
    return np.asarray(answer.positions, dtype=np.float64), ""


def _trial_take(take: Take, trial: Trial, markers: list[int], pattern: np.ndarray,
                positions: np.ndarray | None = None):
    """The take cropped to the trial with the pattern hidden at it, the trial's event, and the truth.

    ``positions``: for a trial of the whole take, a copy of its positions with no other pattern
    hidden, in which this one is hidden (``TrialTakes``); default a new copy of the trial's frames."""
    span = pattern.shape[0]
    a = trial.start - trial.lo
    truth = take.positions[trial.start:trial.start + span][:, markers]  # fancy indexing: a copy
    if positions is None:
        positions = take.positions[trial.lo:trial.hi].copy()
    _hide(positions, a, markers, pattern)
    trial_take = take.with_positions(positions, same_segments=True)
    if trial.lo == 0 and trial.hi == take.n_frames:  # the methods' take-wide sums once per event, not per trial
        trial_take.cache.derive(take, slice(a, a + span))
    return trial_take, _pattern_event(pattern, markers, a, trial_take.n_frames), truth


def _hide(positions: np.ndarray, start: int, markers: list[int], pattern: np.ndarray) -> None:
    """NaN, in place, at the samples of ``pattern`` (frames, markers) from frame ``start`` on."""
    block = positions[start:start + pattern.shape[0]]
    block[:, markers] = np.where(pattern[..., None], np.nan, block[:, markers])


class TrialTakes:
    """The trial takes of one event's validation (``_trial_take``), each made when first asked for
    and then kept with its cache, which the candidates share.

    The trials of the whole take (not cropped to an edge) share one copy of its positions: asking
    for one hides its pattern there and puts back the samples of the one asked for before, so a
    trial costs its pattern's samples rather than a copy of the take. A trial take of the whole take
    is therefore valid until another trial is asked for (``validate`` uses one at a time); what
    its cache holds was computed while its own pattern was hidden and stays true of it."""

    def __init__(self, take: Take, trials: list[Trial], markers: list[int], pattern: np.ndarray):
        self.take, self.trials, self.markers, self.pattern = take, trials, markers, pattern
        self._made: dict[int, tuple] = {}
        self._positions: np.ndarray | None = None  # the shared copy of the whole take's positions
        self._shown: int | None = None  # the trial whose pattern it holds

    def __getitem__(self, k: int) -> tuple:
        trial = self.trials[k]
        if trial.lo != 0 or trial.hi != self.take.n_frames:  # an edge trial: a crop of its own
            if k not in self._made:
                self._made[k] = _trial_take(self.take, trial, self.markers, self.pattern)
            return self._made[k]
        if self._shown != k:
            if self._positions is None:
                self._positions = self.take.positions.copy()
            elif self._shown is not None:
                shown = self.trials[self._shown].start
                rows = slice(shown, shown + self.pattern.shape[0])
                self._positions[rows] = self.take.positions[rows]
            if k in self._made:
                _hide(self._positions, trial.start, self.markers, self.pattern)
            self._shown = k
        if k not in self._made:
            self._made[k] = _trial_take(self.take, trial, self.markers, self.pattern, self._positions)
        return self._made[k]


def _pattern_event(pattern: np.ndarray, markers: list[int], start: int, n_frames: int) -> GapEvent:
    """The gap event of ``pattern`` (frames, markers) hidden from frame ``start`` on: its runs as gaps
    (what ``find_gaps`` finds in the trial take's hidden mask, without scanning the take). The
    pattern's first and last rows hold hidden samples, so the event spans it exactly."""
    columns, starts, stops = column_runs(pattern)
    gaps = [Gap(markers[c], start + int(b), start + int(e), n_frames) for c, b, e in zip(columns, starts, stops)]
    return group_events(sorted(gaps, key=lambda g: (g.marker, g.start)))[0]


@dataclass(frozen=True)
class Shortcuts:
    """When validation may stop early (``validate``): ``rule_out`` x the best error, a cheap
    candidate within ``good_enough`` mm, and (for shortened trials, where only failures count) the
    first candidate in the ``first_filling`` order to fill every trial; None turns each off."""

    rule_out: float | None = None
    good_enough: float | None = None
    first_filling: tuple[str, ...] | None = None


def validate(take: Take, event: GapEvent, names, trials: list[Trial], pattern: np.ndarray, prior,
             options: dict, shortcuts: Shortcuts = Shortcuts()) -> tuple[dict[str, np.ndarray], list[str]]:
    """Per candidate, errors (trials, pattern frames, markers) in mm at the hidden samples (NaN
    elsewhere and in trials it did not run, inf where it left a hidden sample unfilled); and notes.

    ``good_enough``: once a candidate's mean error in the first trial is at most this (mm) for every
    marker, the candidates after it (``CANDIDATES`` lists the cheap ones first) are not tried, as
    long as it stays that good in every trial; where it does not, they are tried on every trial.
    ``rule_out``: from the ``RULE_OUT_AFTER``-th trial on, candidates whose score (``pooled``
    calibrated mean error so far) exceeds ``rule_out`` times the best for every marker skip the later
    trials (see ``RULE_OUT``); validation stops when one candidate is left.
    ``first_filling``: the candidates are run in this order (``by_fallback``'s), each on every trial,
    until one has filled every hidden sample of every trial and the next one's place in the order is
    after its own: ranked by that order, the later ones could only hold samples it leaves unfilled
    on the event. The others are not tried (no errors, as if they had failed).
    """
    rule_out, good_enough = shortcuts.rule_out, shortcuts.good_enough
    errors = {name: np.full((len(trials),) + pattern.shape, np.nan) for name in names}
    notes: list[str] = []
    made = TrialTakes(take, trials, list(event.markers), pattern)  # made when first used: validation may stop early

    def run_trial(name: str, k: int) -> None:
        """Fill trial k with the candidate, its errors in ``errors[name][k]``."""
        trial_take, trial_event, truth = made[k]
        got, why = _run(name, trial_take, trial_event, prior, options)
        err = np.full(pattern.shape, np.inf)
        if got is not None:
            err = np.linalg.norm(got - truth, axis=2)
            err[np.isnan(err)] = np.inf
        elif why and f"{name}: {why}" not in notes:
            notes.append(f"{name}: {why}")
        err[~pattern] = np.nan
        errors[name][k] = err

    def run(name: str, k: int) -> bool:
        """``run_trial``; True when the candidate came within ``good_enough`` there."""
        run_trial(name, k)
        return good_enough is not None and bool((_marker_scores(errors[name][k:k + 1]) <= good_enough).all())

    if shortcuts.first_filling is not None:
        return _first_filling(names, len(trials), shortcuts.first_filling, errors, notes, run_trial)
    active, skipped, good = list(names), [], None
    for k in range(len(trials)):
        if k > 0 and len(active) == 1 and not skipped:
            break
        for c, name in enumerate(active):
            if run(name, k) and k == 0 and c + 1 < len(active):
                good, skipped, active = name, active[c + 1:], active[:c + 1]
                break
        if skipped and not np.all(_marker_scores(errors[good][k:k + 1]) <= good_enough):
            for name in skipped:  # the cheap candidate was not good here: try the others everywhere
                for earlier in range(k + 1):
                    run(name, earlier)
            active, skipped = active + skipped, []
        if rule_out is not None and k + 1 >= RULE_OUT_AFTER and not skipped:
            active = _survivors(errors, active, rule_out)
    if skipped:
        notes.append(f"{good} within {good_enough:g} mm in every trial: {', '.join(skipped)} not tried")
    return errors, notes


def _first_filling(names: list[str], count: int, order: tuple[str, ...], errors: dict[str, np.ndarray],
                   notes: list[str], run_trial: Callable[[str, int], None]) -> tuple[dict, list[str]]:
    """``validate`` with ``first_filling``: the candidates in ``order`` (ties, and those not in it,
    last, in ``names`` order) on every trial, stopping after the first that filled them all when the
    next one's place is after its own (``by_fallback`` would weight it 100 ** -BLEND_POWER less)."""
    place = {n: (order.index(n) if n in order else len(order)) for n in names}
    queue = sorted(names, key=lambda n: place[n])
    for i, name in enumerate(queue):
        for k in range(count):
            run_trial(name, k)
        rest = queue[i + 1:]
        if rest and np.isfinite(_marker_scores(errors[name])).all() and place[rest[0]] > place[name]:
            notes.append(f"{name} filled every shortened trial: {', '.join(rest)} not tried")
            break
    return errors, notes


def _survivors(errors: dict[str, np.ndarray], names: list[str], rule_out: float) -> list[str]:
    """The candidates within ``rule_out`` times the best score for at least one marker."""
    calibration = np.array([CALIBRATION.get(n, 1.0) for n in names])[:, None]
    scores = pooled(np.array([_marker_scores(errors[n]) for n in names]) * calibration)
    best = scores.min(axis=0)
    keep = (scores <= rule_out * np.maximum(best, 1e-6)).any(axis=1) & np.isfinite(scores).any(axis=1)
    return [n for n, k in zip(names, keep) if k] or list(names)


def _marker_scores(errors: np.ndarray) -> np.ndarray:
    """Mean error per marker over the trials run and hidden samples (inf if any sample was unfilled)."""
    scores = []
    for j in range(errors.shape[2]):
        values = errors[:, :, j][~np.isnan(errors[:, :, j])]
        scores.append(float(values.mean()) if values.size else np.inf)
    return np.array(scores)


class Completion:
    """A validation computed when first asked for, once (thread-safe: events run on a pool)."""

    def __init__(self, compute: Callable[[], "Validation"]):
        self._compute, self._lock, self._done = compute, threading.Lock(), None

    def __call__(self) -> "Validation":
        with self._lock:
            if self._done is None:
                self._done = self._compute()
            return self._done


@dataclass
class Validation:
    """What the trials measured for one event."""

    names: list[str]  # candidates
    trials: list[Trial]
    pattern: np.ndarray  # the hidden pattern of every trial (the event's, or a shortened block)
    matched: bool  # True when the trials use the event's own pattern and length
    ratio: float  # event length / trial length
    errors: dict[str, np.ndarray]  # per candidate (trials, pattern frames, markers), see ``validate``
    notes: list[str]
    # Shortened trials whose search stopped at the first candidate that filled them (``validate``'s
    # ``first_filling``): the validation of every candidate, for an event that needs the others.
    complete: Completion | None = None

    def scores(self, count: int | None = None, calibrated: bool = True) -> np.ndarray:
        """(candidates, markers) error in mm extrapolated to the event's length, from the first
        ``count`` trials (all by default), times ``CALIBRATION`` unless ``calibrated`` is False;
        inf without trials or where a candidate failed one."""
        n_markers = self.pattern.shape[1]
        if not self.trials:
            return np.full((len(self.names), n_markers), np.inf)
        growth = np.array([GROWTH.get(n, DEFAULT_GROWTH) for n in self.names])[:, None]
        calibration = np.array([CALIBRATION.get(n, 1.0) if calibrated else 1.0 for n in self.names])[:, None]
        raw = np.array([_marker_scores(self.errors[n][:count]) for n in self.names])
        return raw * self.ratio ** growth * calibration


def self_validate(take: Take, event: GapEvent, names: list[str], trials: int = TRIALS, prior=None,
                  options: dict | None = None) -> Validation:
    """Find trial windows for the event (shortening them when none fits) and fill them with every
    candidate."""
    options = options or {}
    pattern = event.mask()
    span = pattern.shape[0]
    notes: list[str] = []
    found = find_trials(take, event, span, trials)
    trial_pattern, ratio = pattern, 1.0
    if not found:
        short = span // 2
        while not found and short >= max(2, int(round(MIN_TRIAL_SECONDS * take.rate))):
            found = find_trials(take, event, short, trials)
            if found:
                trial_pattern = np.ones((short, pattern.shape[1]), dtype=bool)
                ratio = span / short
                notes.append(f"no {span / take.rate:.2f} s window for validation; trials of {short / take.rate:.2f} s")
            short //= 2
    errors: dict[str, np.ndarray] = {}
    if found and trial_pattern is pattern and "kinematic" in names and not _segment_as_rigid(take, event, found, span):
        names = [n for n in names if n != "kinematic"]
        notes.append("kinematic: the marker's segment deforms more across the gap than in the trials; not tried")
    if found:
        # Shortened trials rank by the fixed order, not by error: there only failures rule out.
        matched = trial_pattern is pattern
        errors, failures = validate(take, event, names, found, trial_pattern, prior, options,
                                    Shortcuts(RULE_OUT, GOOD_ENOUGH_MM) if matched
                                    else Shortcuts(first_filling=fallback_order(event)))
        if not matched and any(np.isnan(errors[n]).all() for n in names):  # some not tried
            validation = Validation(names, found, trial_pattern, False, ratio, errors, notes + failures)

            def every_candidate() -> Validation:
                every, failed = validate(take, event, names, found, trial_pattern, prior, options)
                return replace(validation, errors=every, notes=notes + failed, complete=None)
            validation.complete = Completion(every_candidate)
            return validation
        notes += failures
    else:
        notes.append("no window for validation; fallback order "
                     + " > ".join(n for n in fallback_order(event) if n in names))
    return Validation(names, found, trial_pattern, trial_pattern is pattern, ratio, errors, notes)


def _segment_as_rigid(take: Take, event: GapEvent, trials: list[Trial], span: int) -> bool:
    """False when the one marker of the event is carried by markers of its segment (``kinematic``)
    that deform across the event by more than ``DEFORMATION_RATIO`` times the most they did across
    any of the trials."""
    if len(event.markers) != 1:
        return True
    from . import kinematic  # the candidate's own module: loaded for its trials anyway, not with auto

    at = slice(event.start, event.stop)
    carriers = kinematic.carrying_markers(take, kinematic.take_chain(take), event.markers[0], at)
    if carriers is None:
        return True
    most = max(kinematic.deformation(take.positions, carriers, slice(t.start, t.start + span)) for t in trials)
    return kinematic.deformation(take.positions, carriers, at) <= DEFORMATION_RATIO * max(most, GOOD_ENOUGH_MM)


def pooled(scores: np.ndarray) -> np.ndarray:
    """Each candidate's mean error over the event's markers, kept per marker where it is infinite
    (per-marker errors from a few short trials are noisy)."""
    mean = np.repeat(scores.mean(axis=1, keepdims=True), scores.shape[1], axis=1)
    return np.where(np.isfinite(mean), mean, scores)


def default_candidates(event: GapEvent) -> tuple[str, ...]:
    """``CANDIDATES_SINGLE`` for a one-marker event, else ``CANDIDATES``."""
    return CANDIDATES_SINGLE if len(event.markers) == 1 else CANDIDATES


def fallback_order(event: GapEvent) -> tuple[str, ...]:
    """``FALLBACK_SINGLE`` for a one-marker event, else ``FALLBACK``."""
    return FALLBACK_SINGLE if len(event.markers) == 1 else FALLBACK


def by_fallback(names: list[str], scores: np.ndarray, order: tuple[str, ...] = FALLBACK) -> np.ndarray:
    """Scores that rank the candidates which filled their trials in ``FALLBACK`` order (each one
    100x the previous, so a blend is in effect a pick), keeping inf for those that failed.

    Used when the trials had to be shortened: a ranking extrapolated from short trials is less
    reliable than the fixed order.
    """
    place = np.array([order.index(n) if n in order else len(order) for n in names], dtype=float)
    return np.where(np.isfinite(scores), 100.0 ** place[:, None], np.inf)


def rank(names: list[str], scores: np.ndarray, mode: str = "marker",
         order: tuple[str, ...] = FALLBACK) -> list[list[int]]:
    """Per marker, candidate indices best first (ties, e.g. all inf, in ``order``)."""
    fallback_rank = {n: (order.index(n) if n in order else len(order)) for n in names}
    if mode == "event":
        scores = np.repeat(scores.mean(axis=1, keepdims=True), scores.shape[1], axis=1)
    return [sorted(range(len(names)), key=lambda c: (scores[c, j], fallback_rank[names[c]]))
            for j in range(scores.shape[1])]


@dataclass(frozen=True)
class BlendRule:
    """How ``combine`` blends: weights error ** -power over the ``top`` best candidates (None: all),
    leaving out those above ``rule_out`` times the best error."""

    power: float = BLEND_POWER
    top: int | None = None
    rule_out: float | None = RULE_OUT


def combine(pattern: np.ndarray, names: list[str], scores: np.ndarray, ranking: list[list[int]], answer,
            mode: str = "blend", rule: BlendRule = BlendRule()
            ) -> tuple[np.ndarray, np.ndarray, list[dict[int, float]]]:
    """The event's positions (frames, markers, 3) from the candidates' answers (``answer(name)`` ->
    array or None), the candidate index that filled each sample (-1 where none did; for a blend,
    its best candidate) and per marker the blend weights {candidate: weight}.

    Each marker takes its best candidate's values (``blend``: the mean of the ``top`` best validated
    candidates weighted by error ** -power, leaving out those above ``rule_out`` times the best
    error, which are not run), then any samples still missing from the next candidates in its ranking.
    """
    power, top, rule_out = rule.power, rule.top, rule.rule_out
    n_markers = pattern.shape[1]
    out = np.full(pattern.shape + (3,), np.nan)
    source = np.full(pattern.shape, -1)
    weights: list[dict[int, float]] = [{} for _ in range(n_markers)]
    for j in range(n_markers):
        if mode == "blend" and np.isfinite(scores[:, j]).any():
            usable = [c for c in ranking[j] if np.isfinite(scores[c, j])][:top]
            if rule_out is not None:
                usable = [c for c in usable if scores[c, j] <= rule_out * max(scores[usable[0], j], 1e-6)]
            stack = [(max(scores[c, j], 1e-6) ** -power, answer(names[c])) for c in usable]
            stack = [(w, a[:, j]) for w, a in stack if a is not None]
            if stack:
                values = np.stack([a for _, a in stack])
                w = np.array([w for w, _ in stack])[:, None] * np.isfinite(values).all(axis=2)
                total = w.sum(axis=0)
                blended = (np.nan_to_num(values) * w[:, :, None]).sum(axis=0) / np.where(total > 0, total, 1.0)[:, None]
                rows_ok = (total > 0) & pattern[:, j]
                out[rows_ok, j] = blended[rows_ok]
                source[rows_ok, j] = usable[0]
                share = np.array([wt for wt, _ in stack])
                weights[j] = {c: float(x) for c, x in zip(usable, share / share.sum())}
        for c in ranking[j]:
            todo = pattern[:, j] & np.isnan(out[:, j]).any(axis=1)
            if not todo.any():
                break
            values = answer(names[c])
            if values is None:
                continue
            ok = todo & np.isfinite(values[:, j]).all(axis=1)
            out[ok, j] = values[ok, j]
            source[ok, j] = c
    return out, source, weights


@dataclass(frozen=True)
class AutoOptions:
    """candidates: method names (default ``CANDIDATES``, for one-marker events ``CANDIDATES_SINGLE``); trials: validation windows; mode: one of
    ``MODES``; confidence_scale: mm of validation error at which confidence is exp(-1); passed: the
    candidates' own options, each handed the ones it accepts."""

    _parameter_constraints: ClassVar[dict] = {
        "candidates": [Labels(), None],
        "trials": [Interval(Integral, 1, None, closed="left")],
        "mode": [StrOptions(MODES)],
        "confidence_scale": [Interval(Real, 0, None, closed="neither")],
        "share_trials": [bool],
    }

    candidates: tuple[str, ...] | None = None
    trials: int = TRIALS
    mode: str = "blend"
    confidence_scale: float = CONFIDENCE_SCALE_MM
    share_trials: bool = True
    passed: dict = field(default_factory=dict)


def _pattern_key(event: GapEvent) -> tuple:
    """What a validation depends on besides the take: markers, gap pattern, which edges it touches."""
    mask = event.mask()
    gaps = event.gaps
    return (event.markers, mask.shape, np.packbits(mask).tobytes(),
            any(g.at_start for g in gaps), any(g.at_end for g in gaps))


class SharedValidations:
    """One validation per gap pattern for the events of one ``fill`` call.

    Events with the same markers and gap pattern (squat.c3d: 28 events, 15 patterns; a long take
    with recurring occlusions far fewer) use the validation of the first of them in event order,
    measured in its neighbourhood. Per-call state, thread-safe: with events on a thread pool a later
    event waits for its pattern's first event (started before it), so the result is the serial one.
    """

    def __init__(self, events: list[GapEvent]):
        self.keys = [_pattern_key(event) for event in events]
        self.owner: dict[tuple, int] = {}  # pattern -> index of its first event
        for index, key in enumerate(self.keys):
            self.owner.setdefault(key, index)
        shared = {key for index, key in enumerate(self.keys) if self.owner[key] != index}
        self._results: dict[tuple, Future] = {key: Future() for key in shared}  # patterns of one event need none

    def validation(self, index: int, compute: Callable[[], "Validation"]) -> "Validation":
        key = self.keys[index]
        owner, future = self.owner[key], self._results.get(key)
        if future is None:
            return compute()
        if index != owner:
            shared = future.result()
            note = f"validation shared with event {owner + 1} of the fill"
            complete = shared.complete and Completion(lambda: replace(shared.complete(), notes=shared.complete().notes + [note]))
            return replace(shared, notes=shared.notes + [note], complete=complete)
        try:
            result = compute()
        except BaseException as error:
            future.set_exception(error)
            raise
        future.set_result(result)
        return result


@dataclass(frozen=True)
class PlannedEvent:
    """What ``fill_auto`` gets for one event of a ``fill`` call (``plan_validations``): the call's
    options and the validations it shares with the call's other events (per-call state, kept out
    of the options)."""

    options: AutoOptions
    shared: SharedValidations | None
    index: int


def plan_validations(take: Take, events: list[GapEvent], opts: AutoOptions) -> list[PlannedEvent]:
    """Per event of one ``fill`` call, its ``PlannedEvent``: with ``share_trials``, all holding one
    ``SharedValidations`` and the event's index."""
    shared = SharedValidations(events) if opts.share_trials else None
    return [PlannedEvent(opts, shared, index) for index in range(len(events))]


@register_method("auto", AutoOptions, delegates=True, prepare=plan_validations)
def fill_auto(take: Take, event: GapEvent, prior, opts: AutoOptions | PlannedEvent) -> EventFill:
    """Fill the event with the candidate(s) that filled the same gap best nearby (module docstring)."""
    planned = opts if isinstance(opts, PlannedEvent) else PlannedEvent(opts, None, -1)
    opts = planned.options
    names = [n for n in (opts.candidates or default_candidates(event)) if n in METHODS and n != "auto"]
    if not names:
        raise CannotFill("auto: no candidate fill method is available")
    pattern = event.mask()
    if planned.shared is not None:
        check = planned.shared.validation(planned.index, lambda: _validation(take, event, names, prior, opts))
    else:
        check = _validation(take, event, names, prior, opts)
    names, notes, scores, ranking, out, source, weights = _chosen(take, event, check, prior, opts)
    if check.complete is not None and not _all_from_validated(pattern, scores, source, opts.mode):
        check = check.complete()  # a sample needs a candidate after the first filling one
        names, notes, scores, ranking, out, source, weights = _chosen(take, event, check, prior, opts)
    closed = _interpolate_rest(take, event, out)
    if closed:
        notes.append(f"{closed} interior sample(s) no candidate filled: linear interpolation")
    measured = check.scores(calibrated=False)  # for confidence and diagnostics
    confidence = _confidence(take, event, check, names, measured, source, opts.confidence_scale)
    interpolated = (source < 0) & pattern & np.isfinite(out).all(axis=2)
    confidence[interpolated] = unvalidated(event, take.rate)[interpolated]
    choice = _choice([take.labels[m] for m in event.markers], names, ranking, source, weights)
    used_methods = sorted({m for v in choice.values() if v for m in v.split("+")}, key=lambda m: names.index(m))
    method = "auto:" + ("+".join(used_methods) if used_methods else ("linear" if closed else "none"))
    info = _diagnostics(take, event, opts.mode, names, (choice, weights), measured, check, notes)
    reasons = {}
    for j, m in enumerate(event.markers):
        if (pattern[:, j] & np.isnan(out[:, j]).any(axis=1)).any():
            reasons[m] = "no candidate could fill it: " + ("; ".join(notes) or "every candidate left it missing")
    return EventFill(out, confidence=confidence, reasons=reasons, method=method, info=info)


def _chosen(take: Take, event: GapEvent, check: Validation, prior, opts: AutoOptions) -> tuple:
    """The candidates' names, the notes, scores, ranking and ``combine``'s positions, sources and
    weights for the event."""
    names = check.names  # the validation may leave a candidate out
    notes = list(check.notes)  # the validation may be shared with other events: never changed here
    answers = Answers(take, event, prior, opts.passed, notes)
    scores = check.scores()
    if opts.mode == "blend":
        scores = pooled(scores)
    if check.trials and not check.matched:
        scores = by_fallback(names, scores, fallback_order(event))
        notes.append("shortened trials only rule out candidates; the others in fallback order")
    else:
        scores = scores + PLAUSIBILITY_WEIGHT * implausibility(take, event, names, scores, answers)
    ranking = rank(names, scores, opts.mode, fallback_order(event))
    return (names, notes, scores, ranking) + combine(event.mask(), names, scores, ranking, answers, opts.mode)


def _all_from_validated(pattern: np.ndarray, scores: np.ndarray, source: np.ndarray, mode: str) -> bool:
    """True when every gap sample holds values of a candidate with a finite score as ``rank`` sees
    it (the whole event's in ``event`` mode): ranked ahead of every candidate not tried, so the
    same as with them tried."""
    finite = np.isfinite(scores)
    if mode == "event":
        finite = np.repeat(finite.all(axis=1, keepdims=True), finite.shape[1], axis=1)
    held = finite[np.maximum(source, 0), np.arange(source.shape[1])[None, :]] & (source >= 0)
    return bool(held[pattern].all())


def _validation(take: Take, event: GapEvent, names: list[str], prior, opts: AutoOptions) -> Validation:
    """``self_validate`` of the event, once per take content (``TakeCache``): a later fill of the same
    take, e.g. in a Blender session, reuses it (a crop of a take keeps it in the whole take's cache,
    keyed by the crop). The key holds everything the trials depend on; the entry keeps the
    candidate methods and the prior alive, so their identities stay unique."""
    methods = tuple(METHODS[n] for n in names)
    cache, crop = take.cache.outermost()
    key = (crop, event, tuple(names), opts.trials, tuple(map(id, methods)), id(prior),
           repr(sorted(opts.passed.items())))
    held = cache.get(VALIDATIONS, key,
                          lambda: (self_validate(take, event, names, opts.trials, prior, opts.passed), methods, prior))
    return held[0]


class Answers:
    """Each candidate's positions for the event, computed once when first asked for."""

    def __init__(self, take: Take, event: GapEvent, prior, options: dict, notes: list[str]):
        self.take, self.event, self.prior, self.options, self.notes = take, event, prior, options, notes
        self.done: dict[str, np.ndarray | None] = {}

    def __call__(self, name: str) -> np.ndarray | None:
        if name not in self.done:
            self.done[name], why = self._answer(name)
            if self.done[name] is None and why:
                self.notes.append(f"{name} on the event: {why}")
        return self.done[name]

    def _answer(self, name: str) -> tuple[np.ndarray | None, str]:
        """``_run`` of the candidate on the event (read-only), once per take content (``TakeCache``),
        like ``_validation``."""
        method = METHODS[name]
        cache, crop = self.take.cache.outermost()
        key = (crop, self.event, name, id(method), id(self.prior), repr(sorted(for_method(name, self.options).items())))
        return cache.get(ANSWERS, key, lambda: self._run(name) + (method, self.prior))[:2]

    def _run(self, name: str) -> tuple[np.ndarray | None, str]:
        values, why = _run(name, self.take, self.event, self.prior, self.options)
        if values is not None:
            values.flags.writeable = False
        return values, why


def implausibility(take: Take, event: GapEvent, names: list[str], scores: np.ndarray, answers,
                   rule_out: float | None = RULE_OUT) -> np.ndarray:
    """(candidates, markers): the mean excess (mm) of each validated candidate's fill over the take's
    rigid-pair distance ranges (``core.segments``) on the event; 0 where not validated.

    With fewer than two validated candidates there is nothing to rank: all 0, nothing run.
    With ``rule_out``, candidates are taken best score first, and one whose score is above
    ``rule_out`` times the lowest score plus excess so far for every marker is not run (0 kept):
    excess only adds, so ``combine`` would leave it out anyway.
    """
    out = np.zeros(scores.shape)
    if np.isfinite(scores).any(axis=1).sum() < 2:  # nothing to rank against: excess changes no choice
        return out
    segments = take.segments
    markers = list(event.markers)
    if len(segments.involving(markers)) == 0:
        return out
    window = take.positions[event.start:event.stop]
    pattern = event.mask()
    bound = np.full(scores.shape[1], np.inf)  # per marker, the lowest score + excess so far
    for c in np.argsort(np.where(np.isfinite(scores), scores, np.inf).min(axis=1), kind="stable"):
        name = names[c]
        if not np.isfinite(scores[c]).any():
            continue
        if rule_out is not None and (scores[c] > rule_out * np.maximum(bound, 1e-6)).all():
            continue
        if answers(name) is None:
            continue
        z = window.copy()
        z[:, markers] = np.where(pattern[..., None], answers(name), z[:, markers])
        over = range_excess(z, segments, markers)[:, markers]
        out[c] = np.where(pattern, over, 0.0).sum(axis=0) / np.maximum(pattern.sum(axis=0), 1)
        bound = np.fmin(bound, np.where(np.isfinite(scores[c]), scores[c] + PLAUSIBILITY_WEIGHT * out[c], np.inf))
    return out


def _interpolate_rest(take: Take, event: GapEvent, out: np.ndarray) -> int:
    """Fill, in place, the gap samples still missing with the ``linear`` fill (every interior gap has
    data on both sides; edge gaps stay missing); returns how many."""
    todo = event.mask() & ~np.isfinite(out).all(axis=2)
    if not todo.any():
        return 0
    line = fill_linear(take, event).positions
    todo &= np.isfinite(line).all(axis=2)
    out[todo] = line[todo]
    return int(todo.sum())


def _confidence(take: Take, event: GapEvent, check: Validation, names: list[str], measured: np.ndarray,
                source: np.ndarray, scale: float) -> np.ndarray:
    """Per filled sample exp(-e / scale), e the validation error of the candidate that filled it (its
    profile along the gap when the trials matched the event); half fill's default without trials."""
    span, n_markers = source.shape
    confidence = np.zeros(source.shape)
    default = unvalidated(event, take.rate)
    for j in range(n_markers):
        for c in np.unique(source[:, j][source[:, j] >= 0]):
            rows_c = source[:, j] == c
            if check.trials and np.isfinite(measured[c, j]):
                if check.matched:  # same positions in the gap: the per-sample error profile
                    err = check.errors[names[c]][:, :, j]
                    ok = np.isfinite(err)
                    count = ok.sum(axis=0)
                    profile = np.where(count > 0, np.where(ok, err, 0.0).sum(axis=0) / np.maximum(count, 1),
                                       measured[c, j])
                else:
                    profile = np.full(span, measured[c, j])
                confidence[rows_c, j] = from_error(profile[rows_c], scale)
            else:  # no validation of this candidate here
                confidence[rows_c, j] = default[rows_c, j]
    return confidence


def _choice(labels: list[str], names: list[str], ranking, source: np.ndarray, weights) -> dict:
    """Per marker: the methods whose values it holds, the dominant one first (blend weight >= 10 %)."""
    choice = {}
    for j, label in enumerate(labels):
        used = [names[c] for c in ranking[j] if np.any(source[:, j] == c)
                and (not weights[j] or weights[j].get(c, 1.0) >= 0.1)]
        used += [names[c] for c in sorted(weights[j], key=lambda c: -weights[j][c])
                 if weights[j][c] >= 0.1 and names[c] not in used]
        choice[label] = "+".join(used) if used else None
    return choice


def _diagnostics(take, event, mode, names, chosen, measured, check, notes) -> dict:
    """The event's ``auto_*`` info; ``chosen`` is ``(choice, weights)`` of ``_choice`` / ``combine``."""
    choice, weights = chosen
    labels = [take.labels[m] for m in event.markers]
    return {
        "auto_mode": mode,
        "auto_choice": choice,
        "auto_weights": {label: {names[c]: round(w, 3) for c, w in weights[j].items()}
                         for j, label in enumerate(labels) if weights[j]},
        "auto_validation_mm": {n: (float(np.mean(measured[c])) if np.isfinite(measured[c]).all() else None)
                               for c, n in enumerate(names)},
        "auto_validation_mm_per_marker": {label: {n: (float(measured[c, j]) if np.isfinite(measured[c, j]) else None)
                                                  for c, n in enumerate(names)} for j, label in enumerate(labels)},
        "auto_trials": len(check.trials),
        "auto_trial_seconds": (check.pattern.shape[0] / take.rate) if check.trials else 0.0,
        "auto_note": "; ".join(notes),
    }
