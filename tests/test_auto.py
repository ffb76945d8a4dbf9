"""``auto``: self-validation on nearby windows picks the method that is truly better; diagnostics."""
from __future__ import annotations

import numpy as np
import pytest

from core.fill import METHODS, CannotFill, EventFill, Method, fill
from core.gaps import Gap, GapEvent, find_gaps
from core.methods import auto, pca
from core.take import Take
from tests_support_shift import shifted_values

RATE = 30.0


def shifted_linear(offset_mm: float):
    """A fake candidate: linear interpolation shifted by ``offset_mm`` along x."""
    def method(take, event, prior=None, **options):
        return EventFill(shifted_values(take, event, offset_mm), method=f"shift{offset_mm:g}")
    return method


def refuses(take, event, prior=None, **options):
    raise CannotFill("never fills")


def smooth_walk(rng, frames, amplitude=300.0):
    """Smooth random trajectories (sums of random sines): uncorrelated with everything else."""
    t = np.arange(frames)[:, None] / RATE
    out = np.zeros((frames, 3))
    for _ in range(4):
        out += amplitude * np.sin(2 * np.pi * rng.uniform(0.3, 1.5, 3) * t + rng.uniform(0, 6, 3))
    return out


def punch(take: Take, marker: int, start: int, stop: int) -> tuple[Take, list[Gap]]:
    positions = take.positions.copy()
    positions[start:stop, marker] = np.nan
    mask = np.zeros(take.missing.shape, dtype=bool)
    mask[start:stop, marker] = True
    return take.with_positions(positions), find_gaps(mask)


def true_errors(truth: Take, punched: Take, gaps, names) -> dict[str, float]:
    """Each method's actual mean error (mm) on the punched gap; inf where it left samples missing."""
    out = {}
    for name in names:
        result = fill(punched, gaps=gaps, method=name)
        g = gaps[0]
        got = result.positions[g.start:g.stop, g.marker]
        err = np.linalg.norm(got - truth.positions[g.start:g.stop, g.marker], axis=1)
        out[name] = float(err.mean()) if np.isfinite(err).all() else np.inf
    return out


def linear_noisy_case(seed=0):
    """Marker 0 moves on a straight line with 2 mm of measurement noise; the others wander smoothly
    and independently, so neither donors (rigid) nor correlations (pca) help: linear is best."""
    rng = np.random.default_rng(seed)
    frames = 600
    t = np.arange(frames)[:, None] / RATE
    positions = np.stack([smooth_walk(rng, frames) + rng.uniform(-500, 500, 3) for _ in range(8)], axis=1)
    positions[:, 0] = np.array([100.0, -50.0, 900.0]) + np.array([400.0, 250.0, -30.0]) * t
    positions[:, 0] += rng.normal(0.0, 2.0, (frames, 3))
    return Take(labels=[f"M{i}" for i in range(8)], positions=positions, rate=RATE)


def rigid_case(seed=1):
    """Markers A-D form a rigid cluster tumbling fast through space; E-G wander independently."""
    rng = np.random.default_rng(seed)
    frames = 600
    t = np.arange(frames) / RATE
    local = rng.uniform(-120, 120, (4, 3))
    angle = np.stack([2.1 * t, 1.3 * np.sin(1.7 * t), 0.8 * t], axis=1)
    cx, cy, cz = np.cos(angle).T
    sx, sy, sz = np.sin(angle).T
    rx = np.stack([np.ones_like(t), 0 * t, 0 * t, 0 * t, cx, -sx, 0 * t, sx, cx], 1).reshape(-1, 3, 3)
    ry = np.stack([cy, 0 * t, sy, 0 * t, np.ones_like(t), 0 * t, -sy, 0 * t, cy], 1).reshape(-1, 3, 3)
    rz = np.stack([cz, -sz, 0 * t, sz, cz, 0 * t, 0 * t, 0 * t, np.ones_like(t)], 1).reshape(-1, 3, 3)
    rotation = rz @ ry @ rx
    centre = np.stack([600 * np.sin(0.9 * t), 400 * np.cos(0.6 * t), 1000 + 150 * np.sin(2.3 * t)], 1)
    cluster = np.einsum("fij,mj->fmi", rotation, local) + centre[:, None]
    others = np.stack([smooth_walk(rng, frames) + rng.uniform(-800, 800, 3) for _ in range(3)], axis=1)
    return Take(labels=list("ABCDEFG"), positions=np.concatenate([cluster, others], axis=1), rate=RATE)


