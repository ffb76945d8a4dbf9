"""kd-tree search of prior poses: exact hits, invariance to the query's placement, cached trees."""
import numpy as np
import pytest

from core.markerset import CMU41, RELIABLE
from core.normalise import frame_transforms, normalisation_set, normalise
from core.prior import build_prior
from core.search import MAX_TREES, get_index, query
from tests.test_prior import synthetic_take


def _features(points, labels, features, visible):
    nset = normalisation_set(labels, visible)
    c, r = frame_transforms(points, nset)
    cols = [labels.index(f) for f in features]
    return normalise(points[:, cols], c, r).reshape(len(points), -1)


def test_prior_frames_find_themselves_wherever_the_query_stands():
    takes = [synthetic_take(n=300, seed=s) for s in range(3)]
    prior = build_prior(takes)
    visible = tuple(n for n in CMU41 if n not in ("LELB", "LWRA", "LWRB", "LFIN", "LUPA", "LFRM"))
    features = tuple(n for n in visible if n in RELIABLE)
    index = get_index(prior, features, visible)
    frames = np.array([5, 350, 777])
    query_points = prior.positions[frames].astype(np.float64)
    angle = 2.0
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = query_points @ rot.T + [3000.0, 100.0, 0.0]  # other place and heading, same height
    dist, idx = query(index, _features(moved, list(CMU41), features, visible), k=3)
    # (the synthetic motion is periodic, so an identical pose of another period may come first)
    assert np.allclose(prior.positions[idx[:, 0]], prior.positions[frames], atol=1e-3)
    assert np.all(dist[:, 0] < 1e-2) and np.all(dist[:, 1] >= dist[:, 0])


def test_trees_are_cached_per_subset(monkeypatch):
    import core.search

    prior = build_prior([synthetic_take(n=200, seed=1)])
    visible = tuple(CMU41[:20])
    a = get_index(prior, visible[:5], visible)
    assert get_index(prior, visible[:5], visible) is a
    b = get_index(prior, visible[:6], visible)
    assert b is not a
    for i in range(MAX_TREES + 1):
        get_index(prior, visible[:7 + i], visible)
    assert len(prior.cache["trees"]) == MAX_TREES + 3  # small trees: all within the memory budget
    assert get_index(prior, visible[:5], visible) is a
    monkeypatch.setattr(core.search, "TREE_BYTES", 3 * a.nbytes)  # budget for three: the last four stay
    get_index(prior, visible[:15], visible)
    trees = prior.cache["trees"]
    assert len(trees) == MAX_TREES and next(reversed(trees.values())).features == visible[:15]
    assert a in trees.values()  # used last but one


def test_projected_index_finds_exact_frames(monkeypatch):
    rng = np.random.default_rng(0)
    takes = []
    for s in range(3):  # random-walk motions: no two frames alike
        t = synthetic_take(n=400, seed=s)
        t.positions += np.cumsum(rng.normal(0, 2, t.positions.shape), axis=0)
        takes.append(t)
    prior = build_prior(takes)
    visible = tuple(CMU41)
    features = tuple(n for n in visible if n in RELIABLE)
    import core.search
    from core.search import features_of

    monkeypatch.setattr(core.search, "KEEP_FEATURES_BYTES", 0)  # full features let go: recomputed
    recomputing = get_index(prior, features, visible, reduce=8, reduce_above=100)
    prior.cache.clear()
    monkeypatch.undo()
    index = get_index(prior, features, visible, reduce=8, reduce_above=100)  # small: full features kept
    assert index.basis is not None and index.tree.m == 8
    full, _, _ = features_of(prior.positions, prior.indices(features), index.nset)
    some = np.array([[3, 700], [41, 41]])
    assert recomputing.data is None and np.array_equal(recomputing.vectors(some), full[some])  # same values
    assert index.data is not None and np.array_equal(index.vectors(some), full[some])
    assert index.nbytes >= recomputing.nbytes + full.nbytes
    frames = np.arange(410, 450)
    q = _features(prior.positions[frames].astype(np.float64), list(CMU41), features, visible)
    dist, idx = query(index, q, k=4)
    assert all(np.array_equal(a, b) for a, b in zip((dist, idx), query(recomputing, q, k=4)))
    assert np.array_equal(idx[:, 0], frames) and np.all(dist[:, 0] < 1e-2)
    assert np.all(np.diff(dist, axis=1) >= 0)
    assert all(len(set(row)) == 4 for row in idx)  # no frame counted twice


