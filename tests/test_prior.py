"""Prior database: build by label, complete frames, motion at each resolution, caches, updates."""
import os
import shutil

import numpy as np
import pytest

import core.prior as prior_module
from core.errors import MarkerSetError
from core.markerset import CMU41
from core.prior import (build_prior, load_prior, merge_priors, prior_from_paths, read_manifest, save_prior,
                        update_prior)
from core.take import Take


def synthetic_take(n=120, rate=120.0, seed=0, labels=CMU41, path=None):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    base = rng.normal(0, 200, (1, len(labels), 3))
    pos = base + (100 * np.sin(2 * np.pi * t)[:, None, None] * rng.normal(0, 1, (1, len(labels), 3)))
    height = [1700 if n.endswith("HD") else 100 if n[1:] in ("ANK", "HEE", "TOE", "MT5") else 1000 for n in labels]
    pos[..., 2] += np.array(height, float)  # Z-up like the c3d41 takes
    return Take(list(labels), pos, rate, source_path=path)


def test_build_matches_labels_by_name_and_keeps_complete_frames():
    a = synthetic_take(seed=1)
    order = np.random.default_rng(0).permutation(len(CMU41))
    b0 = synthetic_take(seed=2)
    b = Take([CMU41[i] for i in order], b0.positions[:, order], 120.0)
    b.positions[50:53, 4] = np.nan  # a short gap splits the take into two clips
    prior = build_prior([a, b])
    assert prior.labels == CMU41
    assert prior.n_frames == 120 + 117 and prior.n_clips == 3
    assert np.allclose(prior.positions[120:170], b0.positions[:50], atol=1e-3)  # float32 storage
    assert [s["up"] for s in prior.sources] == [2, 2]
    assert prior.positions.dtype == np.float32


def test_misfit_marker_set_is_refused_with_the_file_name():
    a = synthetic_take()
    b = synthetic_take(labels=CMU41[:-1], path="/data/short.c3d")
    with pytest.raises(MarkerSetError, match=r"short\.c3d.*RMT5"):
        build_prior([a, b], labels=CMU41)
    # Without a label list the common markers are used.
    assert build_prior([a, b]).labels == CMU41[:-1]


def test_motion_at_each_resolution():
    rate = 120.0
    t = np.arange(200) / rate
    pos = np.zeros((200, 1, 3))
    pos[:, 0, 0] = 3.0 * t ** 2  # v = 6 t, a = 6
    pos[:, 0, 2] = 1000.0
    prior = build_prior([Take(["X"], pos, rate)], labels=["X"])
    assert prior.level_rates == [120.0, 60.0, 30.0]
    frames = np.array([[50, 100], [150, 60]])
    for r in prior.level_rates:
        p, v, a = prior.motion(frames, [0], r)
        assert p.shape == (2, 2, 1, 3)
        assert np.allclose(v[..., 0, 0], 6 * t[frames], atol=1e-3)
        assert np.allclose(a[..., 0, 0], 6.0, atol=1e-2)
    _, v, a = prior.motion(np.array([0, 199]), [0], 30.0)  # clip ends: one-sided, no acceleration
    assert np.all(a == 0) and np.all(np.isfinite(v))


def test_save_load_roundtrip(tmp_path):
    prior = build_prior([synthetic_take(seed=3), synthetic_take(seed=4, rate=60.0)])
    path = tmp_path / "lib.npz"
    save_prior(prior, path)
    loaded = load_prior(path)
    assert loaded.labels == prior.labels
    assert np.array_equal(loaded.positions, prior.positions)
    assert np.array_equal(loaded.clips, prior.clips) and np.array_equal(loaded.rates, prior.rates)
    assert read_manifest(path)["sources"][1]["kept"] == 120
    (tmp_path / "bad.npz").write_bytes(b"not a cache")
    with pytest.raises(ValueError, match="bad.npz: not a prior cache"):
        load_prior(tmp_path / "bad.npz")


def test_merge_on_common_labels():
    a = build_prior([synthetic_take(seed=1)])
    b = build_prior([synthetic_take(seed=2, labels=CMU41[:30])])
    merged = merge_priors([a, b])
    assert merged.labels == CMU41[:30] and merged.n_frames == 240 and merged.n_clips == 2
    assert merged.sources[1]["clips"] == [1, 2]


@pytest.fixture
def small_folder(tmp_path, c3d41_dir):
    folder = tmp_path / "takes"
    folder.mkdir()
    for name in ("02_01.c3d", "HDM_dg_06-03_03_120.c3d"):
        shutil.copy(c3d41_dir / name, folder / name)
    return folder


def test_update_reads_only_new_and_changed_files(small_folder, tmp_path, c3d41_dir, monkeypatch):
    reads = []
    real_read = prior_module._read
    monkeypatch.setattr(prior_module, "_read", lambda p: reads.append(p.name) or real_read(p))
    cache = tmp_path / "lib.npz"
    first = update_prior([small_folder], cache)
    assert sorted(reads) == ["02_01.c3d", "HDM_dg_06-03_03_120.c3d"]
    assert first.labels == CMU41 and first.n_frames > 500

    reads.clear()
    again = update_prior([small_folder], cache)
    assert reads == [] and np.array_equal(again.positions, first.positions)

    shutil.copy(c3d41_dir / "85_02.c3d", small_folder / "85_02.c3d")
    os.utime(small_folder / "02_01.c3d", (1e9, 1e9))  # changed mtime: re-read
    reads.clear()
    grown = update_prior([small_folder], cache)
    assert sorted(reads) == ["02_01.c3d", "85_02.c3d"]
    assert grown.n_frames == first.n_frames + 810
    assert len(read_manifest(cache)["sources"]) == 3

    via_paths = prior_from_paths([cache])
    assert via_paths.n_frames == grown.n_frames
    both = prior_from_paths([small_folder / "85_02.c3d", cache])
    assert both.n_frames == grown.n_frames + 810


