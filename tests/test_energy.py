"""The fill energy: gradient against finite differences, band matrix against the gradient."""
import numpy as np
import pytest

from core.energy import Problem, band_matvec, energy, marker_bands, rhs


def make_problem(seed=0, L=14, q=3, bones=False, pose_weight=False):
    rng = np.random.default_rng(seed)
    known = rng.normal(0, 50, (L, q, 3))
    unknown = np.zeros((L, q), bool)
    unknown[3:10, 0] = True
    unknown[4:12, 1] = True
    unknown[0:5, 2] = True  # an edge gap
    known[unknown] = np.nan
    p = Problem(known=known, unknown=unknown, pose=rng.normal(0, 50, (L, q, 3)),
                velocity=rng.normal(0, 300, (L, q, 3)), acceleration=rng.normal(0, 3000, (L, q, 3)),
                weight=rng.uniform(1, 5, L), dt=1 / 30, w_pose=0.7, w_motion=1.3, w_smooth=4.0,
                pose_weight=rng.uniform(0.2, 1, (L, q)) if pose_weight else None)
    if bones:
        p.anchors = rng.normal(0, 50, (L, 2, 3))
        p.bones = np.array([[0, 1], [0, 3], [1, 4], [2, 3]])
        p.lengths = np.array([40.0, 60.0, 30.0, 80.0])
        p.bone_weight = 2.0
    return p


@pytest.mark.parametrize("bones", [False, True])
@pytest.mark.parametrize("pose_weight", [False, True])
def test_gradient_matches_finite_differences(bones, pose_weight):
    p = make_problem(bones=bones, pose_weight=pose_weight)
    rng = np.random.default_rng(5)
    x = p.start() + np.where(p.unknown[..., None], rng.normal(0, 10, p.known.shape), 0.0)
    value, grad = energy(x, p)
    assert np.all(grad[~p.unknown] == 0)
    h = 1e-4
    for t, m in zip(*np.nonzero(p.unknown)):
        for c in range(3):
            e = np.zeros_like(x)
            e[t, m, c] = h
            numeric = (energy(x + e, p)[0] - energy(x - e, p)[0]) / (2 * h)
            assert numeric == pytest.approx(grad[t, m, c], rel=1e-5, abs=1e-5)


def test_band_matrix_is_half_the_hessian():
    p = make_problem(pose_weight=True)
    rng = np.random.default_rng(2)
    x = p.start() + np.where(p.unknown[..., None], rng.normal(0, 10, p.known.shape), 0.0)
    _, grad = energy(x, p)
    b = rhs(p)
    diagonals, off1, off2 = marker_bands(p)
    for m in range(p.unknown.shape[1]):
        ax = band_matvec(diagonals[:, m], off1, off2, x[:, m])
        u = p.unknown[:, m]
        assert np.allclose(2 * (ax - b[:, m])[u], grad[u, m], rtol=1e-9, atol=1e-8)


def test_energy_is_zero_when_targets_are_consistent():
    L, q = 12, 1
    t = np.arange(L) / 30.0
    traj = np.stack([np.sin(3 * t), t ** 2, 0 * t], axis=1)[:, None, :] * 100
    vel = np.zeros_like(traj)
    acc = np.zeros_like(traj)
    vel[1:-1] = (traj[2:] - traj[:-2]) / (2 / 30)
    acc[1:-1] = (traj[2:] - 2 * traj[1:-1] + traj[:-2]) * 900
    unknown = np.zeros((L, q), bool)
    unknown[4:8] = True
    known = traj.copy()
    known[unknown] = np.nan
    p = Problem(known, unknown, traj, vel, acc, np.ones(L), 1 / 30)
    value, grad = energy(traj, p)
    assert value == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(grad, 0)
