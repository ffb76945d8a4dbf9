"""The fill interface: registry, max_gap, copying only into missing samples, reports, progress."""
import numpy as np
import pytest

from core.fill import METHODS, CannotFill, EventFill, FillSettings, default_confidence, fill, register_method
from core.take import Take


def _take(frames=50, markers=3, rate=10.0):
    t = np.arange(frames, dtype=float)[:, None, None]
    offsets = np.random.default_rng(0).normal(size=(1, markers, 3)) * 100  # not collinear (rigid needs that)
    positions = offsets + t
    return Take([f"M{i}" for i in range(markers)], positions, rate)


@pytest.fixture
def scratch_methods():
    added = []

    def add(name, function):
        register_method(name)(function)
        added.append(name)

    yield add
    for name in added:
        METHODS.pop(name, None)


def test_classic_methods_are_registered():
    assert {"linear", "spline", "rigid", "pca"} <= set(METHODS)


def test_unknown_method_is_a_value_error():
    with pytest.raises(ValueError, match="unknown fill method"):
        fill(_take(), method="nope")


def _independent_take(frames=50, markers=3, rate=10.0):
    walk = np.cumsum(np.random.default_rng(1).normal(0, 30, (frames, markers, 3)), axis=0)
    return Take([f"M{i}" for i in range(markers)], walk, rate)


def test_values_go_only_into_missing_samples(scratch_methods):
    def everywhere(take, event, prior=None, **options):
        return EventFill(np.full((event.stop - event.start, len(event.markers), 3), -1.0), method="everywhere")

    scratch_methods("everywhere", everywhere)
    take = _independent_take()  # no rigid pairs: the plausibility projection leaves the values alone
    positions = take.positions.copy()
    positions[10:20, 0] = np.nan
    positions[15:30, 1] = np.nan  # same event, overlapping window
    result = fill(take.with_positions(positions), method="everywhere")
    missing = np.isnan(positions).any(axis=2)
    assert (result.positions[missing] == -1).all()
    assert np.array_equal(result.positions[~missing], positions[~missing])
    assert np.array_equal(result.filled, missing)
    np.testing.assert_allclose(result.confidence[10:20, 0], default_confidence(10, take.rate))
    assert [r.filled for r in result.reports] == [True, True]


def test_cannot_fill_and_partial_answers_carry_reasons(scratch_methods):
    def refuse(take, event, prior=None, **options):
        raise CannotFill("nothing to go on")

    def half(take, event, prior=None, **options):
        out = np.full((event.stop - event.start, len(event.markers), 3), np.nan)
        out[:, 0] = 1.0
        return EventFill(out, reasons={m: "second marker too hard" for m in event.markers[1:]})

    scratch_methods("refuse", refuse)
    scratch_methods("half", half)
    positions = _take().positions.copy()
    positions[10:20, :2] = np.nan
    take = _take().with_positions(positions)
    result = fill(take, method="refuse")
    assert not result.filled.any() and {r.reason for r in result.reports} == {"nothing to go on"}
    assert np.isnan(result.positions[10:20, :2]).all()
    result = fill(take, method="half")
    assert [(r.marker, r.filled, r.reason) for r in result.reports] == [
        ("M0", True, ""), ("M1", False, "second marker too hard")]


def test_max_gap_leaves_long_gaps_missing():
    positions = _take().positions.copy()
    positions[5:8, 0] = np.nan  # 0.3 s
    positions[20:40, 1] = np.nan  # 2 s
    result = fill(_take().with_positions(positions), method="linear", settings=FillSettings(max_gap=1.0))
    by_marker = {r.marker: r for r in result.reports}
    assert by_marker["M0"].filled and not by_marker["M1"].filled
    assert "max gap" in by_marker["M1"].reason
    assert np.isnan(result.positions[20:40, 1]).all()


def test_progress_can_cancel():
    positions = _take().positions.copy()
    positions[5:8, 0] = np.nan
    positions[20:25, 1] = np.nan
    calls = []

    def progress(done, total):
        calls.append((done, total))
        return done < 1  # stop before the second event

    result = fill(_take().with_positions(positions), method="linear", progress=progress)
    assert [r.filled for r in result.reports] == [True, False]
    assert result.reports[1].reason == "cancelled"


