"""Shared array helpers: runs, windows, dilation, distance statistics, Kabsch."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.arrays import column_runs, dilate, distance_statistics, kabsch, runs, window_starts


def test_runs_and_column_runs():
    mask = np.array([1, 1, 0, 1, 0, 0, 1], bool)
    starts, stops = runs(mask)
    assert starts.tolist() == [0, 3, 6] and stops.tolist() == [2, 4, 7]
    cols, starts, stops = column_runs(np.stack([mask, ~mask], axis=1))
    assert cols.tolist() == [0, 0, 0, 1, 1] and starts.tolist() == [0, 3, 6, 2, 4] and stops.tolist() == [2, 4, 7, 3, 6]


def test_window_starts():
    ok = np.array([1, 1, 1, 0, 1, 1], bool)
    assert window_starts(ok, 2).tolist() == [0, 1, 4]
    assert window_starts(ok, 3).tolist() == [0]
    assert window_starts(ok, 7).size == 0 and window_starts(ok, 0).size == 0


def test_dilate_matches_a_convolution_and_handles_short_masks():
    rng = np.random.default_rng(0)
    mask = rng.random(200) < 0.05
    want = np.convolve(mask.astype(int), np.ones(7, int), mode="same") > 0
    assert np.array_equal(dilate(mask, 3), want)
    assert dilate(np.array([False, True, False]), 5).tolist() == [True, True, True]


def test_distance_statistics_over_frames_seen_together():
    positions = np.zeros((4, 2, 3))
    positions[:, 1, 0] = [10.0, 12.0, np.nan, 14.0]
    mean, std, count = distance_statistics(positions, 0)
    assert count.tolist() == [4, 3] and np.isclose(mean[1], 12.0) and np.isclose(std[1], np.sqrt(8 / 3))


def test_kabsch_returns_proper_rotations_for_reflected_points():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(6, 3))
    target = source * [1, 1, -1]  # a mirror image: the best proper rotation is not a reflection
    rotation, _ = kabsch(source, target)
    assert np.isclose(np.linalg.det(rotation), 1.0)
    r = Rotation.random(random_state=1).as_matrix()
    rotation, translation = kabsch(source, source @ r.T + [1, 2, 3])
    np.testing.assert_allclose(rotation, r, atol=1e-12)
    np.testing.assert_allclose(translation, [1, 2, 3], atol=1e-12)


def test_polar_kabsch_matches_the_svd_solution():
    rng = np.random.default_rng(0)
    src, dst = rng.normal(0, 100, (200, 4, 3)), rng.normal(0, 100, (200, 4, 3))
    src[3] = 0.0  # degenerate fit: must stay finite
    r, t = kabsch(src, dst)
    cs, cd = src.mean(1, keepdims=True), dst.mean(1, keepdims=True)
    u, _, vt = np.linalg.svd(np.einsum("nmi,nmj->nij", src - cs, dst - cd))
    u[:, :, 2] *= np.sign(np.linalg.det(u @ vt))[:, None]
    want = (u @ vt).transpose(0, 2, 1)
    ok = np.arange(200) != 3
    assert np.allclose(r[ok], want[ok], atol=1e-9) and np.isfinite(r).all() and np.isfinite(t).all()
    assert np.allclose(np.linalg.det(r), 1.0)


def test_distance_statistics_of_several_markers_are_those_of_each_alone():
    from core.arrays import cache_distance_statistics, distance_statistics_of, take_distance_statistics
    from core.take import Take
    from core.take_cache import DISTANCE_STATISTICS

    rng = np.random.default_rng(4)
    positions = rng.normal(0, 300, (2500, 9, 3))  # > STATISTIC_FRAMES: every 3rd frame
    positions[rng.random(positions.shape[:2]) < 0.1] = np.nan
    positions[:, 5] = np.nan  # never seen
    mean, std, count = distance_statistics_of(positions, [4, 0, 5])
    for row, marker in enumerate([4, 0, 5]):
        alone = distance_statistics(positions, marker)
        for got, want in zip((mean[row], std[row], count[row]), alone):
            np.testing.assert_array_equal(got, want)  # the same sums in the same order
    take = Take([f"M{i}" for i in range(9)], positions, 100.0)
    trial = take.with_positions(positions.copy())
    trial.cache.derive(take, slice(0, 10))
    cache_distance_statistics(trial, [2, 7, 2])  # cached on the source, which the trial answers with
    assert take.cache.held(DISTANCE_STATISTICS) == 2 and trial.cache.held(DISTANCE_STATISTICS) == 0
    assert take.cache.peek(DISTANCE_STATISTICS, 2) is not None and take.cache.peek(DISTANCE_STATISTICS, 7) is not None
    for marker in (2, 7):
        for got, want in zip(take_distance_statistics(trial, marker), distance_statistics(positions, marker)):
            np.testing.assert_array_equal(got, want)
            assert not got.flags.writeable


def test_three_point_kabsch_matches_the_svd_solution():
    """Three points: the polar factor of the covariance completed by the triangles' normals, the
    SVD's rotation (mirrored triangles and lines go to the SVD)."""
    rng = np.random.default_rng(6)
    src = rng.normal(0, 100, (300, 3, 3))
    rotations = Rotation.random(300, random_state=2).as_matrix()
    dst = np.einsum("nij,npj->npi", rotations, src) + rng.normal(0, 3, (300, 3, 3)) + 40.0
    dst[:10] *= [1, 1, -1]  # mirrored: the best proper rotation is no polar factor
    src[10:15, 2] = 2 * src[10:15, 1] - src[10:15, 0]  # collinear source: the fit is not unique
    dst[15:18] = dst[15:18, :1]  # coincident target points
    r, t = kabsch(src, dst)
    cs, cd = src.mean(1, keepdims=True), dst.mean(1, keepdims=True)
    u, _, vt = np.linalg.svd(np.einsum("nmi,nmj->nij", dst - cd, src - cs))
    u[:, :, 2] *= np.where(np.sign(np.linalg.det(u @ vt)) == 0, 1.0, np.sign(np.linalg.det(u @ vt)))[:, None]
    want = u @ vt
    np.testing.assert_allclose(r, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t, cd[:, 0] - np.einsum("nij,nj->ni", want, cs[:, 0]), rtol=0, atol=1e-9)
    assert np.allclose(np.linalg.det(r), 1.0)


