"""The shoot as the library: each take's prior holds every other take of its marker set, never itself."""
import dataclasses
import os

import numpy as np
import pytest

from core.batch import plan_jobs, run_serial
from core.c3d_io import write_c3d
from core.shoot import build_shoot, fill_with_shoot, leave_out, read_shoot
from core.take import Take


def _take(path, labels, frames, seed):
    rng = np.random.default_rng(seed)
    positions = np.cumsum(rng.normal(size=(frames, len(labels), 3)), axis=0) + [0.0, 0.0, 1000.0]
    return Take(list(labels), positions, 100.0, source_path=str(path))


def _shoot(tmp_path):
    labels, other = ["A", "B", "C"], ["X", "Y", "Z", "W"]
    takes = [_take(tmp_path / f"t{i}.c3d", labels, 50 + 10 * i, i) for i in range(3)]
    takes.append(_take(tmp_path / "alone.c3d", other, 40, 9))
    return takes


def _sources(prior):
    return sorted(os.path.basename(s["path"]) for s in prior.sources)


def test_each_take_gets_the_other_takes_of_its_marker_set(tmp_path):
    takes = _shoot(tmp_path)
    shoot = build_shoot(takes)
    for i in range(3):
        prior = shoot.for_file(takes[i].source_path)
        assert _sources(prior) == sorted(f"t{j}.c3d" for j in range(3) if j != i)
        assert prior.n_frames == sum(50 + 10 * j for j in range(3) if j != i)
        own = takes[i].positions[:5].astype(np.float32)
        assert not any(np.array_equal(prior.positions[a:a + 5], own) for a in range(prior.n_frames - 4))
    assert shoot.for_file(takes[3].source_path) is None  # alone in its marker set
    assert shoot.for_file(tmp_path / "elsewhere.c3d") is None


def test_leave_out_keeps_the_other_frames_exactly(tmp_path):
    takes = _shoot(tmp_path)[:3]
    full = build_shoot(takes).priors[0]
    without = leave_out(full, takes[1].source_path)
    assert np.array_equal(without.positions, np.concatenate([full.positions[:50], full.positions[110:]]))
    assert leave_out(leave_out(without, takes[0].source_path), takes[2].source_path) is None


def test_batch_fills_each_file_with_its_shoot_prior_and_caches_it(tmp_path, monkeypatch):
    in_dir, out_dir, cache = tmp_path / "in", tmp_path / "out", tmp_path / "cache"
    in_dir.mkdir()
    for i, take in enumerate(_shoot(in_dir)[:3]):
        take.positions[20:25, 1] = np.nan
        take.source_path = None  # written without a template
        write_c3d(take, in_dir / f"t{i}.c3d")
    jobs = plan_jobs(in_dir, out_dir)
    shoot = build_shoot(read_shoot([job.source for job in jobs]), cache)
    assert len(list(cache.glob("shoot-*.npz"))) == 1
    seen = []
    import core.batch as batch

    real = batch.fill_task
    monkeypatch.setattr(batch, "fill_task", lambda job, method, prior, settings: seen.append(
        (os.path.basename(job.source), _sources(prior))) or real(job, method, prior, settings))
    rows = run_serial(jobs, method="datadriven", prior=shoot, task=fill_with_shoot)
    assert [r["status"] for r in rows] == ["filled"] * 3
    assert len(seen) == 3 and all(name not in sources and len(sources) == 2 for name, sources in seen)


def test_a_folder_prior_leaves_the_take_out_and_reads_nothing_while_the_folder_is_unchanged(tmp_path, monkeypatch):
    import core.shoot
    from core.shoot import folder_prior

    folder, cache = tmp_path / "session", tmp_path / "cache"
    folder.mkdir()
    takes = _shoot(folder)
    for take in takes:
        write_c3d(dataclasses.replace(take, source_path=None), take.source_path)
    (folder / "broken.c3d").write_bytes(b"not a c3d file")
    (folder / "sub").mkdir()
    write_c3d(dataclasses.replace(takes[0], source_path=None), folder / "sub" / "elsewhere.c3d")  # another session: not used
    reads = []

    def read(path):
        reads.append(os.path.basename(path))
        from core.c3d_io import read_c3d
        return read_c3d(path)

    answer = folder_prior(takes[1], cache, read)
    assert not answer.cached and _sources(answer.prior) == ["t0.c3d", "t2.c3d"]
    assert sorted(reads) == ["alone.c3d", "broken.c3d", "t0.c3d", "t1.c3d", "t2.c3d"]
    assert sorted(os.listdir(folder)) == ["alone.c3d", "broken.c3d", "sub", "t0.c3d", "t1.c3d", "t2.c3d"]
    reads.clear()
    again = folder_prior(takes[0], cache, read)  # another take of the folder: the same cache serves it
    assert again.cached and reads == [] and _sources(again.prior) == ["t1.c3d", "t2.c3d"]
    with monkeypatch.context() as patch:
        patch.setattr(core.shoot, "load_prior", lambda path: pytest.fail(f"{path} loaded again"))
        assert folder_prior(takes[0], cache, read).prior is again.prior  # kept with its search trees
    alone = folder_prior(takes[3], cache, read)
    assert alone.prior is None and "marker set" in alone.reason and "t0.c3d: another marker set" in alone.reason
    reads.clear()
    os.utime(folder / "t2.c3d", (1, 1))
    answer = folder_prior(takes[1], cache, read)
    assert not answer.cached and reads == ["t2.c3d"]
    os.remove(folder / "t0.c3d")
    assert _sources(folder_prior(takes[1], cache, read).prior) == ["t2.c3d"]


def test_a_folder_prior_stops_when_asked_and_writes_nothing(tmp_path):
    from core.shoot import folder_prior

    takes = _shoot(tmp_path / "session")
    (tmp_path / "session").mkdir()
    for take in takes:
        write_c3d(dataclasses.replace(take, source_path=None), take.source_path)
    asked = []
    answer = folder_prior(takes[0], tmp_path / "cache", progress=lambda done, total: asked.append(1) is not None)
    assert answer.prior is None and answer.stopped and "stopped" in answer.reason and len(asked) == 1
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_a_take_alone_in_its_folder_has_no_folder_prior(tmp_path):
    from core.shoot import folder_prior

    take = _take(tmp_path / "only.c3d", ["A", "B", "C"], 30, 1)
    write_c3d(dataclasses.replace(take, source_path=None), take.source_path)
    answer = folder_prior(take, tmp_path / "cache")
    assert answer.prior is None and "no other C3D take" in answer.reason
    assert not (tmp_path / "cache").exists()