def classic(*names):
    present = [n for n in names if n in METHODS]
    return present


def _exact_line_case():
    truth = linear_noisy_case()
    exact = truth.with_positions(truth.positions.copy())
    exact.positions[:, 0] = np.array([100.0, -50.0, 900.0]) + np.array([400.0, 250.0, -30.0]) * (
        np.arange(600)[:, None] / RATE)  # exactly linear: the shifted fills err by exactly their shift
    return exact


def test_picks_the_candidate_with_the_lower_validation_error(monkeypatch):
    monkeypatch.setitem(METHODS, "shift1", Method("shift1", shifted_linear(1.0)))
    monkeypatch.setitem(METHODS, "shift3", Method("shift3", shifted_linear(3.0)))
    exact = _exact_line_case()
    punched, gaps = punch(exact, 0, 200, 230)
    result = fill(punched, gaps=gaps, method="auto", candidates=("shift3", "shift1"))
    report = result.reports[0]
    assert report.filled and report.method == "auto:shift1"
    info = report.info
    assert info["auto_choice"] == {"M0": "shift1"}
    assert info["auto_validation_mm"]["shift1"] == pytest.approx(1.0)
    assert info["auto_validation_mm"]["shift3"] == pytest.approx(3.0)
    # Blend weights error ** -4: 1 : 1/81, so the fill sits (1 + 3 / 81) / (1 + 1 / 81) mm off the line.
    assert info["auto_weights"]["M0"] == {"shift1": round(81 / 82, 3), "shift3": round(1 / 82, 3)}
    line = exact.positions[200:230, 0]
    assert np.allclose(result.positions[200:230, 0] - line, [84 / 82, 0, 0], atol=1e-6)
    assert info["auto_trials"] == auto.TRIALS and info["auto_trial_seconds"] == pytest.approx(1.0)
    # Confidence derives from the validation error: exp(-1 mm / 20 mm) on every filled sample.
    assert np.allclose(result.confidence[200:230, 0], np.exp(-1.0 / auto.CONFIDENCE_SCALE_MM))
    assert np.array_equal(result.positions[~punched.missing], punched.positions[~punched.missing])


def test_a_candidate_far_behind_after_one_trial_is_not_run_again(monkeypatch):
    calls = {"shift1": 0, "shift10": 0}

    def counted(name, offset):
        method = shifted_linear(offset)

        def run(*args, **kwargs):
            calls[name] += 1
            return method(*args, **kwargs)
        return run

    monkeypatch.setitem(METHODS, "shift1", Method("shift1", counted("shift1", 1.0)))
    monkeypatch.setitem(METHODS, "shift10", Method("shift10", counted("shift10", 10.0)))
    punched, gaps = punch(_exact_line_case(), 0, 200, 230)
    result = fill(punched, gaps=gaps, method="auto", candidates=("shift10", "shift1"))
    info = result.reports[0].info
    # 10 mm > RULE_OUT x 1 mm after RULE_OUT_AFTER trials: shift10 skips the last trial and the event,
    # and with one candidate left validation stops.
    assert calls == {"shift10": auto.RULE_OUT_AFTER, "shift1": auto.RULE_OUT_AFTER + 1}
    assert info["auto_weights"]["M0"] == {"shift1": 1.0}
    assert info["auto_validation_mm"]["shift10"] == pytest.approx(10.0)
    line = _exact_line_case().positions[200:230, 0]
    assert np.allclose(result.positions[200:230, 0] - line, [1.0, 0, 0], atol=1e-9)
    assert np.array_equal(result.positions[~punched.missing], punched.positions[~punched.missing])