def test_indexes_sharing_body_frames_match_fresh_ones():
    """A second feature set normalised from the same markers reuses the first index's body frames
    (and the float32 normalisation): the same features and neighbours as an index built alone."""
    prior = build_prior([synthetic_take(n=300, seed=s) for s in range(2)])
    visible = tuple(CMU41)
    first = tuple(n for n in visible if n in RELIABLE)
    second = first[:8]
    get_index(prior, first, visible)
    shared = get_index(prior, second, visible)
    assert shared.centres is prior.cache["trees"][next(iter(prior.cache["trees"]))].centres
    prior.cache.clear()
    alone = get_index(prior, second, visible)
    assert np.array_equal(shared.tree.data, alone.tree.data)
    assert np.array_equal(shared.rotations, alone.rotations)
    points = prior.positions.astype(np.float64)
    want = _features(points, list(CMU41), second, visible)
    assert np.abs(alone.tree.data - want).max() < 1e-3  # float32 features of the float64 normalisation


def _random_walk_prior(n: int = 400, takes: int = 3):
    rng = np.random.default_rng(0)
    out = []
    for s in range(takes):  # random-walk motions: no two frames alike
        t = synthetic_take(n=n, seed=s)
        t.positions += np.cumsum(rng.normal(0, 2, t.positions.shape), axis=0)
        out.append(t)
    return build_prior(out)


def test_approximate_candidates_match_the_exact_search():
    """``eps`` only loosens the candidate search of a projected index: the re-ranked neighbours are
    those of the exact search (almost all of them, and the distances of any other within 1 %)."""
    prior = _random_walk_prior()
    visible = tuple(CMU41)
    features = tuple(n for n in visible if n in RELIABLE)
    index = get_index(prior, features, visible, reduce=8, reduce_above=100)
    rng = np.random.default_rng(1)
    frames = rng.integers(0, prior.n_frames, 60)
    points = prior.positions[frames].astype(np.float64) + rng.normal(0, 20, (60, len(CMU41), 3))
    q = _features(points, list(CMU41), features, visible)
    exact_d, exact_i = query(index, q, k=16)
    approx_d, approx_i = query(index, q, k=16, eps=0.3)
    shared = np.mean([len(set(a) & set(b)) / 16 for a, b in zip(exact_i, approx_i)])
    assert shared >= 0.98
    assert np.all(approx_d >= exact_d - 1e-9) and np.all(approx_d <= 1.01 * exact_d + 1e-9)
    loose_d, _ = query(index, q, k=16, eps=3.0)
    assert np.any(loose_d > exact_d + 1e-6)  # eps reaches the tree search


def test_full_feature_index_ignores_eps():
    prior = build_prior([synthetic_take(n=300, seed=s) for s in range(2)])
    visible = tuple(CMU41)
    features = tuple(n for n in visible if n in RELIABLE)
    index = get_index(prior, features, visible)
    assert index.basis is None
    q = _features(prior.positions[::37].astype(np.float64) + 5.0, list(CMU41), features, visible)
    assert all(np.array_equal(a, b) for a, b in zip(query(index, q, k=8), query(index, q, k=8, eps=3.0)))


def _hugepages_advised() -> bool:
    from core.search import _set_madvise_hugepage

    state = _set_madvise_hugepage(False)
    _set_madvise_hugepage(state)
    return state


def test_index_builds_without_huge_pages_and_restore_the_setting(monkeypatch):
    import pytest
    import core.search

    if core.search._set_madvise_hugepage is None:
        pytest.skip("this numpy has no huge-page switch")
    seen = []
    real = core.search.features_of
    monkeypatch.setattr(core.search, "features_of", lambda *a, **k: seen.append(_hugepages_advised()) or real(*a, **k))
    before = _hugepages_advised()
    for advised in (True, False):
        core.search._set_madvise_hugepage(advised)
        prior = build_prior([synthetic_take(n=100, seed=1)])
        get_index(prior, tuple(CMU41[:6]), tuple(CMU41[:20]))
        assert _hugepages_advised() is advised
    core.search._set_madvise_hugepage(before)
    assert seen == [False, False]


