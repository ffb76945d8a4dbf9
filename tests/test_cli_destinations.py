"""Every file the command line writes goes through ``core.files``: checked before any work, never
replaced without --overwrite, regular files only, temporary files of killed runs removed by the next
run; refusals and argument errors are one line."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from core import files
from core.__main__ import main
from core.batch import fill_task, plan_jobs

ROOT = Path(__file__).resolve().parents[1]
DEAD_PID = 2 ** 22 + 12345  # above the default pid_max: never a running process


def _one_line(err: str, *words) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for word in words:
        assert word in lines[0], err
    return lines[0]


@pytest.fixture
def take_file(c3d41_dir, tmp_path):
    copy = tmp_path / "in.c3d"
    copy.write_bytes((c3d41_dir / "02_01.c3d").read_bytes())
    return copy


@pytest.fixture
def no_evaluation(monkeypatch):
    """evaluate's work (loading the takes) must not start: it fails the test if it does."""
    from core import evaluation as evaluate

    def started(*args, **kwargs):
        raise AssertionError("the evaluation started before its output was checked")

    monkeypatch.setattr(evaluate, "load_takes", started)


# --- evaluate --json / --markdown ---------------------------------------------------------------

def test_evaluate_onto_a_folder_fails_before_any_work(tmp_path, no_evaluation, capsys):
    folder = tmp_path / "results"
    folder.mkdir()
    assert main(["evaluate", "--quick", "--json", str(folder)]) == 2
    _one_line(capsys.readouterr().err, "results", "folder")
    assert os.listdir(tmp_path) == ["results"] and os.listdir(folder) == []


def test_evaluate_never_replaces_a_file_without_overwrite(tmp_path, no_evaluation, capsys):
    kept = tmp_path / "eval.json"
    kept.write_text("keep me")
    assert main(["evaluate", "--quick", "--json", str(kept)]) == 2
    _one_line(capsys.readouterr().err, "eval.json", "--overwrite")
    markdown = tmp_path / "eval.md"
    markdown.write_text("keep me too")
    assert main(["evaluate", "--quick", "--json", str(tmp_path / "new.json"), "--markdown", str(markdown)]) == 2
    _one_line(capsys.readouterr().err, "eval.md", "--overwrite")
    assert kept.read_text() == "keep me" and markdown.read_text() == "keep me too"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_evaluate_never_replaces_a_fifo_even_with_overwrite(tmp_path, no_evaluation, capsys):
    fifo = tmp_path / "eval.json"
    os.mkfifo(fifo)
    assert main(["evaluate", "--quick", "--json", str(fifo), "--overwrite"]) == 2
    _one_line(capsys.readouterr().err, "not a regular file")
    assert not fifo.is_file() and fifo.exists()


# --- fill -o / --report ---------------------------------------------------------------------------

def test_fill_refuses_an_empty_report_name(take_file, tmp_path, capsys):
    out = tmp_path / "out.c3d"
    assert main(["fill", str(take_file), "-o", str(out), "--method", "linear", "--report", ""]) == 2
    _one_line(capsys.readouterr().err, "--report")
    assert not out.exists()


def test_fill_onto_a_dangling_symlink_is_refused_before_the_fill(take_file, tmp_path, capsys, monkeypatch):
    import core.cli.fill as cli_fill

    link = tmp_path / "out.c3d"
    link.symlink_to(tmp_path / "nowhere.c3d")
    monkeypatch.setattr(cli_fill, "fill_file", lambda *a, **k: pytest.fail("the fill ran"))
    assert main(["fill", str(take_file), "-o", str(link), "--method", "linear"]) == 2
    line = _one_line(capsys.readouterr().err, "out.c3d", "symbolic link", "--overwrite")
    assert "overwrite=True" not in line and link.is_symlink()


def test_a_report_write_removes_the_temporaries_of_killed_runs(take_file, tmp_path):
    reports = tmp_path / "reports"  # not the output's folder: the report's own write must clean it
    reports.mkdir()
    stale = reports / f".r.json.mocap-gapfill-{DEAD_PID}.tmp"
    stale.write_text("{")
    assert main(["fill", str(take_file), "-o", str(tmp_path / "out.c3d"), "--method", "linear",
                 "--report", str(reports / "r.json")]) == 0
    assert os.listdir(reports) == ["r.json"] and json.loads((reports / "r.json").read_text())["gaps"] is not None


# --- prior build ------------------------------------------------------------------------------------

