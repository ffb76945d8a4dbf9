"""Speed machinery: BLAS threads limited in every fill, the kNN reference and the real-mask protocol."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from conftest import data_dir
from tests_support_shift import counted_shift
from core.fill import METHODS, EventFill, FillSettings, fill, register_method
from core.take import Take


def _blas_threads() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


@pytest.fixture
def spy_method():
    seen = []

    def spy(take, event, prior=None, **options):
        seen.append(_blas_threads())
        return EventFill(np.zeros((event.stop - event.start, len(event.markers), 3)))

    register_method("_blas_spy")(spy)
    yield seen
    METHODS.pop("_blas_spy", None)


def test_blas_threads_are_limited_during_a_fill_and_restored_after(spy_method):
    before = _blas_threads()
    assert before, "no BLAS library found by threadpoolctl"
    positions = np.random.default_rng(0).normal(size=(50, 4, 3))
    positions[10:20, 1] = np.nan
    positions[30:35, 2] = np.nan
    fill(Take(["a", "b", "c", "d"], positions, 100.0), method="_blas_spy")
    assert spy_method and all(threads == [1] * len(before) for threads in spy_method)
    assert _blas_threads() == before


def _real_takes():
    from core.c3d_io import read_c3d
    from core.evaluation import restrict
    from core.markerset import CMU41

    folder = data_dir("c3d41")
    return [restrict(read_c3d(folder / name), CMU41) for name in ("HDM_dg_01-03_02_120.c3d", "HDM_dg_01-03_01_120.c3d")]


def test_knn_reference_fills_gaps_plausibly_and_keeps_observed_samples():
    from core.benchmarks.knn_reference import knn_fill
    from core.prior import build_prior

    truth, other = _real_takes()
    positions = truth.positions.copy()
    positions[1000:1120, truth.indices(["LELB", "LWRA", "LWRB", "LFRM"])] = np.nan
    positions[500:530, truth.index("RKNE")] = np.nan
    gapped = truth.with_positions(positions)
    out = knn_fill(gapped, build_prior([other]))
    hidden = gapped.missing
    assert np.isfinite(out).all()
    assert np.array_equal(out[~hidden], truth.positions[~hidden])
    error = np.linalg.norm(out - truth.positions, axis=2)[hidden].mean()
    assert error < 100.0  # mm (64 measured): a plain prior of another take of the same actor and scene


def test_real_masks_are_laid_by_label():
    from core.benchmarks.realmask import lay_mask, mask_by_label

    truth, _ = _real_takes()
    mask, rate = mask_by_label(str(data_dir("real_gaps") / "nick_freeform_001.c3d"))
    assert rate == truth.rate
    gapped = lay_mask(truth, mask)
    frames = len(mask["LKNE"])
    assert gapped.n_frames == frames
    for j, label in enumerate(truth.labels):
        expected = mask[label] if label in mask else np.zeros(frames, dtype=bool)
        assert np.array_equal(gapped.missing[:, j], expected | np.isnan(truth.positions[:frames, j]).any(axis=1))
    assert sum(label in mask for label in truth.labels) == 26


def _reports(result):
    return [(r.marker, r.start, r.stop, r.method, r.filled, r.reason, repr(r.info)) for r in result.reports]


@pytest.mark.parametrize("method", ["datadriven", "auto"])
def test_parallel_events_give_the_serial_result_bit_for_bit(method):
    from core.c3d_io import read_c3d

    from core.gaps import find_gaps, group_events

    take = read_c3d(data_dir("real_gaps") / "squat.c3d")
    # The short events (auto: with validations shared between events of one gap pattern), to keep
    # the test short.
    gaps = [g for e in group_events(find_gaps(take.missing)) if e.stop - e.start <= 20 for g in e.gaps]
    serial = fill(take, gaps=gaps, method=method, settings=FillSettings(workers=1))
    parallel = fill(take, gaps=gaps, method=method, settings=FillSettings(workers=3))
    assert len(serial.reports) > 5
    assert np.array_equal(serial.positions, parallel.positions, equal_nan=True)
    assert np.array_equal(serial.filled, parallel.filled)
    assert np.array_equal(serial.confidence, parallel.confidence)
    assert _reports(serial) == _reports(parallel)


@pytest.fixture
def slow_method():
    import threading
    import time

    threads = set()

    def slow(take, event, prior=None, **options):
        threads.add(threading.current_thread().name)
        # Later events finish first: the pool's completion order is not the event order.
        time.sleep(0.02 * (event.start % 3))
        value = np.full((event.stop - event.start, len(event.markers), 3), float(event.start))
        return EventFill(value)

    register_method("_slow")(slow)
    yield threads
    METHODS.pop("_slow", None)


def _many_gaps_take():
    positions = np.random.default_rng(1).normal(size=(400, 3, 3))
    for start in range(10, 390, 20):
        positions[start:start + 5, start % 3] = np.nan
    return Take(["a", "b", "c"], positions, 100.0)


def test_parallel_events_keep_event_order_and_cancel_the_rest(slow_method):
    take = _many_gaps_take()
    serial = fill(take, method="_slow", settings=FillSettings(workers=1))
    assert slow_method == {threading.main_thread().name}
    parallel = fill(take, method="_slow", settings=FillSettings(workers=4))
    assert len(slow_method - {threading.main_thread().name}) == 4  # the pool's threads ran events
    assert np.array_equal(serial.positions, parallel.positions, equal_nan=True)
    calls = []

    def stop_after_five(done, total):
        calls.append(done)
        return done < 5

    cancelled = fill(take, method="_slow", settings=FillSettings(workers=4), progress=stop_after_five)
    assert calls == list(range(6))
    assert sum(r.filled for r in cancelled.reports) == 5
    assert {r.reason for r in cancelled.reports if not r.filled} == {"cancelled"}


def test_workers_must_be_a_whole_number():
    for bad in (0, -1, 1.5, "2"):
        with pytest.raises(ValueError, match="workers"):
            FillSettings(workers=bad)


def test_long_takes_are_filled_from_a_window_around_each_event(monkeypatch):
    from core.fill import local_view
    from core.gaps import find_gaps, group_events

    positions = np.random.default_rng(2).normal(size=(1000, 3, 3))
    positions[0:10, 0] = np.nan  # edge gap at the start
    positions[500:520, 1] = np.nan
    positions[990:1000, 2] = np.nan  # edge gap at the end
    take = Take(["a", "b", "c"], positions, 10.0)
    events = group_events(find_gaps(take.missing))
    seen = []
    for event in events:
        local, local_event = local_view(take, event, 100)
        seen.append((local.n_frames, local_event.start, local_event.stop))
        assert np.array_equal(local.positions[local_event.start:local_event.stop],
                              take.positions[event.start:event.stop], equal_nan=True)
        assert [g.is_edge for g in local_event.gaps] == [g.is_edge for g in event.gaps]
    assert seen == [(110, 0, 10), (220, 100, 120), (110, 100, 110)]
    whole = local_view(take, events[1], 600)
    assert whole[0] is take and whole[1] is events[1]
    # The methods get the cropped take: with 10 s of context each side the spline fill is the same
    # as on the whole take (its window is a few samples), and the sizes seen are the crops'.
    sizes = []
    original = METHODS["linear"].function

    def spy(take, event, prior, *rest):
        sizes.append(take.n_frames)
        return original(take, event, prior, *rest)

    monkeypatch.setitem(METHODS, "linear", replace_function(METHODS["linear"], spy))
    cropped = fill(take, method="linear", settings=FillSettings(context=10.0))
    assert sizes == [110, 220, 110]
    whole_fill = fill(take, method="linear", settings=FillSettings(context=None))
    assert np.array_equal(cropped.positions, whole_fill.positions, equal_nan=True)


def replace_function(method, function):
    from dataclasses import replace
    return replace(method, function=function)


def test_command_line_workers(tmp_path, capsys):
    from core.__main__ import main
    from core.c3d_io import read_c3d

    source = data_dir("real_gaps") / "nick_freeform_001.c3d"
    outputs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}.c3d"
        assert main(["fill", str(source), "-o", str(out), "--method", "spline", "--workers", workers]) == 0
        outputs.append(read_c3d(out).positions)
    assert np.array_equal(outputs[0], outputs[1], equal_nan=True)
    assert main(["fill", str(source), "-o", str(tmp_path / "x.c3d"), "--workers", "0"]) != 0
    assert "--workers must be an int in the range [1, inf)" in capsys.readouterr().err


def test_auto_shares_one_validation_between_events_of_the_same_pattern(monkeypatch):
    from core.fill import Method
    from core.methods import auto

    calls = []
    monkeypatch.setitem(METHODS, "shift2", Method("shift2", counted_shift(2.0, calls)))
    monkeypatch.setitem(METHODS, "shift3", Method("shift3", counted_shift(3.0, calls)))
    # Within RULE_OUT of each other and above GOOD_ENOUGH_MM: both run every trial.
    candidates = ("shift2", "shift3")
    t = np.arange(900, dtype=float)[:, None, None]
    positions = np.concatenate([t * [1.0, 2.0, 0.5], t * [0.5, -1.0, 2.0] + 100.0], axis=1)
    positions[200:230, 0] = np.nan
    positions[600:630, 0] = np.nan  # the same pattern far away
    positions[400:420, 1] = np.nan  # another pattern
    take = Take(["a", "b"], positions, 100.0)
    shared = fill(take, method="auto", candidates=candidates, settings=FillSettings(workers=1))
    # Validated: the first 30-sample event and the 20-sample one, three trials each; every event filled.
    assert calls.count(30) == 2 * (auto.TRIALS + 2) and calls.count(20) == 2 * (auto.TRIALS + 1)
    notes = {r.start: r.info["auto_note"] for r in shared.reports}
    assert "validation shared with event 1 of the fill" in notes[600] and "shared" not in notes[200]
    calls.clear()
    fresh = Take(["a", "b"], positions, 100.0)  # the first take's cache holds its validations
    own = fill(fresh, method="auto", candidates=candidates, settings=FillSettings(workers=1), share_trials=False)
    assert calls.count(30) == 2 * 2 * (auto.TRIALS + 1)
    assert np.allclose(shared.positions, own.positions)  # the same offsets, so the same blend
    parallel = fill(take, method="auto", candidates=candidates, settings=FillSettings(workers=3))
    assert np.array_equal(shared.positions, parallel.positions) and _reports(shared) == _reports(parallel)


def test_distance_statistics_are_computed_once_per_take_and_shared_with_trial_takes(monkeypatch):
    import core.arrays as arrays

    calls = []
    original = arrays.distance_statistics
    monkeypatch.setattr(arrays, "distance_statistics", lambda p, m: calls.append(m) or original(p, m))
    positions = np.random.default_rng(3).normal(size=(200, 4, 3)) * 100
    take = Take(["a", "b", "c", "d"], positions, 100.0)
    first = arrays.take_distance_statistics(take, 1)
    assert arrays.take_distance_statistics(take, 1) is first and calls == [1]
    assert all(np.array_equal(x, y) for x, y in zip(first, original(positions, 1)))
    assert not first[1].flags.writeable
    hidden = positions.copy()
    hidden[50:80, 1] = np.nan
    trial = take.with_positions(hidden)
    trial.cache.derive(take, slice(50, 80))
    assert arrays.take_distance_statistics(trial, 1) is first and calls == [1]
    take.positions = positions * 2.0  # new positions: recomputed
    assert np.allclose(arrays.take_distance_statistics(take, 1)[0], 2.0 * first[0]) and calls == [1, 1]
    with pytest.raises(ValueError, match="100-frame take derived from a 200-frame"):
        take.with_positions(positions[:100]).cache.derive(take, slice(50, 80))


def test_auto_stops_trying_candidates_once_one_is_good_enough(monkeypatch):
    from core.fill import Method
    from core.methods import auto

    calls = {"near": [], "far": [], "costly": []}
    monkeypatch.setitem(METHODS, "far", Method("far", counted_shift(5.0, calls["far"])))
    monkeypatch.setitem(METHODS, "near", Method("near", counted_shift(0.5, calls["near"])))
    monkeypatch.setitem(METHODS, "costly", Method("costly", counted_shift(0.1, calls["costly"])))
    t = np.arange(600, dtype=float)[:, None, None]
    positions = np.concatenate([t * [1.0, 2.0, 0.5], t * [0.5, -1.0, 2.0] + 100.0], axis=1)
    positions[300:303, 0] = np.nan
    take = Take(["a", "b"], positions, 100.0)
    result = fill(take, method="auto", candidates=("far", "near", "costly"), settings=FillSettings(workers=1))
    info = result.reports[0].info
    # near (0.5 mm <= GOOD_ENOUGH_MM) ends the first trial and stays that good in every trial:
    # costly is never run; far (10x near) is left out of the blend, near fills the event alone.
    assert auto.GOOD_ENOUGH_MM >= 0.5
    assert calls["costly"] == [] and len(calls["far"]) == auto.TRIALS
    assert len(calls["near"]) == auto.TRIALS + 1
    assert "costly not tried" in info["auto_note"] and info["auto_validation_mm"]["costly"] is None
    assert np.allclose(result.positions[300:303, 0, 0] - positions[299, 0, 0], [1.5, 2.5, 3.5])


def test_a_good_enough_candidate_that_fails_a_later_trial_brings_the_others_back(monkeypatch):
    from core.fill import Method
    from core.methods import auto

    calls = {"flaky": [], "costly": []}
    flaky_good = counted_shift(0.5, [])
    flaky_bad = counted_shift(20.0, [])

    def flaky(take, event, prior=None):  # good in the first trial only (the one nearest the gap)
        calls["flaky"].append(1)
        return (flaky_good if len(calls["flaky"]) == 1 else flaky_bad)(take, event, prior)

    monkeypatch.setitem(METHODS, "flaky", Method("flaky", flaky))
    monkeypatch.setitem(METHODS, "costly", Method("costly", counted_shift(3.0, calls["costly"])))
    t = np.arange(600, dtype=float)[:, None, None]
    positions = np.concatenate([t * [1.0, 2.0, 0.5], t * [0.5, -1.0, 2.0] + 100.0], axis=1)
    positions[300:303, 0] = np.nan
    take = Take(["a", "b"], positions, 100.0)
    result = fill(take, method="auto", candidates=("flaky", "costly"), settings=FillSettings(workers=1))
    info = result.reports[0].info
    # flaky was 0.5 mm in trial 1, 20 mm in trial 2: costly ran on trials 1 and 2, then on trial 3
    # (flaky is ruled out after two trials at about 7x costly's error) and on the event.
    assert len(calls["costly"]) == auto.TRIALS + 1, info
    assert "not tried" not in info["auto_note"]
    assert info["auto_choice"] == {"a": "costly"}