def test_kept_features_are_let_go_before_any_tree(monkeypatch):
    import core.search

    prior = _random_walk_prior(n=300, takes=2)
    visible = tuple(CMU41)
    sets = [tuple(n for n in visible if n in RELIABLE)[:8 + i] for i in range(MAX_TREES + 2)]
    indexes = [get_index(prior, f, visible, reduce=6, reduce_above=100) for f in sets]
    assert all(i.data is not None for i in indexes)
    full = [i.vectors(np.arange(5)) for i in indexes]
    prior.cache.clear()
    trees_only = sum(i.nbytes for i in indexes) - sum(i.data.nbytes for i in indexes)
    monkeypatch.setattr(core.search, "TREE_BYTES", trees_only + indexes[-1].data.nbytes)
    indexes = [get_index(prior, f, visible, reduce=6, reduce_above=100) for f in sets]
    assert len(prior.cache["trees"]) == len(sets)  # every tree stays
    assert [i.data is not None for i in indexes] == [False] * (len(sets) - 1) + [True]  # the last keeps its features
    assert all(np.array_equal(i.vectors(np.arange(5)), f) for i, f in zip(indexes, full))  # recomputed, same values


def test_small_pages_restores_numpy_setting_after_overlapping_builds():
    """Builds on two threads overlap out of order: the setting before the first comes back after the last."""
    from core import search

    if search._set_madvise_hugepage is None:
        pytest.skip("this numpy has no huge-page switch")
    before = search._set_madvise_hugepage(True)
    try:
        first, second = search.small_pages(), search.small_pages()
        first.__enter__()
        second.__enter__()
        first.__exit__(None, None, None)  # the first build ends while the second still runs
        assert search._set_madvise_hugepage(False) is False  # still off
        search._set_madvise_hugepage(False)
        second.__exit__(None, None, None)
        assert search._set_madvise_hugepage(True) is True  # on again, as before the first
    finally:
        search._set_madvise_hugepage(before)


def test_index_cache_is_safe_for_events_on_other_threads(monkeypatch):
    """Events of one fill share the library prior on a thread pool: an index stored by one event
    while another counts the cache's memory waits for it (it raised "OrderedDict mutated during
    iteration" before)."""
    import threading

    import core.search

    prior = _random_walk_prior(n=100, takes=2)
    visible = tuple(CMU41)
    features = tuple(n for n in visible if n in RELIABLE)
    for n in range(core.search.MAX_TREES):
        get_index(prior, features[:4 + n], visible)
    monkeypatch.setattr(core.search, "TREE_BYTES", 0)
    others = []
    size = core.search.Index.nbytes.fget

    def size_while_another_event_stores(index):
        if not others:  # the first count: another event stores its index meanwhile
            others.append(threading.Thread(target=get_index, args=(prior, features[:12], visible)))
            others[0].start()
            others[0].join(timeout=0.2)
        return size(index)

    monkeypatch.setattr(core.search.Index, "nbytes", property(size_while_another_event_stores))
    get_index(prior, features[:10], visible)
    others[0].join()
    assert ("index", features[:12]) == next(reversed(prior.cache["trees"]))[:2]


def test_kept_features_go_whenever_the_trees_are_over_their_budget(monkeypatch):
    """Up to ``MAX_TREES`` indexes stay, but their kept full features count against ``TREE_BYTES``."""
    import core.search

    prior = _random_walk_prior()
    visible = tuple(CMU41)
    features = tuple(n for n in visible if n in RELIABLE)
    first = get_index(prior, features, visible, reduce=8, reduce_above=100)
    second = get_index(prior, features[:12], visible, reduce=8, reduce_above=100)
    assert first.data is not None and second.data is not None  # within the default budget
    budget = first.nbytes - first.data.nbytes + second.nbytes  # room for one index's features
    prior.cache.clear()
    monkeypatch.setattr(core.search, "TREE_BYTES", budget)
    first = get_index(prior, features, visible, reduce=8, reduce_above=100)
    second = get_index(prior, features[:12], visible, reduce=8, reduce_above=100)
    assert first.data is None and second.data is not None  # the least recently used let go first
    assert len(prior.cache["trees"]) == 2  # both trees kept (MAX_TREES)