def test_linear_motion_with_noise_picks_linear():
    names = classic("linear", "spline", "rigid", "pca")
    truth = linear_noisy_case()
    punched, gaps = punch(truth, 0, 300, 330)
    actual = true_errors(truth, punched, gaps, names)
    best = min(actual, key=actual.get)
    assert best == "linear"
    runner_up = sorted(actual.values())[1]
    assert runner_up > 1.5 * actual["linear"]  # the construction is decisive
    result = fill(punched, gaps=gaps, method="auto", candidates=names)
    assert result.reports[0].info["auto_choice"] == {"M0": "linear"}
    assert result.reports[0].method == "auto:linear"


def test_rigid_cluster_picks_rigid():
    if "rigid" not in METHODS:
        pytest.skip("rigid method not registered yet")
    names = classic("linear", "spline", "rigid", "pca")
    truth = rigid_case()
    punched, gaps = punch(truth, 0, 300, 345)
    actual = true_errors(truth, punched, gaps, names)
    assert min(actual, key=actual.get) == "rigid" and actual["rigid"] < 1e-3
    result = fill(punched, gaps=gaps, method="auto", candidates=names)
    info = result.reports[0].info
    assert info["auto_choice"] == {"A": "rigid"}
    assert info["auto_validation_mm"]["rigid"] < 1e-3
    assert np.abs(result.positions[300:345, 0] - truth.positions[300:345, 0]).max() < 1e-3
    assert np.all(result.confidence[300:345, 0] > 0.99)


def test_edge_gap_validates_on_a_cropped_edge():
    if "rigid" not in METHODS:
        pytest.skip("rigid method not registered yet")
    truth = rigid_case()
    punched, gaps = punch(truth, 0, 0, 30)  # no data before: interpolating methods cannot fill it
    result = fill(punched, gaps=gaps, method="auto", candidates=("linear", "spline", "rigid"))
    report = result.reports[0]
    assert report.filled and report.info["auto_choice"] == {"A": "rigid"}
    assert report.info["auto_trials"] >= 1
    assert report.info["auto_validation_mm"]["linear"] is None  # it left its trials unfilled
    assert np.abs(result.positions[:30, 0] - truth.positions[:30, 0]).max() < 1e-3


def test_find_trials_are_nearby_disjoint_and_observed():
    take, gaps = punch(linear_noisy_case(), 2, 300, 330)
    event = GapEvent(tuple(gaps))
    trials = auto.find_trials(take, event, 30, count=4, margin=5)
    assert len(trials) == 4
    starts = sorted(t.start for t in trials)
    # Closest first: right before and right after the event (with the margin), then the next ones.
    assert starts == [300 - 5 - 30 - 30, 300 - 5 - 30, 330 + 5, 330 + 5 + 30]
    for trial in trials:
        assert (trial.lo, trial.hi) == (0, take.n_frames)
        assert not take.missing[trial.start - 5:trial.start + 35, 2].any()


def test_failing_candidate_is_reported_and_skipped(monkeypatch):
    monkeypatch.setitem(METHODS, "refuses", Method("refuses", refuses))
    truth = linear_noisy_case()
    punched, gaps = punch(truth, 0, 300, 330)
    result = fill(punched, gaps=gaps, method="auto", candidates=("refuses", "linear"))
    info = result.reports[0].info
    assert result.reports[0].filled and info["auto_choice"] == {"M0": "linear"}
    assert info["auto_validation_mm"]["refuses"] is None
    assert "refuses: never fills" in info["auto_note"]


