"""The data-driven variants kept for measurement outside the product (scripts/datadriven_variants.py):
the local ridge regression (scripts/ridge_regression.py), the paper's heading alignment, bone terms."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

from datadriven_variants import variant  # noqa: E402
from ridge_regression import combine, near_duplicates, ridge_coefficients  # noqa: E402


def _neighbours(rng, L=5, k=16, D=30, q=2, noise=0.0):
    features = rng.normal(size=(L, k, D)) * 50.0
    query = rng.normal(size=(L, D)) * 50.0
    slope = rng.normal(size=(D, q * 3)) * 0.1
    offset = rng.normal(size=(q * 3,)) * 100.0
    targets = (features @ slope + offset).reshape(L, k, q, 3)
    targets = targets + rng.normal(size=targets.shape) * noise
    truth = (query @ slope + offset).reshape(L, q, 3)
    weights = rng.uniform(0.5, 1.5, size=(L, k))
    return features, query, weights / weights.sum(axis=1, keepdims=True), targets, truth


def test_recovers_an_exactly_linear_relation():
    rng = np.random.default_rng(0)
    features, query, weights, targets, truth = _neighbours(rng, D=6)  # k > D: a determined fit
    coefficients, variance, ratio = ridge_coefficients(features, query, weights, targets)
    predicted = combine(coefficients, targets)
    mean = combine(weights, targets)
    assert np.isfinite(ratio)
    assert np.abs(predicted - truth).max() < 0.05 * np.abs(mean - truth).max()
    assert np.allclose(coefficients.sum(axis=1), 1.0)
    assert variance.shape == (5, 2) and variance.max() < 1.0


def test_beats_the_mean_with_more_dimensions_than_neighbours():
    rng = np.random.default_rng(1)
    # The relation lives in a few directions of a 60-dimensional feature space (as poses do).
    L, k, D = 40, 16, 60
    latent = rng.normal(size=(L, k + 1, 3)) * 50.0
    mix = rng.normal(size=(3, D))
    features = latent[:, :k] @ mix + rng.normal(size=(L, k, D))
    query = latent[:, k] @ mix
    slope = rng.normal(size=(3, 6)) * 0.3
    targets = (latent[:, :k] @ slope).reshape(L, k, 2, 3)
    truth = (latent[:, k] @ slope).reshape(L, 2, 3)
    weights = np.full((L, k), 1.0 / k)
    coefficients, _, _ = ridge_coefficients(features, query, weights, targets)
    ridge = np.linalg.norm(combine(coefficients, targets) - truth, axis=2).mean()
    mean = np.linalg.norm(combine(weights, targets) - truth, axis=2).mean()
    assert ridge < 0.3 * mean


def test_falls_back_to_the_mean_when_ill_posed():
    rng = np.random.default_rng(2)
    features, query, weights, targets, _ = _neighbours(rng)
    same = np.repeat(features[:, :1], features.shape[1], axis=1)  # neighbours all alike: no slope to fit
    coefficients, _, _ = ridge_coefficients(same, query, weights, targets)
    assert np.allclose(coefficients, weights)
    # Targets unrelated to the features: leave-one-out picks the mean (ratio inf).
    noise = rng.normal(size=targets.shape) * 100.0
    coefficients, _, ratio = ridge_coefficients(features, query, weights, noise)
    assert ratio == np.inf and np.allclose(coefficients, weights)


def test_the_variants_are_not_options_of_the_product():
    from core.fill import METHODS

    for name in ("pose_model", "align", "bones"):
        with pytest.raises(ValueError, match=f"unknown option.*{name!r}"):
            METHODS["datadriven"].parse({name: None})
    with pytest.raises(ValueError, match="variant"):
        with variant(pose_model="median"):
            pass


def test_near_copies_are_held_out_together():
    """Neighbours come in near-copies (consecutive prior frames): holding out one alone lets its copy
    predict it, so noise looks fitted; holding out the copies together shows there is nothing to fit."""
    rng = np.random.default_rng(3)
    features, query, weights, _, _ = _neighbours(rng, L=8, k=8, D=30)
    features = np.repeat(features[:, :8:2], 2, axis=1) + rng.normal(size=features.shape) * 0.01
    noise = np.repeat(rng.normal(size=(8, 4, 2, 3)) * 100.0, 2, axis=1)
    _, _, alone = ridge_coefficients(features, query, weights, noise)
    source = np.zeros((8, 8), dtype=int)
    frame = np.repeat(np.arange(0, 400, 100)[None, :], 2, axis=1).repeat(8, axis=0)  # pairs 0,0,100,100,...
    frame = np.sort(frame, axis=1)
    frame[:, 1::2] += 1
    together = near_duplicates(source, frame, span=2)
    assert together[0, 0, 1] and not together[0, 0, 2]
    coefficients, _, grouped = ridge_coefficients(features, query, weights, noise, together=together)
    assert np.isfinite(alone) and grouped == np.inf and np.allclose(coefficients, weights)


def test_datadriven_ridge_fills_a_limb_gap(c3d41_dir):
    from core import fill
    from core.c3d_io import read_c3d
    from core.markerset import SCENARIOS

    take = read_c3d(str(c3d41_dir / "85_02.c3d"))
    cols = take.indices(SCENARIOS["left_arm"])
    positions = take.positions.copy()
    positions[400:520, cols] = np.nan
    punched = take.with_positions(positions)
    from core.methods import datadriven as dd

    plain = (dd._local_align, dd.mean_targets, dd.event_problem)
    default = fill(punched, method="datadriven")
    error = lambda r: np.linalg.norm(r.positions[400:520, cols] - take.positions[400:520, cols], axis=2).mean()  # noqa: E731
    observed = ~punched.missing
    for chosen in ({"pose_model": "ridge"}, {"align": "heading"}, {"align": "heading", "pose_model": "ridge"}):
        with variant(**chosen):
            result = fill(punched, method="datadriven")
        assert (dd._local_align, dd.mean_targets, dd.event_problem) == plain  # restored after the block
        assert not result.unfilled and result.filled[400:520, cols].all()
        assert np.array_equal(result.positions[observed], punched.positions[observed])
        assert not np.array_equal(result.positions, default.positions), chosen
        assert error(result) < error(fill(punched, method="linear"))
    with variant():
        assert np.array_equal(fill(punched, method="datadriven").positions, default.positions)
