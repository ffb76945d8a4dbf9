"""kd-tree search of prior poses: exact hits, invariance to the query's placement, cached trees."""
import numpy as np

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


def test_trees_are_cached_per_subset():
    prior = build_prior([synthetic_take(n=200, seed=1)])
    visible = tuple(CMU41[:20])
    a = get_index(prior, visible[:5], visible)
    assert get_index(prior, visible[:5], visible) is a
    b = get_index(prior, visible[:6], visible)
    assert b is not a
    for i in range(MAX_TREES + 1):
        get_index(prior, visible[:7 + i], visible)
    assert len(prior.cache["trees"]) == MAX_TREES


def test_velocity_features_extend_the_feature_vector():
    prior = build_prior([synthetic_take(n=200, seed=1)])
    visible = tuple(CMU41)
    plain = get_index(prior, visible[:4], visible)
    with_v = get_index(prior, visible[:4], visible, rate=120.0, velocity_weight=0.1)
    assert plain.tree.m == 12 and with_v.tree.m == 24