def test_no_trial_window_uses_the_fallback_order_and_says_so():
    truth = linear_noisy_case()
    short = truth.with_positions(truth.positions[:48].copy())  # 1.6 s take
    punched, gaps = punch(short, 0, 9, 39)  # 1 s gap, 0.3 s of data each side
    result = fill(punched, gaps=gaps, method="auto", candidates=("linear", "spline"))
    report = result.reports[0]
    assert report.filled and report.info["auto_trials"] == 0
    assert "fallback order spline > linear" in report.info["auto_note"]
    assert report.info["auto_choice"] == {"M0": "spline"}
    conf = result.confidence[9:39, 0]
    assert np.all((conf > 0) & (conf <= 0.5))


def test_long_event_falls_back_to_shorter_trials():
    truth = linear_noisy_case()
    short = truth.with_positions(truth.positions[:150].copy())  # 5 s take
    punched, gaps = punch(short, 0, 20, 110)  # 3 s gap: no 3 s window with margins is left
    result = fill(punched, gaps=gaps, method="auto", candidates=("linear", "spline"))
    info = result.reports[0].info
    assert info["auto_trials"] >= 1 and info["auto_trial_seconds"] < 3.0
    assert "no 3.00 s window for validation" in info["auto_note"]
    assert "shortened trials only rule out candidates" in info["auto_note"]
    assert info["auto_choice"] == {"M0": "spline"}  # both filled their trials: FALLBACK order
    assert result.reports[0].filled



def test_shortened_trials_stop_at_the_first_candidate_in_fallback_order_that_fills_them(monkeypatch):
    # Ranked by the fixed order after shortened trials, the candidates after the first one that
    # filled every trial could only hold what it leaves unfilled: they are not run at all.
    runs = []
    run = auto._run

    def counted(name, *args):
        runs.append(name)
        return run(name, *args)

    monkeypatch.setattr(auto, "_run", counted)
    truth = linear_noisy_case()
    short = truth.with_positions(truth.positions[:150].copy())  # 5 s take
    punched, gaps = punch(short, 0, 20, 110)  # 3 s gap: shortened trials
    result = fill(punched, gaps=gaps, method="auto", candidates=("linear", "spline"))
    info = result.reports[0].info
    assert "shortened trials only rule out candidates" in info["auto_note"]
    assert info["auto_trials"] >= 1 and runs == ["spline"] * (info["auto_trials"] + 1)  # trials + event
    assert "spline filled every shortened trial: linear not tried" in info["auto_note"]
    assert info["auto_choice"] == {"M0": "spline"} and result.reports[0].filled
    assert info["auto_validation_mm"]["linear"] is None


@pytest.mark.parametrize("mode", auto.MODES)
def test_shortened_trials_validate_the_others_when_the_first_filling_one_fails_the_event(monkeypatch, mode):
    # "rigid" (first in the one-marker fallback order) fills the short trials but not the 3 s event:
    # spline fills it, with the confidence of its own validation, as when every candidate was tried.
    def trials_only(take, event, prior=None, **options):
        if event.stop - event.start >= 90:
            raise CannotFill("not the event")
        return METHODS["linear"](take, event)

    monkeypatch.setitem(METHODS, "rigid", Method("rigid", trials_only))
    truth = linear_noisy_case()
    short = truth.with_positions(truth.positions[:150].copy())  # 5 s take
    punched, gaps = punch(short, 0, 20, 110)  # 3 s gap: shortened trials
    result = fill(punched, gaps=gaps, method="auto", mode=mode, candidates=("rigid", "spline"))
    info = result.reports[0].info
    assert "shortened trials only rule out candidates" in info["auto_note"]
    assert info["auto_choice"] == {"M0": "spline"} and result.reports[0].filled
    spline = info["auto_validation_mm"]["spline"]
    assert spline is not None and "not tried" not in info["auto_note"]
    assert np.allclose(result.confidence[20:110, 0], np.exp(-spline / auto.CONFIDENCE_SCALE_MM))

