"""scripts/batch_fill.py run with the bpy module: a folder in, filled files out, a line per file."""
from __future__ import annotations

import os
import re
import subprocess
import sys

import bpy
import numpy as np
import pytest

from .conftest import ROOT, data_file

SCRIPT = ROOT / "scripts" / "batch_fill.py"


def test_batch_fills_a_folder(tmp_path):
    import ezc3d

    inputs = tmp_path / "in"
    (inputs / "sub").mkdir(parents=True)
    squat = data_file("real_gaps", "squat.c3d")
    os.symlink(squat, inputs / "squat.c3d")
    os.symlink(data_file("c3d41", "02_01.c3d"), inputs / "sub" / "walk.c3d")
    (inputs / "broken.c3d").write_bytes(b"not a c3d file" * 10)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(out), "--method", "linear"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    lines = proc.stdout.splitlines()
    progress = [line for line in lines if line.startswith("[")]
    assert [line.split(":")[0] for line in progress] == ["[1/3] broken.c3d", "[2/3] squat.c3d", "[3/3] sub/walk.c3d"]
    assert "error:" in progress[0] and "broken.c3d" in progress[0]
    # Linear fills that would break squat's learned segment distances stay missing (core.fill), so
    # the count is a property, not a pin: most of the 147 gaps are filled.
    filled = int(progress[1].split("147 gaps, ")[1].split(" filled")[0])
    assert 130 <= filled < 147, proc.stdout
    assert lines[-1].startswith("3 files: 2 written, 1 failed"), proc.stdout
    assert proc.returncode == 1  # a file failed
    assert "Traceback" not in proc.stdout + proc.stderr
    assert (out / "sub" / "walk.c3d").is_file()
    points = ezc3d.c3d(str(out / "squat.c3d"))["data"]["points"]
    original = ezc3d.c3d(str(squat))["data"]["points"]
    valid = np.isfinite(points[:3]).all(axis=0)
    assert valid.sum() > np.isfinite(original[:3]).all(axis=0).sum()  # gaps were filled


def test_batch_with_the_shoot_prior_keeps_one_cache_for_the_folder(tmp_path, addon):
    """--shoot-prior: each file's prior is the other takes of its folder, one cache for the folder."""
    import ezc3d

    inputs, cache = tmp_path / "in", tmp_path / "cache"
    inputs.mkdir()
    core = addon.core
    walk = core.read_c3d(str(data_file("c3d41", "02_01.c3d")))
    positions = walk.positions.copy()
    positions[100:160, walk.index("LELB")] = np.nan
    core.write_c3d(walk.with_positions(positions), str(inputs / "walk_gap.c3d"))
    for name in ("HDM_dg_06-03_03_120.c3d", "cmu_dribble_shoot_basketball.c3d"):
        os.symlink(data_file("c3d41", name), inputs / name)
    out = tmp_path / "out"
    env = dict(os.environ, MOCAP_GAPFILL_PRIOR_DIR=str(cache))
    proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(out), "--method", "datadriven",
                           "--shoot-prior"], capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.splitlines()[-1].startswith("3 files: 3 written, 0 failed"), proc.stdout
    assert sorted(p.suffix for p in (cache / "folders").iterdir()) == [".json", ".npz"]  # one cache, the folder's
    assert sorted(os.listdir(inputs)) == ["HDM_dg_06-03_03_120.c3d", "cmu_dribble_shoot_basketball.c3d",
                                          "walk_gap.c3d"]
    points = ezc3d.c3d(str(out / "walk_gap.c3d"))["data"]["points"]
    labels = ezc3d.c3d(str(out / "walk_gap.c3d"))["parameters"]["POINT"]["LABELS"]["value"]
    elbow = next(i for i, label in enumerate(labels) if label.rpartition(":")[2] == "LELB")
    assert np.isfinite(points[:3, elbow, 100:160]).all()