def test_real_files_with_another_marker_set_are_refused(real_gaps_dir, c3d41_dir):
    with pytest.raises(MarkerSetError, match="squat.c3d"):
        prior_from_paths([c3d41_dir / "02_01.c3d", real_gaps_dir / "squat.c3d"], labels=CMU41)


def test_prior_command_builds_updates_and_describes(small_folder, tmp_path, capsys):
    from core.__main__ import main

    cache = tmp_path / "lib.npz"
    assert main(["prior", "build", str(small_folder), "-o", str(cache)]) == 0
    out = capsys.readouterr().out
    assert "545 in 2 clips" in out and "sources: 2" in out
    assert main(["prior", "info", str(cache)]) == 0
    assert "02_01.c3d: 343 of 343 frames complete" in capsys.readouterr().out
    assert main(["prior", "info", str(tmp_path / "missing.npz")]) == 2
    assert "not a prior cache" in capsys.readouterr().err
    assert main(["prior", "build", str(small_folder), "-o", str(tmp_path / "lib.bin")]) == 2


def test_a_take_without_frames_contributes_nothing():
    # A 0-frame take (a valid C3D file) made build_prior fail with a reshape error, which ended
    # 'prior build' and 'evaluate' on any folder holding such a file.
    empty = Take(list(CMU41), np.zeros((0, len(CMU41), 3)), 120.0)
    prior = build_prior([synthetic_take(seed=1), empty])
    assert prior.n_frames == 120 and prior.sources[1]["kept"] == 0
    assert build_prior([empty]).n_frames == 0


@pytest.mark.parametrize("up", [2, 1])
@pytest.mark.parametrize("marker_major", [False, True])
def test_frames_prior_is_the_prior_of_the_take_with_its_other_frames_hidden(up, marker_major):
    from core.prior import frames_prior

    take = synthetic_take(n=200, seed=3)
    if marker_major:  # the memory order of takes read from C3D files: each marker's frames contiguous
        take = Take(list(take.labels), np.ascontiguousarray(take.positions.transpose(1, 0, 2)).transpose(1, 0, 2),
                    take.rate)
    labels = list(CMU41[:12])
    keep = np.ones(200, dtype=bool)
    keep[[0, 40, 41, 97, 199]] = False
    keep[150:152] = False
    keep[120:122] = True  # runs shorter than 3 frames are dropped, as build_prior drops them
    keep[118:120] = keep[122:124] = False
    got = frames_prior(take, labels, keep, up)
    hidden = take.positions[:, take.indices(labels)]
    hidden[~keep] = np.nan
    want = build_prior([Take(labels, hidden, take.rate)], labels=labels, up=up)
    assert np.array_equal(got.positions, want.positions) and got.positions.strides == want.positions.strides
    assert np.array_equal(got.clips, want.clips) and np.array_equal(got.rates, want.rates)
    assert got.labels == want.labels and got.sources == want.sources and got.levels == want.levels


def test_frames_prior_leaves_out_frames_with_infinite_samples_as_build_prior():
    from core.prior import frames_prior

    take = synthetic_take(n=50, seed=1)
    take.positions[20, 3, 1] = np.inf
    labels = list(take.labels)
    built = build_prior([take], labels=labels, up=2)
    kept = frames_prior(take, labels, np.ones(50, dtype=bool), up=2)
    assert kept.n_frames == built.n_frames == 49
    assert np.array_equal(kept.positions, built.positions)


def test_a_prior_folder_is_read_once_per_process_until_its_files_change(tmp_path, monkeypatch):
    from core.c3d_io import write_c3d

    folder = tmp_path / "library"
    folder.mkdir()
    for seed in (1, 2):
        write_c3d(synthetic_take(seed=seed), str(folder / f"take{seed}.c3d"))
    reads = []
    original = prior_module._read
    monkeypatch.setattr(prior_module, "_read", lambda path: reads.append(path.name) or original(path))
    first = prior_from_paths([folder])
    assert sorted(reads) == ["take1.c3d", "take2.c3d"]
    first.cache["trees"] = "built by an earlier fill"
    reads.clear()
    assert prior_from_paths([folder]) is first and reads == []  # with its search trees
    assert prior_from_paths([str(folder)]) is first
    os.utime(folder / "take2.c3d", ns=(10**18, 10**18))  # a changed file: read again
    again = prior_from_paths([folder])
    assert again is not first and sorted(reads) == ["take1.c3d", "take2.c3d"]
    write_c3d(synthetic_take(seed=3), str(folder / "take3.c3d"))  # a new file in the folder
    assert prior_from_paths([folder]).n_frames == 3 * 120