@pytest.mark.parametrize("bend", [3e-6, 3e-4, 3e-3, 3e-2])
def test_three_point_kabsch_near_a_line_matches_the_svd_solution(bend):
    """Nearly collinear triangles are ill-conditioned for the normal-completed fit: below
    ``NORMAL_SINE`` they go to the SVD, so a marker carried 300 mm off the line lands where the
    SVD's rotation puts it, within 1e-8 mm."""
    rng = np.random.default_rng(3)
    n = 2000
    p0 = rng.normal(0, 100, (n, 3))
    d1 = rng.normal(size=(n, 3))
    d1 /= np.linalg.norm(d1, axis=1)[:, None]
    perp = np.cross(d1, rng.normal(size=(n, 3)))
    perp /= np.linalg.norm(perp, axis=1)[:, None]
    src = np.stack([p0, p0 + 100 * d1, p0 + 200 * (d1 + bend * perp)], axis=1)
    rotations = Rotation.random(n, random_state=5).as_matrix()
    dst = np.einsum("nij,npj->npi", rotations, src) + rng.normal(0, 0.5, src.shape)
    r, t = kabsch(src, dst)
    cs, cd = src.mean(1, keepdims=True), dst.mean(1, keepdims=True)
    u, _, vt = np.linalg.svd(np.einsum("nmi,nmj->nij", dst - cd, src - cs))
    u[:, :, 2] *= np.sign(np.linalg.det(u @ vt))[:, None]
    want = u @ vt
    off = p0 + 300 * perp
    carried = np.einsum("nij,nj->ni", r, off) + t
    expected = np.einsum("nij,nj->ni", want, off - cs[:, 0]) + cd[:, 0]
    assert np.abs(carried - expected).max() < 1e-8
