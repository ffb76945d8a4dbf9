"""Speed machinery: BLAS threads limited in every fill, the kNN reference and the real-mask protocol."""
from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from conftest import data_dir
from core.fill import METHODS, EventFill, fill, register_method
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
    from core.evaluate import restrict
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