def test_batch_refuses_writing_into_its_input(tmp_path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    os.symlink(data_file("c3d41", "02_01.c3d"), inputs / "walk.c3d")
    proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(inputs)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "must differ" in proc.stderr


def test_batch_output_inside_the_input_is_not_read_back(tmp_path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    os.symlink(data_file("c3d41", "02_01.c3d"), inputs / "walk.c3d")
    out = inputs / "filled"
    for _ in range(2):  # the second run must not take the first run's output for an input
        proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(out), "--method", "linear"],
                              capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert [line.split(":")[0] for line in proc.stdout.splitlines() if line.startswith("[")] == ["[1/1] walk.c3d"]
    assert not (out / "filled").exists()


@pytest.mark.parametrize("args, message", [
    (["--method", "bogus"], "error: --method bogus: unknown fill method (choose from auto, "),
    (["--library"], "error: --library: no prior library built"),
    (["--max-gap", "nan"], "--max-gap: nan: not a number of seconds"),
    (["--max-gap", "-1"], "--max-gap: -1: not a number of seconds"),
])
def test_batch_checks_its_arguments_once_before_any_file(tmp_path, args, message):
    inputs = tmp_path / "in"
    inputs.mkdir()
    for name in ("a.c3d", "b.c3d"):
        os.symlink(data_file("c3d41", "02_01.c3d"), inputs / name)
    env = dict(os.environ, MOCAP_GAPFILL_PRIOR_DIR=str(tmp_path / "no_prior"))
    proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(tmp_path / "out"), *args],
                          capture_output=True, text=True, timeout=120, env=env)
    errors = [line for line in (proc.stdout + proc.stderr).splitlines() if "error" in line.lower()]
    assert proc.returncode == 2 and len(errors) == 1 and message in errors[0], proc.stdout + proc.stderr
    assert "Imported" not in proc.stdout and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_a_background_fill_prints_its_progress(scene, addon, monkeypatch, capsys):
    """What the batch shows while a file runs: events done, time so far, an estimate of the rest."""
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(data_file("real_gaps", "squat.c3d")))
    monkeypatch.setattr(addon.operators.fill.MOCAP_GAPFILL_OT_fill_gaps, "console_interval", 0.0)
    capsys.readouterr()
    assert bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR') == {'FINISHED'}
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("  Fill Gaps: ")]
    assert lines, "no progress line"
    assert all(re.fullmatch(r"  Fill Gaps: \d+ of \d+ gap events, [\d.]+ s elapsed, about \d+ s left", line)
               for line in lines), lines[:3]


def test_console_progress_lines_are_spaced_and_estimate_the_rest(addon):
    times = iter([0.0, 1.0, 2.5, 3.0, 6.0])
    printed = []
    progress = addon.operators.long_job.ConsoleProgress(lambda done, total: True, "Fill Gaps", "gap events",
                                                         2.0, clock=lambda: next(times))
    import builtins
    original = builtins.print
    builtins.print = lambda text, **kwargs: printed.append(text)
    try:
        assert all(progress(done, 10) for done in (1, 2, 3, 6))
    finally:
        builtins.print = original
    assert printed == ["  Fill Gaps: 2 of 10 gap events, 2.5 s elapsed, about 10 s left",
                       "  Fill Gaps: 6 of 10 gap events, 6.0 s elapsed, about 4 s left"]


def test_batch_min_confidence_leaves_low_confidence_gaps_unfilled(tmp_path):
    """--min-confidence reaches the Fill operator: at 0.99 the fills below it stay missing, and
    the lines count low-confidence gaps; a value outside [0, 1] is one error line."""
    inputs = tmp_path / "in"
    inputs.mkdir()
    os.symlink(data_file("real_gaps", "squat.c3d"), inputs / "squat.c3d")
    runs = {}
    for minimum in ("0", "0.99"):
        proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(tmp_path / f"out{minimum}"),
                               "--method", "linear", "--min-confidence", minimum],
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        line = next(line for line in proc.stdout.splitlines() if line.startswith("[1/1]"))
        runs[minimum] = [int(n) for n in re.findall(r"(\d+) (?:filled|low confidence|not filled)", line)]
    (filled, _, unfilled), (strict_filled, strict_low, strict_unfilled) = runs["0"], runs["0.99"]
    assert strict_filled < filled and strict_unfilled > unfilled and strict_low == 0, runs
    proc = subprocess.run([sys.executable, str(SCRIPT), str(inputs), str(tmp_path / "bad"), "--min-confidence", "2"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "not a confidence between 0 and 1" in proc.stderr
    assert "Traceback" not in proc.stderr