def test_prior_build_of_an_empty_folder_writes_no_cache(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    cache = tmp_path / "pe.npz"
    assert main(["prior", "build", str(empty), "-o", str(cache)]) == 2
    _one_line(capsys.readouterr().err, "pe.npz", "no C3D files")
    assert not cache.exists()


def test_prior_cache_onto_a_folder_is_refused_before_reading(tmp_path, c3d41_dir, capsys, monkeypatch):
    import core.prior as prior

    folder = tmp_path / "cache.npz"
    folder.mkdir()
    monkeypatch.setattr(prior, "read_parts", lambda *a: pytest.fail("files were read"))
    assert main(["prior", "build", str(c3d41_dir / "02_01.c3d"), "-o", str(folder)]) == 2
    _one_line(capsys.readouterr().err, "cache.npz", "folder")


# --- batch ------------------------------------------------------------------------------------------

@pytest.fixture
def no_cluster(monkeypatch):
    import core.batch as batch

    monkeypatch.setattr(batch, "start_client", lambda *a, **k: pytest.fail("a cluster was started"))


@pytest.fixture
def done_batch(tmp_path, c3d41_dir):
    """IN_DIR with one take, OUT_DIR with its complete output and report."""
    in_dir, out_dir = tmp_path / "in", tmp_path / "out"
    in_dir.mkdir()
    (in_dir / "a.c3d").write_bytes((c3d41_dir / "02_01.c3d").read_bytes())
    for job in plan_jobs(in_dir, out_dir):
        assert fill_task(job, "linear")["status"] == "filled"
    return in_dir, out_dir


def test_batch_resume_removes_the_temporaries_a_kill_left(done_batch, no_cluster, capsys):
    in_dir, out_dir = done_batch
    old_style = out_dir / ".a.c3d.json.k3j_9xq2.tmp"  # tempfile.mkstemp's name of a killed report write
    ours = out_dir / f".a.c3d.mocap-gapfill-{DEAD_PID}.tmp"
    alive = out_dir / f".a.c3d.json.mocap-gapfill-{os.getpid()}.tmp"  # a running process: kept
    unrelated = out_dir / ".notes.abcdefgh.tmp"
    for path in (old_style, ours, alive, unrelated):
        path.write_text("x")
    assert main(["batch", str(in_dir), str(out_dir), "--resume", "--method", "linear"]) == 0
    assert not old_style.exists() and not ours.exists() and alive.exists() and unrelated.exists()
    assert "removed 2 temporary file(s)" in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_batch_names_the_entries_it_cannot_read(done_batch, no_cluster, capsys):
    in_dir, out_dir = done_batch
    os.mkfifo(in_dir / "b.c3d")
    (in_dir / "c.c3d").symlink_to(in_dir / "gone.c3d")
    assert main(["batch", str(in_dir), str(out_dir), "--resume", "--method", "linear"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "cannot be read" in line]
    assert len(lines) == 1 and "b.c3d (not a regular file)" in lines[0]
    assert "c.c3d (a dangling symbolic link)" in lines[0] and "skipped 2 entries" in lines[0]


def test_batch_onto_an_existing_file_as_out_dir_is_refused_up_front(done_batch, tmp_path, no_cluster, capsys):
    in_dir, _ = done_batch
    not_a_folder = tmp_path / "out.txt"
    not_a_folder.write_text("keep")
    assert main(["batch", str(in_dir), str(not_a_folder), "--method", "linear"]) == 2
    _one_line(capsys.readouterr().err, "out.txt", "not a folder")
    assert not_a_folder.read_text() == "keep"


# --- argument errors --------------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [["fill"], ["fill", "a.c3d", "-o", "b.c3d", "--method", "nosuch"],
                                  ["batch", "in"], ["prior"], ["evaluate", "--placements", "x"], []])
def test_argument_errors_are_one_line(argv):
    done = subprocess.run([sys.executable, "-m", "core", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    _one_line(done.stderr, "--help")


def test_help_is_still_the_full_usage():
    done = subprocess.run([sys.executable, "-m", "core", "fill", "--help"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("usage:") and "--overwrite" in done.stdout


def test_check_destination_refuses_what_must_not_be_written(tmp_path):
    assert files.check_destination(tmp_path / "new.json") == str(tmp_path / "new.json")
    for path, words in ((tmp_path, "folder"), (tmp_path / "no" / "x.json", "does not exist"),
                        ("", "no file name")):
        with pytest.raises(files.WriteError, match=words):
            files.check_destination(path)
    if os.path.exists("/dev/null"):
        with pytest.raises(files.WriteError, match="not a regular file"):
            files.check_destination("/dev/null", overwrite=True)
