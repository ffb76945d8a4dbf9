"""The per-take cache (core.take_cache): one owner, invalidated when positions change, thread-safe, bounded."""
import copy
import pickle
import threading

import numpy as np
import pytest

from core.fill import METHODS, FillSettings
from core.fill import fill as fill_take
from core.gaps import Gap, GapEvent
from core.take import Take
from core.take_cache import DISTANCE_STATISTICS, OWN_PRIORS, PCA_MOMENTS, SEGMENTS, Slot, TakeCache


def _take(frames=400, markers=6, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / 100.0
    base = rng.normal(0, 300, (1, markers, 3)) + 50.0 * np.sin(t)[:, :, None]
    positions = base + rng.normal(0, 1.0, (frames, markers, 3))
    positions[150:170, 2] = np.nan
    return Take([f"M{i}" for i in range(markers)], positions, 100.0)


def test_every_cached_quantity_is_rebuilt_when_the_positions_change():
    take = _take()
    event = GapEvent((Gap(2, 150, 170, take_frames=take.n_frames),))
    METHODS["pca"](take, event)
    METHODS["rigid"](take, event)
    METHODS["datadriven"](take, event)
    old_cache, old_missing, old_segments = take.cache, take.missing, take.segments
    for slot in (SEGMENTS, DISTANCE_STATISTICS, OWN_PRIORS, PCA_MOMENTS):
        assert old_cache.held(slot) > 0, slot.name
    moved = take.positions.copy()
    moved[10:20, 4] = np.nan
    take.positions = moved
    assert take.cache is not old_cache and len(take.cache) == 0
    assert take.missing[10:20, 4].all() and not old_missing[10:20, 4].any()
    assert take.segments is not old_segments
    new = METHODS["pca"](take, event).positions
    assert np.array_equal(new, METHODS["pca"](Take(take.labels, moved, take.rate), event).positions,
                          equal_nan=True)  # what a fresh take of the new positions gives
    assert take.cache.held(PCA_MOMENTS) > 0


def test_a_fill_writes_nothing_but_the_cache_on_the_take():
    take = _take()
    before = set(vars(take)) | {"_cache"}
    fill_take(take, method="auto")
    assert set(vars(take)) <= before


def test_copies_and_pickles_start_with_an_empty_cache():
    take = _take()
    take.segments  # noqa: B018 (fills the cache)
    for other in (copy.deepcopy(take), pickle.loads(pickle.dumps(take))):
        assert len(other.cache) == 0 and other.cache is not take.cache
        assert other.cache.positions is other.positions


def test_with_positions_keeps_the_segments_only_when_asked():
    take = _take()
    segments = take.segments
    assert take.with_positions(take.positions.copy(), same_segments=True).segments is segments
    assert take.with_positions(take.positions.copy()).segments is not segments


def test_the_bound_keeps_the_most_recently_used_entries():
    cache = TakeCache(np.zeros((1, 1, 3)))
    slot = Slot("pca training moments", 3)  # PCA_MOMENTS's table, with a bound of 3
    for key in range(5):
        cache.put(slot, key, key)
    assert cache.held(slot) == 3 and cache.peek(slot, 0) is None and cache.peek(slot, 4) == 4
    cache.peek(slot, 2)  # a use: 3 is now the oldest
    cache.put(slot, 5, 5)
    assert cache.peek(slot, 3) is None and cache.peek(slot, 2) == 2
    assert cache.held(PCA_MOMENTS) == 3


def test_the_byte_bound_keeps_more_entries_while_they_are_small():
    cache = TakeCache()
    slot = Slot("own-take priors", 2, max_bytes=10, size=lambda value: value)
    for key in range(6):
        cache.put(slot, key, 2)  # 2 bytes each: five fit in 10
    assert cache.held(slot) == 5
    cache.put(slot, "big", 9)
    assert cache.held(slot) == 2 and cache.peek(slot, "big") == 9 and cache.peek(slot, 5) == 2


def test_unknown_slots_are_refused():
    with pytest.raises(KeyError, match="not a take cache slot"):
        TakeCache().get(Slot("made up", 1), None, lambda: 0)


def test_threads_computing_one_entry_all_get_the_first_stored_value():
    cache = TakeCache()
    slot = Slot("distance statistics", 4096)
    start = threading.Barrier(8)
    got = []

    def worker(n):
        start.wait()
        got.append(cache.get(slot, "key", lambda: object()))

    threads = [threading.Thread(target=worker, args=(n,)) for n in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(got) == 8 and all(value is got[0] for value in got)


def test_storing_while_another_thread_evicts_is_safe():
    """An eviction counts the table's sizes while another thread stores: the count must not see
    the table change (it raised "OrderedDict mutated during iteration" without the lock)."""
    cache = TakeCache()
    sizes, others, stored = [], [], []

    def store():
        stored.append(cache.put(slot, "other", 0))

    def size_while_another_thread_stores(value):
        if not others:
            others.append(threading.Thread(target=store))
            others[0].start()
            others[0].join(timeout=0.2)  # it waits for the lock
        sizes.append(value)
        return 1

    slot = Slot("own-take priors", 2, max_bytes=0, size=size_while_another_thread_stores)
    for n in range(5):
        assert cache.get(slot, n, lambda n=n: n) == n
    others[0].join()
    assert stored == [0] and cache.held(slot) == 2


def test_many_threads_filling_one_take_give_the_serial_result():
    take = _take(frames=600, markers=8, seed=2)
    positions = take.positions.copy()
    positions[300:330, 5] = np.nan
    positions[400:420, 1] = np.nan
    serial = fill_take(Take(take.labels, positions, take.rate), method="auto",
                       settings=FillSettings(workers=1))
    threaded = fill_take(Take(take.labels, positions, take.rate), method="auto",
                         settings=FillSettings(workers=4))
    assert np.array_equal(serial.positions, threaded.positions, equal_nan=True)


def test_a_take_read_again_unchanged_shares_the_earlier_cache_and_fills_the_same(monkeypatch):
    from core.methods import auto
    from core.take_cache import VALIDATIONS

    take = _take(frames=600, markers=8, seed=3)
    first = Take(take.labels, take.positions.copy(), take.rate).share_cache()
    trials = []
    made = auto._trial_take
    monkeypatch.setattr(auto, "_trial_take", lambda *args: trials.append(1) or made(*args))
    before = fill_take(first, method="auto", settings=FillSettings(workers=1))
    held = first.cache
    assert held.held(VALIDATIONS) > 0 and trials
    again = Take(take.labels, take.positions.copy(), take.rate).share_cache()  # read anew, same content
    assert again.cache is held and first.cache is not held  # the earlier take gets one of its own
    trials.clear()
    after = fill_take(again, method="auto", settings=FillSettings(workers=1))
    assert not trials  # the trials are those of the first fill
    assert np.array_equal(before.positions, after.positions, equal_nan=True)
    assert np.array_equal(before.confidence, after.confidence)
    original = METHODS["pca"]
    monkeypatch.setitem(METHODS, "pca", type(original)(original.name, original.function, original.options))
    changed = fill_take(Take(take.labels, take.positions.copy(), take.rate).share_cache(), method="auto",
                        settings=FillSettings(workers=1))
    assert trials  # another method object: validated anew
    assert np.array_equal(before.positions, changed.positions, equal_nan=True)


def test_a_refill_reuses_the_validations_of_the_crops_around_each_event(monkeypatch):
    from core.methods import auto

    take = _take(frames=600, markers=8, seed=5)
    settings = FillSettings(workers=1, context=1.0)  # 100 samples each side: every event on a crop
    trials = []
    made = auto._trial_take
    monkeypatch.setattr(auto, "_trial_take", lambda *args: trials.append(1) or made(*args))
    first = Take(take.labels, take.positions.copy(), take.rate).share_cache()
    before = fill_take(first, method="auto", settings=settings)
    assert trials
    trials.clear()
    after = fill_take(Take(take.labels, take.positions.copy(), take.rate).share_cache(), method="auto",
                      settings=settings)
    assert not trials
    assert np.array_equal(before.positions, after.positions, equal_nan=True)
    crop = first.crop(100, 300).crop(20, 80)
    assert crop.cache.outermost() == (first.cache, (120, 180))


def test_a_changed_take_does_not_share_the_cache():
    take = _take(frames=300, seed=4)
    first = Take(take.labels, take.positions.copy(), take.rate).share_cache()
    first.segments  # noqa: B018
    moved = take.positions.copy()
    moved[5, 0] += 1e-9
    other = Take(take.labels, moved, take.rate).share_cache()
    assert other.cache is not first.cache and len(other.cache) == 0
    relabelled = Take([f"X{i}" for i in range(take.n_markers)], take.positions.copy(), take.rate).share_cache()
    assert relabelled.cache is not first.cache


def test_the_finite_mask_and_the_z_up_float32_positions_are_rebuilt_when_the_positions_change():
    from core.normalise import to_z_up
    from core.prior import z_up32
    from core.take_cache import FINITE, Z_UP32

    take = _take()
    take.positions[30, 1, 0] = np.inf  # finite marks it, missing does not
    old_finite, old_z = take.finite, z_up32(take, 1)
    assert take.cache.held(FINITE) == 1 and take.cache.held(Z_UP32) == 1
    assert not old_finite[30, 1] and not take.missing[30, 1] and not old_finite.flags.writeable
    moved = take.positions.copy()
    moved[30, 1, 0] = 5.0
    moved[10:20, 4] = np.nan
    take.positions = moved
    assert take.finite[30, 1] and not take.finite[10:20, 4].any() and old_finite[10:20, 4].all()
    new_z = z_up32(take, 1)
    assert new_z is not old_z
    assert np.array_equal(new_z, to_z_up(moved, 1).astype(np.float32), equal_nan=True)


def _trials(take, starts):
    """Trials of the whole take at ``starts``."""
    from core.methods import auto

    return [auto.Trial(start, 0, take.n_frames) for start in starts]


def test_trial_takes_of_the_whole_take_share_one_copy_each_showing_its_own_pattern():
    from core.methods import auto

    take = _take(frames=600)
    source = take.positions.copy()
    markers = [0, 3]
    pattern = np.zeros((20, 2), dtype=bool)
    pattern[2:18, 0] = pattern[5:20, 1] = True
    trials = _trials(take, [40, 300, 450])
    made = auto.TrialTakes(take, trials, markers, pattern)
    seen = {}
    for k in (0, 1, 0, 2, 1, 2, 0):
        trial_take, event, truth = made[k]
        expected = source.copy()
        block = expected[trials[k].start:trials[k].start + 20]
        block[:, markers] = np.where(pattern[..., None], np.nan, block[:, markers])
        assert np.array_equal(trial_take.positions, expected, equal_nan=True), k
        assert np.array_equal(trial_take.missing, np.isnan(expected).any(axis=2))  # its cache: its own pattern
        assert np.array_equal(truth, source[trials[k].start:trials[k].start + 20][:, markers])
        assert seen.setdefault(k, trial_take) is trial_take  # made once, kept with its cache
    assert len({id(t.positions) for t in seen.values()}) == 1  # one copy of the take for every trial
    assert np.array_equal(take.positions, source, equal_nan=True)  # the source is never touched


def test_a_trial_takes_masks_and_own_prior_are_those_of_a_take_of_its_positions():
    """A trial take derives its missing and finite masks from its source's and gathers its own-take
    prior from the source's Z-up float32 positions: the same as a fresh take of its positions."""
    from core.methods import auto
    from core.prior import frames_prior

    take = _take(frames=600)
    take.positions[100, 1, 2] = np.inf
    take.positions[320, 5, 0] = np.inf  # inside the trial's rows
    markers = [1, 5]
    pattern = np.ones((30, 2), dtype=bool)
    pattern[:4, 1] = False
    take.missing, take.finite  # noqa: B018 (the source's masks first, as in a fill)
    trial_take, _, _ = auto.TrialTakes(take, _trials(take, [300]), markers, pattern)[0]
    assert trial_take.cache.origin is not None
    fresh = Take(take.labels, trial_take.positions.copy(), take.rate)
    assert np.array_equal(trial_take.missing, fresh.missing) and np.array_equal(trial_take.finite, fresh.finite)
    keep = np.ones(600, dtype=bool)
    keep[500:505] = False
    for up in (2, 0):
        got, want = frames_prior(trial_take, take.labels, keep, up), frames_prior(fresh, take.labels, keep, up)
        assert np.array_equal(got.positions, want.positions) and got.positions.strides == want.positions.strides
        assert np.array_equal(got.clips, want.clips) and got.n_frames < 600 - 30


def test_the_kinematic_chain_is_found_once_per_take_for_its_trials_and_anew_when_positions_change(monkeypatch):
    from core.methods import kinematic
    from core.take_cache import KINEMATIC_CHAINS

    found = []
    original = kinematic.find_chain
    monkeypatch.setattr(kinematic, "find_chain", lambda take: found.append(take) or original(take))
    take = _take(frames=600, markers=8, seed=2)
    take.positions[400:420, 5] = np.nan  # two one-marker events: kinematic is a candidate of both
    before = fill_take(take, method="auto", settings=FillSettings(workers=1))
    assert any(r.info.get("auto_validation_mm", {}).get("kinematic") is not None for r in before.reports)
    assert len(found) == 1 and take.cache.held(KINEMATIC_CHAINS) == 1  # not once per trial and event
    take.positions = take.positions.copy()
    fill_take(take, method="auto", settings=FillSettings(workers=1))
    assert len(found) == 2  # a new cache: found again
