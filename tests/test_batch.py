"""``python -m core batch`` and the distributed ``prior build`` on a real 2-process LocalCluster.

Orchestration tests: ``--method spline`` (fast) on copies of three small real takes with gaps.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.__main__ import main
from core.c3d_io import read_c3d

ROOT = Path(__file__).resolve().parents[1]
TAKES = ("Walking_Hybrid_1_1.c3d", "Walking_Hybrid_1_2.c3d", "Walking_Hybrid_1_3.c3d")  # 25 markers, 14-23 % missing


@pytest.fixture
def in_dir(tmp_path, real_gaps_dir):
    folder = tmp_path / "in"
    (folder / "sub").mkdir(parents=True)
    for name, target in zip(TAKES, ("a.c3d", "b.c3d", "sub/c.c3d")):
        (folder / target).write_bytes((real_gaps_dir / name).read_bytes())
    return folder


def _cli(*argv, timeout=120):
    return subprocess.run([sys.executable, "-m", "core", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def test_core_batch_does_not_import_dask():
    run = subprocess.run([sys.executable, "-c", "import sys, core.batch, core.cli.batch, core.prior; "
                          "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.stdout.strip() == "False", run.stderr


def test_batch_equals_serial_fill_reports_a_corrupt_file_and_resumes(in_dir, tmp_path, c3d41_dir):
    pytest.importorskip("distributed")
    bad = in_dir / "sub" / "broken.c3d"
    bad.write_bytes((c3d41_dir / "02_01.c3d").read_bytes()[:700])  # a truncated real file
    out = tmp_path / "out"
    run = _cli("batch", str(in_dir), str(out), "--workers", "2", "--method", "spline")
    assert run.returncode == 1, run.stderr
    assert "Traceback" not in run.stderr and "Warning" not in run.stderr
    assert "cluster: LocalCluster of 2 worker processes" in run.stderr and run.stderr.count("tcp://") >= 3
    assert "ETA" in run.stderr and "gaps filled" in run.stderr
    assert "1 failed" in run.stdout and "3 filled" in run.stdout
    error_lines = [line for line in run.stdout.splitlines() if line.strip().startswith("error:")]
    assert len(error_lines) == 1 and "broken.c3d" in error_lines[0]
    assert "broken.c3d" in json.loads((out / "sub" / "broken.c3d.json").read_text())["error"]
    assert not (out / "sub" / "broken.c3d").exists()

    for relative in ("a.c3d", "b.c3d", "sub/c.c3d"):
        serial = tmp_path / f"serial-{relative.replace('/', '-')}"
        assert main(["fill", str(in_dir / relative), "-o", str(serial), "--method", "spline"]) == 0
        assert (out / relative).read_bytes() == serial.read_bytes(), relative  # the whole file, so positions too
        a, b = read_c3d(out / relative), read_c3d(serial)
        assert np.array_equal(a.positions, b.positions, equal_nan=True)
        report = json.loads((out / f"{relative}.json").read_text())
        assert report["batch"]["status"] == "filled" and report["gaps"]

    again = _cli("batch", str(in_dir), str(out), "--workers", "2", "--method", "spline")
    assert again.returncode == 2 and len(again.stderr.strip().splitlines()) == 1 and "--resume" in again.stderr

    (out / "b.c3d").write_bytes(b"half")  # an output that is no longer what its report says: redone
    resumed = _cli("batch", str(in_dir), str(out), "--workers", "2", "--method", "spline", "--resume")
    assert resumed.returncode == 1, resumed.stderr
    assert "2 skipped as complete" in resumed.stdout and "1 failed" in resumed.stdout
    assert (out / "b.c3d").read_bytes() == (tmp_path / "serial-b.c3d").read_bytes()


def test_a_killed_worker_is_retried_and_every_output_appears_once(in_dir, tmp_path):
    pytest.importorskip("distributed")
    for name in ("d.c3d", "sub/e.c3d", "sub/f.c3d"):  # more files than 2 x threads: they queue on the scheduler
        (in_dir / name).write_bytes((in_dir / "a.c3d").read_bytes())
    from core.batch import plan_jobs, run_batch, start_client
    from core.cli.batch import summary_table
    from tests.batch_helpers import kill_worker_once

    out = tmp_path / "out"
    jobs = plan_jobs(in_dir, out)
    client, cluster, description = start_client(workers=2)
    try:
        rows = run_batch(client, jobs, method="spline", task=kill_worker_once)
        # The same cluster through the command line's --scheduler (a farm's scheduler address).
        remote = _cli("batch", str(in_dir), str(tmp_path / "remote"), "--scheduler", cluster.scheduler_address,
                      "--method", "spline")
    finally:
        client.close()
        cluster.close()
    assert remote.returncode == 0, remote.stderr
    assert f"cluster: scheduler {cluster.scheduler_address}; workers: tcp://" in remote.stderr
    assert (tmp_path / "remote" / "a.c3d").read_bytes() == (out / "a.c3d").read_bytes()
    assert (tmp_path / "killed-once").exists()  # the worker really was killed
    assert [r["status"] for r in rows] == ["filled"] * 6
    assert [r["retries"] for r in rows] == [1, 0, 0, 0, 0, 0]
    assert "1 retried after a worker died" in summary_table(rows, 0, 1.0)
    outputs = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.c3d"))
    assert outputs == ["a.c3d", "b.c3d", "d.c3d", "sub/c.c3d", "sub/e.c3d", "sub/f.c3d"]
    for relative in outputs:
        take = read_c3d(out / relative)
        assert take.n_frames == read_c3d(in_dir / relative).n_frames


def test_distributed_prior_build_equals_the_serial_build(tmp_path, c3d41_dir):
    pytest.importorskip("distributed")
    folder = tmp_path / "lib"
    folder.mkdir()
    for name in ("02_01.c3d", "HDM_dg_06-03_03_120.c3d", "85_02.c3d"):
        (folder / name).write_bytes((c3d41_dir / name).read_bytes())
    serial, distributed = tmp_path / "serial.npz", tmp_path / "distributed.npz"
    assert main(["prior", "build", str(folder), "-o", str(serial)]) == 0
    run = _cli("prior", "build", str(folder), "-o", str(distributed), "--workers", "2")
    assert run.returncode == 0, run.stderr
    assert "cluster: LocalCluster of 2 worker processes" in run.stderr
    with np.load(serial) as a, np.load(distributed) as b:
        assert sorted(a.files) == sorted(b.files)
        for name in ("positions", "clips", "rates"):
            assert a[name].dtype == b[name].dtype and np.array_equal(a[name], b[name]), name
        ma, mb = json.loads(str(a["manifest"])), json.loads(str(b["manifest"]))
    ma.pop("saved"), mb.pop("saved")
    assert ma == mb


def test_is_complete_needs_a_filled_report_matching_output_and_input(tmp_path):
    from core.batch import Job, is_complete

    source, output, report = tmp_path / "in.c3d", tmp_path / "out.c3d", tmp_path / "out.json"
    source.write_bytes(b"input")
    output.write_bytes(b"output")
    job = Job(str(source), str(output), str(report), "in.c3d")
    assert not is_complete(job)
    st = source.stat()
    batch = {"status": "filled", "output_size": 6, "input_size": st.st_size, "input_mtime": st.st_mtime}
    report.write_text(json.dumps({"batch": batch}))
    assert is_complete(job)
    report.write_text(json.dumps({"batch": {**batch, "status": "failed"}}))
    assert not is_complete(job)
    report.write_text(json.dumps({"batch": batch}))
    os.utime(source, (1e9, 1e9))  # the input changed since
    assert not is_complete(job)
    report.write_text("[1, 2")
    assert not is_complete(job)


def test_without_dask_the_batch_refuses_with_one_line(in_dir, tmp_path):
    code = ("import sys; sys.modules['dask'] = sys.modules['distributed'] = None\n"
            "from core.__main__ import main\n"
            f"sys.exit(main(['batch', {str(in_dir)!r}, {str(tmp_path / 'out')!r}, '--method', 'linear']))")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().splitlines()[-1].startswith("error: the cluster needs Dask")
    assert "Traceback" not in run.stderr


def test_batch_settings_reach_every_fill_with_one_thread_each(in_dir, tmp_path, monkeypatch):
    """--max-gap and --min-confidence reach the fill of every file, which uses one thread (a
    cluster already runs a task per core); a bad --min-confidence is one line before any work."""
    import argparse

    from core import batch
    from core.cli import batch as cli_batch
    from core.cli import fill as cli_fill

    parser = argparse.ArgumentParser()
    cli_batch.add_parser(parser.add_subparsers())
    args = parser.parse_args(["batch", str(in_dir), str(tmp_path / "out"), "--max-gap", "0.5",
                              "--min-confidence", "0.4"])
    settings = cli_batch.batch_settings(args)
    assert (settings.max_gap, settings.min_confidence, settings.workers) == (0.5, 0.4, 1)
    seen = []
    real = cli_fill.fill_file
    monkeypatch.setattr(cli_fill, "fill_file", lambda *a, **k: seen.append(k["settings"]) or real(*a, **k))
    jobs = batch.plan_jobs(str(in_dir), str(tmp_path / "serial"))
    rows = batch.run_serial(jobs, method="linear", settings=settings)
    assert [r["status"] for r in rows] == ["filled"] * 3 and seen == [settings] * 3
    rows = batch.run_serial(batch.plan_jobs(str(in_dir), str(tmp_path / "default")), method="linear")
    assert seen[-1] == batch.BATCH_SETTINGS and seen[-1].workers == 1
    run = _cli("batch", str(in_dir), str(tmp_path / "bad"), "--min-confidence", "2")
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert "--min-confidence" in run.stderr and not (tmp_path / "bad").exists()


def test_a_symbolic_link_to_a_take_elsewhere_is_a_job_under_its_own_name(tmp_path, in_dir):
    """A studio links takes into a batch folder: the link's name is the job, its target is read."""
    from core import batch

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (in_dir / "a.c3d").rename(elsewhere / "take.c3d")
    (in_dir / "linked.c3d").symlink_to(elsewhere / "take.c3d")
    jobs = batch.plan_jobs(in_dir, tmp_path / "out")
    assert [job.relative for job in jobs] == ["b.c3d", "linked.c3d", "sub/c.c3d"]
    linked = jobs[1]
    assert Path(linked.output) == (tmp_path / "out" / "linked.c3d").resolve()
    assert Path(linked.source).resolve() == (elsewhere / "take.c3d").resolve()
    rows = batch.run_serial([linked], method="linear")
    assert rows[0]["status"] == "filled" and Path(linked.output).is_file()
