"""``fill``: destinations checked before any work, --max-gap validated, a prior of another marker set skipped."""
import importlib
import json
import os

import numpy as np
import pytest

from core.__main__ import main
from core.c3d_io import read_c3d
from core.prior import build_prior, marker_set_mismatch, save_prior

core_fill = importlib.import_module("core.fill")  # the module: ``core.fill`` the attribute is the function


@pytest.fixture
def take_file(c3d41_dir, tmp_path):
    copy = tmp_path / "in.c3d"
    copy.write_bytes((c3d41_dir / "02_01.c3d").read_bytes())
    return copy


def _fill(take_file, tmp_path, *extra):
    return main(["fill", str(take_file), "-o", str(tmp_path / "out.c3d"), "--method", "linear", *extra])


def _one_line(err, *words):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for word in words:
        assert word in lines[0], err


def test_an_existing_report_is_not_replaced_without_overwrite(take_file, tmp_path, capsys):
    report = tmp_path / "r.json"
    report.write_text("keep me")
    assert _fill(take_file, tmp_path, "--report", str(report)) == 2
    _one_line(capsys.readouterr().err, "r.json", "--overwrite")
    assert report.read_text() == "keep me" and not (tmp_path / "out.c3d").exists()
    assert _fill(take_file, tmp_path, "--report", str(report), "--overwrite") == 0
    assert json.loads(report.read_text())["gaps"] is not None


def test_a_c3d_file_is_not_replaced_by_a_report(take_file, tmp_path, c3d41_dir, capsys):
    other = tmp_path / "other.c3d"
    other.write_bytes((c3d41_dir / "85_02.c3d").read_bytes())
    before = other.read_bytes()
    assert _fill(take_file, tmp_path, "--report", str(other)) == 2
    assert other.read_bytes() == before and not (tmp_path / "out.c3d").exists()


@pytest.mark.parametrize("kind", ["folder", "fifo", "device_link"])
def test_a_report_that_is_not_a_regular_file_fails_before_the_output(take_file, tmp_path, capsys, kind):
    target = tmp_path / "r.json"
    if kind == "folder":
        target.mkdir()
    elif kind == "fifo":
        if not hasattr(os, "mkfifo"):
            pytest.skip("no FIFOs")
        os.mkfifo(target)
    else:
        target.symlink_to("/dev/null")  # stands for /dev/full: a device must never be replaced by JSON
    for extra in ([], ["--overwrite"]):
        assert _fill(take_file, tmp_path, "--report", str(target), *extra) == 2
        _one_line(capsys.readouterr().err, "r.json", "not a regular file")
        assert not (tmp_path / "out.c3d").exists()
    assert os.path.lexists(target) and not target.is_file()
    if kind == "device_link":
        assert os.readlink(target) == "/dev/null"


def test_an_output_that_is_a_folder_or_device_is_refused_before_work(take_file, tmp_path, capsys):
    (tmp_path / "out.c3d").mkdir()
    assert _fill(take_file, tmp_path, "--overwrite") == 2
    _one_line(capsys.readouterr().err, "out.c3d", "not a regular file")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in read-only folders")
def test_an_unwritable_report_folder_fails_before_the_output(take_file, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert _fill(take_file, tmp_path, "--report", str(locked / "r.json")) == 2
        _one_line(capsys.readouterr().err, "cannot write")
        assert not (tmp_path / "out.c3d").exists()
    finally:
        locked.chmod(0o700)


def test_report_and_cache_follow_the_umask(take_file, tmp_path):
    old = os.umask(0o022)
    try:
        report = tmp_path / "r.json"
        assert _fill(take_file, tmp_path, "--report", str(report)) == 0
        assert report.stat().st_mode & 0o777 == 0o644
        cache = tmp_path / "lib.npz"
        assert main(["prior", "build", str(take_file), "-o", str(cache)]) == 0
        assert cache.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "-1", "0"])
def test_max_gap_must_be_positive_and_finite(take_file, tmp_path, capsys, value):
    assert _fill(take_file, tmp_path, f"--max-gap={value}") == 2
    _one_line(capsys.readouterr().err, "--max-gap")
    assert not (tmp_path / "out.c3d").exists()


def test_marker_set_mismatch_rule():
    prior = build_prior([], labels=["A", "B", "C"])
    assert marker_set_mismatch(prior, ["A", "B", "C", "X"]) is None  # the take has every prior marker
    assert marker_set_mismatch(prior, ["A", "B"]) is None  # the prior has every take marker
    assert marker_set_mismatch(prior, ["A", "B", "*0"], [False, False, True]) is None
    assert "another marker set" in marker_set_mismatch(prior, ["A", "B", "X"])


def _spy(monkeypatch):
    seen = []
    real = core_fill.fill

    def spy(take, **kwargs):
        seen.append(kwargs.get("prior"))
        return real(take, **kwargs)

    monkeypatch.setattr(core_fill, "fill", spy)
    return seen


def test_a_prior_of_another_marker_set_is_skipped_with_a_note(tmp_path, c3d41_dir, real_gaps_dir, capsys,
                                                              monkeypatch):
    cache = tmp_path / "cmu.npz"
    save_prior(build_prior([read_c3d(c3d41_dir / "02_01.c3d")]), cache)
    seen = _spy(monkeypatch)
    report = tmp_path / "r.json"
    squat = real_gaps_dir / "squat.c3d"  # 26 of the 41 CMU names among 53 markers
    assert main(["fill", str(squat), "-o", str(tmp_path / "o.c3d"), "--method", "linear",
                 "--prior", str(cache), "--report", str(report)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert seen == [None]
    assert err[0].startswith("note: ") and "squat.c3d" in err[0] and "another marker set" in err[0]
    payload = json.loads(report.read_text())
    assert payload["prior_used"] is False and "another marker set" in payload["notes"][0]


def test_a_prior_that_covers_the_take_is_used(tmp_path, c3d41_dir, capsys, monkeypatch):
    cache = tmp_path / "cmu.npz"
    save_prior(build_prior([read_c3d(c3d41_dir / "02_01.c3d")]), cache)
    seen = _spy(monkeypatch)
    for i, name in enumerate(("85_02.c3d", "01_01.c3d")):  # 01_01 has an extra point RBAC-1
        assert main(["fill", str(c3d41_dir / name), "-o", str(tmp_path / f"o{i}.c3d"), "--method", "linear",
                     "--prior", str(cache)]) == 0
        assert "note:" not in capsys.readouterr().err
    assert len(seen) == 2 and all(p is not None and p.n_frames == 343 for p in seen)
    assert np.isfinite(seen[0].positions).all()
