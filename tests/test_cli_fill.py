"""``python -m core fill``: round trip keeps parameters and analogs; report; refusals."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.__main__ import main

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"  # as tests/conftest.py; not imported (tests/blender has a conftest too)

ezc3d = pytest.importorskip("ezc3d")
SAMPLE = DATA / "formats" / "c3d_org" / "Sample01" / "Eb015pr.c3d"  # 26 markers with gaps, 16 analogs
CMU = DATA / "c3d41" / "02_01.c3d"


def _need(path):
    if not path.is_file():
        pytest.skip(f"real data not found: {path}")
    return path


def _parameters(c3d) -> dict:
    return {(group, name): np.asarray(param["value"])
            for group, params in c3d["parameters"].items() if not group.startswith("__")
            for name, param in params.items() if not name.startswith("__")}


@pytest.mark.parametrize("method", ["linear", "pca"])
def test_round_trip_keeps_parameters_analogs_and_observed_points(tmp_path, method):
    source = _need(SAMPLE)
    out, report = tmp_path / "out.c3d", tmp_path / "r.json"
    assert main(["fill", str(source), "-o", str(out), "--method", method, "--report", str(report)]) == 0
    a, b = ezc3d.c3d(str(source)), ezc3d.c3d(str(out))
    pa, pb = _parameters(a), _parameters(b)
    # the only addition: the add-on's record of what it filled
    assert {group for group, _ in pb.keys() - pa.keys()} <= {"MOCAP_GAPFILL"} and pa.keys() <= pb.keys()
    for key in pa.keys() - {("POINT", "DATA_START")}:  # the data block moves when the section grows
        assert np.array_equal(pa[key], pb[key]), key
    assert a["data"]["analogs"].shape[1] > 0
    assert np.array_equal(a["data"]["analogs"], b["data"]["analogs"])
    observed = a["data"]["meta_points"]["residuals"][0] >= 0
    assert np.array_equal(a["data"]["points"][:3][:, observed], b["data"]["points"][:3][:, observed])
    filled_now = (b["data"]["meta_points"]["residuals"][0] >= 0) & ~observed
    rows = json.loads(report.read_text())["gaps"]
    assert rows and set(rows[0]) == {"marker", "start", "stop", "method", "filled", "seconds", "reason",
                                     "low_confidence", "info"}
    # Edge gaps may be filled in part (next to the data, where supported): reported as not filled.
    assert 0 < sum(r["stop"] - r["start"] for r in rows if r["filled"]) <= filled_now.sum()
    assert all(r["reason"] for r in rows if not r["filled"])


def test_max_gap_leaves_long_gaps(tmp_path):
    source = _need(SAMPLE)
    report = tmp_path / "r.json"
    assert main(["fill", str(source), "-o", str(tmp_path / "o.c3d"), "--method", "rigid",
                 "--max-gap", "0.1", "--report", str(report)]) == 0
    rows = json.loads(report.read_text())["gaps"]
    long = [r for r in rows if (r["stop"] - r["start"]) > 0.1 * 50]
    assert long and all(not r["filled"] and "max gap" in r["reason"] for r in long)


def test_refuses_to_overwrite_input_or_existing_output(tmp_path, capsys):
    source = _need(CMU)
    copy = tmp_path / "in.c3d"
    copy.write_bytes(source.read_bytes())
    before = copy.read_bytes()
    assert main(["fill", str(copy), "-o", str(copy), "--method", "linear"]) != 0
    assert "input file" in capsys.readouterr().err
    assert copy.read_bytes() == before
    other = tmp_path / "exists.c3d"
    other.write_bytes(b"x")
    assert main(["fill", str(copy), "-o", str(other), "--method", "linear"]) != 0
    assert other.read_bytes() == b"x"
    assert main(["fill", str(copy), "-o", str(other), "--method", "linear", "--overwrite"]) == 0


def test_bad_input_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"not a c3d file at all")
    run = subprocess.run([sys.executable, "-m", "core", "fill", str(bad), "-o", str(tmp_path / "o.c3d"),
                          "--method", "linear"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode != 0
    assert run.stderr.strip().count("\n") == 0 and run.stderr.startswith("error:") and "bad.c3d" in run.stderr
    assert "Traceback" not in run.stderr


def test_default_method_is_auto():
    from core.cli import fill as cli

    assert cli.DEFAULT_METHOD == "auto"
    import argparse

    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(["fill", "a.c3d", "-o", "b.c3d"])
    options = cli.fill_options(args)
    assert args.method == "auto" and options["method"] == "auto" and options["settings"].max_gap is None


def test_report_never_replaces_the_input_or_the_output(tmp_path, capsys):
    source = _need(CMU)
    copy = tmp_path / "in.c3d"
    copy.write_bytes(source.read_bytes())
    before = copy.read_bytes()
    out = tmp_path / "out.c3d"
    assert main(["fill", str(copy), "-o", str(out), "--method", "linear", "--report", str(copy)]) != 0
    assert "report" in capsys.readouterr().err
    assert copy.read_bytes() == before and not out.exists()
    assert main(["fill", str(copy), "-o", str(out), "--method", "linear", "--report", str(out)]) != 0
    assert not out.exists()


def test_report_in_a_missing_folder_fails_before_writing_the_output(tmp_path, capsys):
    source = _need(CMU)
    out = tmp_path / "out.c3d"
    assert main(["fill", str(source), "-o", str(out), "--method", "linear",
                 "--report", str(tmp_path / "nowhere" / "r.json")]) != 0
    err = capsys.readouterr().err
    assert "r.json" in err and err.count("\n") == 1
    assert not out.exists()


def test_filled_samples_are_marked_in_the_output_with_method_and_confidence(tmp_path):
    """The output says which samples were calculated: residual 0 on exactly the filled samples
    (read with ezc3d) and the filled ranges, with their method, back through read_c3d."""
    from core import read_c3d

    source = _need(DATA / "real_gaps" / "Walking_Hybrid_1_1.c3d")
    out = tmp_path / "out.c3d"
    assert main(["fill", str(source), "-o", str(out), "--method", "spline"]) == 0
    before, after = read_c3d(source), read_c3d(out)
    filled = before.missing & ~after.missing
    assert filled.any()
    # the source's own calculated samples (residual 0 among measured ones) stay marked
    np.testing.assert_array_equal(after.generated, before.generated | filled)
    known = {(r.marker, r.start, r.stop) for r in before.filled}
    new = [r for r in after.filled if (r.marker, r.start, r.stop) not in known]
    assert new and {r.method for r in new} == {"spline"}
    assert all(0.0 <= r.confidence <= 1.0 for r in new)
    assert sum(r.stop - r.start for r in new) == filled.sum()
    residuals = np.asarray(ezc3d.c3d(str(out))["data"]["meta_points"]["residuals"][0]).T
    np.testing.assert_array_equal(residuals[:, :before.n_markers] == 0, before.generated | filled)


def test_time_limit_falls_back_to_the_cheap_fill_with_a_note(tmp_path, capsys):
    source = _need(DATA / "real_gaps" / "Walking_Hybrid_1_1.c3d")
    out, report = tmp_path / "out.c3d", tmp_path / "r.json"
    assert main(["fill", str(source), "-o", str(out), "--time-limit", "0", "--report", str(report)]) == 0
    err = capsys.readouterr().err
    assert "note: time limit of 0 s reached" in err and "Traceback" not in err
    rows = json.loads(report.read_text())["gaps"]
    assert {r["method"] for r in rows if r["filled"]} <= {"rigid", "linear"}


@pytest.mark.parametrize("value", ["nan", "-1", "inf"])
def test_time_limit_must_be_a_number_of_seconds(tmp_path, capsys, value):
    source = _need(CMU)
    assert main(["fill", str(source), "-o", str(tmp_path / "o.c3d"), "--time-limit", value]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--time-limit" in err[0]
    assert not (tmp_path / "o.c3d").exists()


def test_progress_lines_are_spaced_and_estimate_the_rest(capsys):
    import sys

    from core.progress import ConsoleProgress

    times = iter([0.0, 1.0, 2.5, 3.0, 6.0, 7.0])
    progress = ConsoleProgress(label="fill", steps="gap events", interval=2.0, clock=lambda: next(times),
                               stream=sys.stderr)
    assert all(progress(done, 10) for done in (1, 2, 3, 6, 10))
    assert capsys.readouterr().err.splitlines() == [
        "  fill: 2 of 10 gap events, 2.5 s elapsed, about 10 s left",
        "  fill: 6 of 10 gap events, 6.0 s elapsed, about 4 s left"]
