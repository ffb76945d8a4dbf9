"""Local ridge regression of the data-driven fill (core.methods.regression)."""
import numpy as np
import pytest

from core.methods.datadriven import DataDrivenOptions
from core.methods.regression import combine, ridge_coefficients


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


def test_pose_model_is_validated():
    assert DataDrivenOptions(pose_model="ridge").pose_model == "ridge"
    with pytest.raises(ValueError, match="pose model"):
        DataDrivenOptions(pose_model="median")
