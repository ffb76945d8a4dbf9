"""``python -m core info FILE`` and ``python -m core gaps FILE [--json]``: output, exit codes, errors."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT, data_dir
from core import find_gaps, read_c3d


def cli(*args):
    return subprocess.run([sys.executable, "-m", "core", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def squat():
    return data_dir("real_gaps") / "squat.c3d"


def test_info(squat):
    done = cli("info", squat)
    assert done.returncode == 0, done.stderr
    take = read_c3d(squat)
    out = done.stdout
    assert f"markers   {take.n_markers}" in out and f"frames    {take.n_frames}" in out
    assert "rate      120 Hz" in out and "units     mm" in out and "missing   1.73 %" in out
    assert " ".join(take.labels) in out


def test_gaps_json_schema_and_values(squat):
    done = cli("gaps", squat, "--json")
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert set(doc) == {"gaps"}
    take = read_c3d(squat)
    expected = [{"marker": take.labels[g.marker], "start": g.start, "stop": g.stop} for g in find_gaps(take.missing)]
    assert doc["gaps"] == expected and len(expected) > 0
    for row in doc["gaps"]:
        assert set(row) == {"marker", "start", "stop"}
        assert isinstance(row["start"], int) and isinstance(row["stop"], int) and 0 <= row["start"] < row["stop"]
        assert take.missing[row["start"]:row["stop"], take.index(row["marker"])].all()


def test_gaps_table(squat):
    done = cli("gaps", squat)
    assert done.returncode == 0, done.stderr
    take = read_c3d(squat)
    n = len(find_gaps(take.missing))
    assert done.stdout.strip().splitlines()[-1] == f"{n} gaps in {take.n_markers} markers, {take.n_frames} frames at 120 Hz"


@pytest.mark.parametrize("kind", ["missing", "directory", "garbage", "truncated"])
def test_bad_file_is_one_line_error(tmp_path, kind):
    if kind == "missing":
        path = tmp_path / "nope.c3d"
    elif kind == "directory":
        path = tmp_path
    elif kind == "garbage":
        path = tmp_path / "garbage.c3d"
        path.write_bytes(b"\x02\x50" + bytes(range(256)) * 8)
    else:
        source = data_dir("c3d41") / "02_01.c3d"
        path = tmp_path / "cut.c3d"
        path.write_bytes(source.read_bytes()[:10_000])
    for command in (("info", path), ("gaps", path, "--json")):
        done = cli(*command)
        assert done.returncode != 0 and done.stdout == ""
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in done.stderr