@pytest.mark.parametrize("mode", auto.MODES)
def test_modes_fill_every_sample_of_a_body_part_event(mode):
    truth = linear_noisy_case()
    positions = truth.positions.copy()
    positions[200:240, 0] = np.nan
    positions[210:250, 1] = np.nan
    punched = truth.with_positions(positions)
    result = fill(punched, method="auto", mode=mode, candidates=classic("linear", "spline", "pca"))
    assert result.filled[punched.missing].all()
    assert np.array_equal(result.positions[~punched.missing], punched.positions[~punched.missing])
    assert ((result.confidence >= 0) & (result.confidence <= 1)).all()
    assert result.reports[0].info["auto_mode"] == mode
    assert set(result.reports[0].info["auto_choice"]) == {"M0", "M1"}


def test_unknown_mode_is_refused():
    take, gaps = punch(linear_noisy_case(), 0, 300, 330)
    with pytest.raises(ValueError, match="option .mode. must be one of"):
        fill(take, gaps=gaps, method="auto", mode="nosuch")


def test_pooled_scores_use_the_event_mean_unless_a_candidate_failed_a_marker():
    scores = np.array([[1.0, 3.0], [2.0, np.inf]])
    assert np.array_equal(auto.pooled(scores), [[2.0, 2.0], [2.0, np.inf]])


def test_trial_event_is_the_hidden_pattern_as_find_gaps_sees_it():
    from core.gaps import group_events

    rng = np.random.default_rng(4)
    markers, checked = [1, 4, 6], 0
    for _ in range(40):
        pattern = rng.random((12, 3)) < 0.8
        pattern[0, 0] = pattern[-1, 2] = True  # the pattern of an event spans its rows
        hidden = np.zeros((60, 8), dtype=bool)
        hidden[20:32, markers] = pattern
        expected = group_events(find_gaps(hidden))
        if len(expected) != 1:  # runs that do not chain into one event are no event's pattern
            continue
        assert auto._pattern_event(pattern, markers, 20, 60) == expected[0]
        checked += 1
    assert checked >= 10


def test_trials_sharing_the_events_pca_sums_validate_as_trials_on_their_own(monkeypatch):
    """Trial takes take their PCA training sums from the event's take minus the hidden rows
    (``TakeCache.derive``): the validation errors and the fill are those of unlinked trial takes."""
    rng = np.random.default_rng(5)
    t = np.arange(600)[:, None] / RATE
    latent = np.sin(2 * np.pi * rng.uniform(0.2, 1.5, 3) * t + rng.uniform(0, 6, 3))  # low-rank motion
    positions = (latent @ rng.normal(size=(3, 36)) * 100.0 + rng.normal(size=36) * 60.0).reshape(600, 12, 3)
    truth = Take([f"M{i}" for i in range(12)], positions + rng.normal(0.0, 1.0, positions.shape), RATE)
    punched, gaps = punch(truth, 3, 300, 330)
    names = classic("linear", "pca")
    shared = fill(punched, gaps=gaps, method="auto", candidates=tuple(names))
    monkeypatch.setattr(pca, "_origin", lambda take: None)  # the distance statistics stay shared
    alone = fill(punched, gaps=gaps, method="auto", candidates=tuple(names))
    assert shared.reports[0].info["auto_trials"] == 3
    got, want = shared.reports[0].info["auto_validation_mm"], alone.reports[0].info["auto_validation_mm"]
    assert got.keys() == want.keys() and got["pca"] is not None
    assert all(abs(got[n] - want[n]) < 1e-6 for n in names if want[n] is not None)
    assert np.allclose(shared.positions, alone.positions, atol=1e-6, equal_nan=True)


def test_one_validated_candidate_is_not_judged_for_plausibility():
    """With a single validated candidate the range excess could change no choice: nothing is run."""
    take = rigid_case()
    punched, gaps = punch(take, 0, 200, 230)
    event = auto.group_events(gaps)[0]
    asked = []

    def answers(name):
        asked.append(name)
        return np.zeros((30, 1, 3))

    scores = np.array([[1.0], [np.inf], [np.nan]])
    assert np.array_equal(auto.implausibility(punched, event, ["a", "b", "c"], scores, answers), np.zeros((3, 1)))
    assert asked == []
    scores[1] = 2.0  # two to rank: both are judged (rigid partners of A hold it in place)
    auto.implausibility(punched, event, ["a", "b", "c"], scores, answers)
    assert asked == ["a", "a", "b", "b"]