@pytest.mark.parametrize("method", ["linear", "spline", "rigid", "pca", "datadriven", "auto"])
def test_unknown_options_are_rejected_before_any_work(method):
    positions = _take(markers=5).positions.copy()
    positions[10:20, 0] = np.nan
    with pytest.raises(ValueError, match="unknown option.*'some_future_option'.*" + method):
        fill(_take(markers=5).with_positions(positions), method=method, some_future_option=3)


def test_options_of_another_method_are_rejected_but_auto_passes_them_on():
    positions = _take(markers=5).positions.copy()
    positions[10:20, 0] = np.nan
    take = _take(markers=5).with_positions(positions)
    with pytest.raises(ValueError, match="'damping'"):
        fill(take, method="pca", damping=None)
    result = fill(take, method="auto", candidates=("spline",), damping=None, window=2)
    assert result.reports[0].filled


def test_max_gap_must_be_a_positive_number():
    for bad in (float("nan"), 0.0, -1.0, float("inf")):
        with pytest.raises(ValueError, match="max_gap"):
            FillSettings(max_gap=bad)


def test_gaps_over_observed_samples_never_overwrite_them():
    from core.gaps import Gap

    take = _take()
    positions = take.positions.copy()
    positions[12:15, 0] = np.nan
    gap = Gap(0, 10, 20, take_frames=take.n_frames)  # claims more than is missing
    result = fill(take.with_positions(positions), gaps=[gap], method="linear")
    assert np.array_equal(result.positions[[10, 11, 15, 16, 17, 18, 19], 0], positions[[10, 11, 15, 16, 17, 18, 19], 0])
    assert result.filled[:, 0].sum() == 3 and result.reports[0].filled


def test_the_missing_mask_is_computed_once_not_per_event(monkeypatch):
    # A 10-minute take with 2000 gaps took 67 s to fill linearly when every event recomputed the
    # whole take's (frames, markers) mask; the work per event must not grow with the take.
    take = _take(frames=400, markers=3)
    positions = take.positions.copy()
    for start in range(5, 390, 10):
        positions[start:start + 3, start % 3] = np.nan
    take = take.with_positions(positions)
    calls = []
    original = Take.missing

    def counting(self):
        calls.append(1)
        return original.fget(self)

    monkeypatch.setattr(Take, "missing", property(counting))
    result = fill(take, method="linear")
    assert result.n_filled_gaps == len(result.reports) > 30
    assert len(calls) <= 2


def test_settings_must_be_fill_settings():
    """A dict of settings (the old keyword style) is refused before any work, naming the type."""
    with pytest.raises(TypeError, match="FillSettings"):
        fill(_take(), method="linear", settings={"max_gap": 1.0})
    with pytest.raises(ValueError, match="unknown option.*max_gap"):
        fill(_take(), method="linear", max_gap=1.0)  # a setting, not a method option


@pytest.mark.parametrize("method", ["linear", "spline", "rigid", "pca", "datadriven", "auto"])
def test_a_requested_range_with_nothing_missing_is_left_as_it_is(method):
    """Asked to fill a range of observed samples, every method leaves them and the range counts as
    complete (pca raised "cannot reshape array of size 0" before)."""
    from core.gaps import Gap

    take = _take(frames=120, markers=6)
    positions = take.positions.copy()
    positions[30:40, 1] = np.nan
    gapped = take.with_positions(positions)
    observed = Gap(0, 60, 70, take_frames=take.n_frames)
    result = fill(gapped, gaps=[observed], method=method)
    assert result.reports[0].filled and not result.filled.any()
    assert np.array_equal(result.positions, positions, equal_nan=True)


def test_pca_says_so_for_a_marker_of_the_event_with_nothing_missing():
    from core.gaps import Gap, GapEvent

    take = _take(frames=120, markers=6)
    event = GapEvent((Gap(0, 60, 70, take_frames=take.n_frames),))
    answer = METHODS["pca"](take, event)
    assert answer.reasons == {0: "pca: no sample of this marker is missing in the event"}
    assert np.isnan(answer.positions).all()
