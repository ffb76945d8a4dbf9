"""Batch fill and prior build: serial (one process) vs a local Dask cluster (``core.batch``).

Copies real takes (default: the 30 gait_pig trials, one marker set with real gaps, cycled) into a
temporary folder as --files files, then times, as medians of --runs runs:
- the batch fill: the same task per file in this process one after another, vs ``run_batch`` on a
  LocalCluster of --workers processes (cluster start-up timed apart, once);
- the prior build of the same files: ``update_prior`` serial vs with ``cluster_reader``.
Prints the speed-ups and the per-task overhead of the cluster: (workers x wall - task time) / files,
and for comparison the cost of one ``python -m core fill`` process per file (what a farm task pays).
"""
from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = __name__.split(".")[0]  # core in a checkout, mocap_gapfill when installed


def add_arguments(parser) -> None:
    parser.add_argument("--source", default=str(ROOT.parent / "shared" / "data" / "gait_pig"),
                        help="folder of real takes of one marker set to copy (cycled)")
    parser.add_argument("--files", type=int, default=100, help="files in the batch")
    parser.add_argument("--workers", type=int, default=2, help="worker processes of the cluster")
    parser.add_argument("--method", default="rigid", help="fill method (default rigid: fast, real work)")
    parser.add_argument("--runs", type=int, default=3, help="runs per timing (median)")


def _copies(source: Path, folder: Path, count: int) -> list[Path]:
    from ..prior import c3d_files

    takes = c3d_files([source])
    if not takes:
        raise ValueError(f"{source}: no C3D files")
    folder.mkdir(parents=True)
    out = []
    for i in range(count):
        take = takes[i % len(takes)]
        target = folder / f"{i:03d}_{take.name}"
        shutil.copyfile(take, target)
        out.append(target)
    return out


def _timed(fn) -> tuple[float, object]:
    began = time.perf_counter()
    value = fn()
    return time.perf_counter() - began, value


def _fill_runs(tmp: Path, jobs_for, client, args) -> tuple[list[float], list[float], list[float]]:
    """Wall times of serial and distributed batches, and the per-task overhead of each distributed run:
    (workers x wall - time inside the tasks) / files."""
    from ..batch import run_batch, run_serial

    serial, distributed, overhead = [], [], []
    for r in range(args.runs):
        seconds, rows = _timed(lambda: run_serial(jobs_for(tmp / f"serial{r}"), method=args.method))
        assert all(row["status"] == "filled" for row in rows), [row for row in rows if row["status"] != "filled"][:1]
        serial.append(seconds)
        seconds, rows = _timed(lambda: run_batch(client, jobs_for(tmp / f"dask{r}"), method=args.method))
        assert all(row["status"] == "filled" for row in rows)
        distributed.append(seconds)
        overhead.append((args.workers * seconds - sum(row["seconds"] for row in rows)) / len(rows))
    return serial, distributed, overhead


def _prior_runs(tmp: Path, files: list[Path], client, runs: int) -> tuple[list[float], list[float]]:
    import numpy as np

    from ..batch import cluster_reader
    from ..prior import update_prior

    serial, distributed = [], []
    for r in range(runs):
        seconds, a = _timed(lambda: update_prior(files, tmp / f"serial{r}.npz"))
        serial.append(seconds)
        seconds, b = _timed(lambda: update_prior(files, tmp / f"dask{r}.npz", reader=cluster_reader(client)))
        distributed.append(seconds)
        assert np.array_equal(a.positions, b.positions) and a.sources == b.sources
    return serial, distributed


def _process_per_file(tmp: Path, source: Path, method: str, runs: int) -> tuple[list[float], float]:
    """Wall times of ``python -m core fill`` in a new process, and the in-process task time of that file."""
    from ..batch import Job, fill_task

    times = []
    for r in range(runs):
        out = tmp / f"process{r}.c3d"
        seconds, done = _timed(lambda: subprocess.run(
            [sys.executable, "-m", PACKAGE, "fill", str(source), "-o", str(out), "--method", method],
            cwd=ROOT, capture_output=True, text=True))
        if done.returncode != 0:
            raise ValueError(f"python -m {PACKAGE} fill failed: {done.stderr.strip()}")
        times.append(seconds)
    job = Job(str(source), str(tmp / "inproc.c3d"), str(tmp / "inproc.json"), source.name)
    return times, fill_task(job, method)["seconds"]


def _line(name: str, times: list[float]) -> str:
    return f"{name:<28} median {statistics.median(times):7.2f} s  [{', '.join(f'{t:.2f}' for t in times)}]"


def run(args) -> int:
    from ..batch import plan_jobs, start_client

    source = Path(args.source)
    if not source.is_dir():
        print(f"source folder not found: {source} (pass --source)", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        files = _copies(source, tmp / "in", args.files)
        size = sum(f.stat().st_size for f in files)
        print(f"{len(files)} files ({size / 1e6:.0f} MB), copies of {len(set(f.name[4:] for f in files))} takes "
              f"in {source}; method {args.method}; {args.runs} runs")
        started, (client, cluster, description) = _timed(lambda: start_client(args.workers))
        try:
            print(description)
            print(f"cluster start-up {started:.2f} s (once, not in the times below)")
            serial, distributed, overhead = _fill_runs(tmp, lambda out: plan_jobs(tmp / "in", out), client, args)
            p_serial, p_distributed = _prior_runs(tmp, files, client, args.runs)
            process, inproc = _process_per_file(tmp, files[0], args.method, args.runs)
        finally:
            client.close()
            cluster.close()
    load = f"load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else "load unknown"
    wall = statistics.median(distributed)
    print(f"machine: {os.cpu_count()} cores, {load} at the end (wall-clock times)")
    print(_line("batch fill serial", serial))
    print(_line(f"batch fill {args.workers} workers", distributed))
    print(f"  speed-up {statistics.median(serial) / wall:.2f}x; per-task overhead median "
          f"{statistics.median(overhead) * 1000:.0f} ms [{', '.join(f'{o * 1000:.0f}' for o in overhead)}] "
          f"(({args.workers} x wall - time in the tasks) / {len(files)} files)")
    print(_line("prior build serial", p_serial))
    print(_line(f"prior build {args.workers} workers", p_distributed))
    print(f"  speed-up {statistics.median(p_serial) / statistics.median(p_distributed):.2f}x")
    print(_line(f"python -m {PACKAGE} fill process", process))
    print(f"  of which the fill itself (in-process task, {files[0].name[4:]}): {inproc:.2f} s")
    return 0