def test_trial_takes_are_made_only_for_the_trials_run(monkeypatch):
    """One candidate left after the first trial ends validation: the later trial takes are never made."""
    made = []
    original = auto._trial_take

    def counted(take, trial, markers, pattern, *shared):
        made.append(trial.start)
        return original(take, trial, markers, pattern, *shared)

    monkeypatch.setattr(auto, "_trial_take", counted)
    punched, gaps = punch(_exact_line_case(), 0, 200, 230)
    result = fill(punched, gaps=gaps, method="auto", candidates=("linear",))
    assert len(made) == 1 and result.reports[0].info["auto_trials"] >= 2
    made.clear()
    fill(punched, gaps=gaps, method="auto", candidates=("linear", "spline"))
    assert len(made) == result.reports[0].info["auto_trials"]


def test_one_marker_events_also_try_the_kinematic_fill_others_do_not():
    rng = np.random.default_rng(5)
    frames = 300
    positions = np.stack([smooth_walk(rng, frames) for _ in range(4)], axis=1)
    take = Take(["A", "B", "C", "D"], positions, RATE)
    one, gaps_one = punch(take, 0, 100, 130)
    tried = fill(one, gaps=gaps_one, method="auto").reports[0].info["auto_validation_mm"]
    assert "kinematic" in tried and set(auto.CANDIDATES) <= set(tried)
    both = take.positions.copy()
    both[100:130, :2] = np.nan
    mask = np.isnan(both).any(axis=2)
    report = fill(take.with_positions(both), gaps=find_gaps(mask), method="auto").reports[0]
    assert set(report.info["auto_validation_mm"]) == set(auto.CANDIDATES)


def _thorax_and_head(frames: int, bump_at: tuple[int, int] | None) -> Take:
    """The CMU41 thorax and head markers on one body turning and moving smoothly (0.3 mm noise);
    with ``bump_at``, STRN moves 30 mm off the body and back over those frames."""
    from scipy.spatial.transform import Rotation
    labels = ["C7", "T10", "CLAV", "STRN", "RBAC", "LFHD", "RFHD", "LBHD", "RBHD"]
    shape = np.array([[0, -80, 1450], [0, -90, 1200], [0, 80, 1400], [0, 100, 1250], [-90, -80, 1300],
                      [-60, 90, 1650], [60, 90, 1650], [-60, -60, 1640], [60, -60, 1640]], float)
    t = np.arange(frames) / RATE
    turn = Rotation.from_rotvec(0.6 * np.sin(0.7 * t)[:, None] * np.array([0, 0, 1.0])).as_matrix()
    positions = np.einsum("nij,kj->nki", turn, shape) + np.stack([400 * t, 100 * np.sin(t), 0 * t], axis=1)[:, None]
    positions += np.random.default_rng(3).normal(0, 0.3, positions.shape)
    if bump_at is not None:
        a, b = bump_at
        positions[a:b, 3, 0] += 30 * np.sin(np.linspace(0, np.pi, b - a))
    return Take(labels, positions, RATE)


@pytest.mark.parametrize("bump, tried", [(False, True), (True, False)])
def test_kinematic_is_left_out_where_its_segment_deforms_more_than_in_the_trials(bump, tried):
    take = _thorax_and_head(360, (150, 180) if bump else None)
    punched, gaps = punch(take, 2, 150, 180)  # CLAV, carried by the other thorax markers
    info = fill(punched, gaps=gaps, method="auto").reports[0].info
    assert ("kinematic" in info["auto_validation_mm"]) is tried
    assert ("segment deforms" in info["auto_note"]) is not tried
