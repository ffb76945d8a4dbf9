"""Many takes on a Dask cluster: ``python -m core batch`` and the distributed ``prior build``.

One task per file. A task reads its take, fills it with ``core.fill`` (the same code as ``python -m
core fill``, so an output equals the serial fill of that file) and writes the output C3D and then its
report JSON, each atomically: a worker that dies part-way leaves no half file under the final name,
and the scheduler runs the task again on another worker (the summary counts that retry). A file's
own error (unreadable, another marker set, ...) ends its task with a one-line error in its report and
the summary; the other files go on.

Dask (``dask.distributed``) is a dependency of the command line only: it is imported inside the
functions that start or use a cluster, never at module import, and the Blender extension never
imports this module.
"""
from __future__ import annotations

import json
import logging
import os
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Callable, Sequence

from .fill import FillSettings
from .prior import SourcePart, default_labels, source_part

# Each worker process runs one task at a time on its core: its fill uses one thread.
BATCH_SETTINGS = FillSettings(workers=1)


@dataclass(frozen=True)
class Job:
    """One file of a batch: where it is read, written and reported (``relative`` names it)."""

    source: str
    output: str
    report: str
    relative: str


def plan_jobs(in_dir: str | os.PathLike, out_dir: str | os.PathLike,
              report_dir: str | os.PathLike | None = None) -> list[Job]:
    """The C3D files under ``in_dir`` (recursively), each with the same relative path under ``out_dir``;
    reports are ``<relative path>.json`` (``a/b.c3d.json``: never two files' reports on one name) under
    ``report_dir`` (default ``out_dir``). Files already under
    ``out_dir`` or ``report_dir`` (folders inside ``in_dir``) are not inputs."""
    in_dir, out_dir = Path(in_dir).resolve(), Path(out_dir).resolve()
    report_dir = Path(report_dir).resolve() if report_dir is not None else out_dir
    if not in_dir.is_dir():
        raise ValueError(f"{in_dir}: no such folder")
    if out_dir == in_dir:
        raise ValueError(f"{out_dir}: the output folder is the input folder; outputs would replace the inputs")
    for folder, what in ((out_dir, "output folder"), (report_dir, "report folder")):
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"{folder}: the {what} is not a folder")
    jobs = []
    # Each file by its path under ``in_dir``, not its resolved one: a symbolic link to a take
    # elsewhere is a job under the link's name (its target is what is read).
    for source in sorted(p for p in in_dir.rglob("*") if p.suffix.lower() == ".c3d" and p.is_file()):
        if out_dir in source.parents or report_dir in source.parents:
            continue
        relative = source.relative_to(in_dir)
        jobs.append(Job(str(source), str(out_dir / relative), str(report_dir / f"{relative}.json"),
                        relative.as_posix()))
    return jobs


def unreadable_entries(in_dir: str | os.PathLike) -> list[str]:
    """The ``*.c3d`` names under ``in_dir`` that are not regular files (a FIFO, a device, a dangling
    symbolic link): ``plan_jobs`` leaves them out, a summary names them."""
    found = []
    for path in sorted(Path(in_dir).rglob("*")):
        if path.suffix.lower() == ".c3d" and not path.is_file() and not path.is_dir():
            kind = "a dangling symbolic link" if path.is_symlink() and not path.exists() else "not a regular file"
            found.append(f"{path} ({kind})")
    return found


# ``tempfile.mkstemp`` names of the reports of earlier versions: ``.<name>.<8 characters>.tmp``
_OLD_TEMP = re.compile(r"\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp")


def clean_temps(jobs: Sequence[Job]) -> list[str]:
    """Remove the temporary files that killed runs left beside the jobs' outputs and reports
    (``core.files``' of processes no longer running, and earlier versions' report temporaries of
    these jobs); returns their paths. Run before the cluster starts: no task of this run writes yet."""
    from .files import clean_stale_temps

    names: dict[str, set[str]] = {}
    for job in jobs:
        for path in (job.output, job.report):
            names.setdefault(os.path.dirname(path), set()).add(os.path.basename(path))
    removed = []
    for folder, wanted in names.items():
        def earlier_report_temp(name: str, wanted=wanted) -> bool:
            match = _OLD_TEMP.fullmatch(name)
            return bool(match) and match.group("name") in wanted

        removed += [os.path.join(folder, name) for name in clean_stale_temps(folder, earlier_report_temp)]
    return removed


def is_complete(job: Job) -> bool:
    """True when the job's report says filled, its output has the recorded size and its input is unchanged."""
    try:
        with open(job.report, encoding="utf-8") as stream:
            report = json.load(stream)
        recorded = report["batch"]
        out, source = os.stat(job.output), os.stat(job.source)
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return (isinstance(recorded, dict) and recorded.get("status") == "filled"
            and recorded.get("output_size") == out.st_size
            and recorded.get("input_size") == source.st_size and recorded.get("input_mtime") == source.st_mtime)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def _one_line(error: BaseException) -> str:
    from .errors import C3DError, MarkerSetError

    text = (str(error).strip().splitlines() or [""])[0]
    if isinstance(error, (C3DError, MarkerSetError, OSError, ValueError)):
        return text or type(error).__name__
    return f"{type(error).__name__}: {text}"  # an unexpected error: name its kind


def fill_task(job: Job, method: str, prior=None, settings=None) -> dict:
    """Fill one file (on a worker): its summary row. Never raises for the file's own errors.

    settings: ``core.fill.FillSettings`` (None: ``BATCH_SETTINGS``). A cluster runs one task per
    worker process, so each fill should use one thread (``workers=1``)."""
    from .cli.fill import fill_file, write_report

    began = time.perf_counter()
    row = {"file": job.relative, "output": job.output, "worker": _worker_name()}
    try:
        source = os.stat(job.source)
        for path in (job.output, job.report):
            os.makedirs(os.path.dirname(path), exist_ok=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numerical warnings are not a user's concern
            payload = fill_file(job.source, job.output, method=method, prior=prior,
                                settings=BATCH_SETTINGS if settings is None else settings, overwrite=True)
        summary = payload["summary"]
        row.update(status="filled", gaps=summary["gaps"], filled_gaps=summary["filled_gaps"],
                   filled_samples=summary["filled_samples"], notes=payload["notes"])
        batch = {"status": "filled", "output_size": os.stat(job.output).st_size,
                 "input_size": source.st_size, "input_mtime": source.st_mtime}
    except Exception as error:  # one file's failure must not stop the batch
        row.update(status="failed", error=_one_line(error), gaps=0, filled_gaps=0, filled_samples=0, notes=[])
        payload = {"file": job.source, "output": job.output, "error": row["error"]}
        batch = {"status": "failed"}
    row["seconds"] = time.perf_counter() - began
    payload["batch"] = {**batch, "worker": row["worker"], "seconds": row["seconds"]}
    try:
        write_report(job.report, payload, overwrite=True)  # after the output: a report means it is complete
    except (OSError, ValueError) as error:
        row.update(status="failed", error=f"{job.report}: report not written ({_one_line(error)})")
    return row


# --------------------------------------------------------------------------------------------- cluster

def start_client(workers: int | None = None, scheduler: str | None = None):
    """A Dask client: to the scheduler at ``scheduler``, else to a new LocalCluster of ``workers``
    single-threaded worker processes. Returns (client, cluster or None, a line naming both)."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as error:
        raise ValueError(f"the cluster needs Dask ({error}); install it with "
                         "'pip install -r requirements.txt' (dask and distributed 2026.8.0)") from None

    if scheduler:
        client = Client(scheduler, timeout="10s")
        cluster, name = None, f"scheduler {scheduler}"
    else:
        n = workers or os.cpu_count() or 1
        # Saturation 1: a worker holds only the task it runs, so a dying worker loses one task (the
        # retry count is exact) and no task waits behind a long one while another worker is idle.
        # No statistical profiler thread in the workers: it samples every task's stack under the GIL.
        with dask.config.set({"distributed.scheduler.worker-saturation": 1.0,
                              "distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
        name = f"LocalCluster of {n} worker process{'es' if n != 1 else ''}, scheduler {cluster.scheduler_address}"
    client.wait_for_workers(1, timeout=60)
    addresses = sorted(client.scheduler_info()["workers"])
    return client, cluster, f"cluster: {name}; workers: {', '.join(addresses)}"


def _suspicious(keys, dask_scheduler=None):
    """Times each task was lost with a worker that died (run on the scheduler). Exact when the tasks
    queue on the scheduler (more tasks than twice the worker threads, worker saturation 1: each worker
    holds only the task it runs); otherwise a task waiting on the dead worker counts as well."""
    return {key: dask_scheduler.tasks[key].suspicious for key in keys if key in dask_scheduler.tasks}


def run_batch(client, jobs: Sequence[Job], *, method: str, prior=None, settings=None,
              task: Callable = fill_task, progress: Callable[[dict, int, int], None] | None = None) -> list[dict]:
    """Run ``task(job, method=, prior=, settings=)`` for every job on the cluster; the rows in job order.

    The prior is scattered to every worker once (a task gets a reference, not a copy). Each row gets
    ``retries``: how often its task was lost with a dying worker and run again.
    """
    from distributed import as_completed

    prior_ref = client.scatter(prior, broadcast=True) if prior is not None else None
    # One graph update for all tasks (``map``, not a ``submit`` each): the scheduler sees them as one
    # large group and queues them instead of handing the first ones out eagerly, two per worker.
    futures = client.map(task, list(jobs), method=method, prior=prior_ref, settings=settings, pure=False,
                         key=[f"fill-{i}-{job.relative}" for i, job in enumerate(jobs)])
    index = {f.key: i for i, f in enumerate(futures)}
    rows: list[dict | None] = [None] * len(jobs)
    for done, future in enumerate(as_completed(futures), 1):
        i = index[future.key]
        try:
            rows[i] = future.result()
        except Exception as error:  # the task itself failed (e.g. its worker died too often)
            rows[i] = {"file": jobs[i].relative, "output": jobs[i].output, "worker": "", "status": "failed",
                       "error": _one_line(error), "gaps": 0, "filled_gaps": 0, "filled_samples": 0,
                       "notes": [], "seconds": 0.0}
        if progress is not None:
            progress(rows[i], done, len(jobs))
    retries = client.run_on_scheduler(_suspicious, list(index)) if futures else {}
    for key, i in index.items():
        rows[i]["retries"] = int(retries.get(key, 0))
    del futures
    return rows


def run_serial(jobs: Sequence[Job], *, method: str, prior=None, settings=None,
               task: Callable = fill_task) -> list[dict]:
    """The same tasks one after another in this process (the benchmark's baseline)."""
    rows = [task(job, method=method, prior=prior, settings=settings) for job in jobs]
    for row in rows:
        row["retries"] = 0
    return rows


# --------------------------------------------------------------------------------------------- prior

def _read_take(path: str):
    from .c3d_io import read_c3d

    return read_c3d(path)


def _label_info(take) -> SimpleNamespace:
    return SimpleNamespace(labels=list(take.labels), unlabelled=take.unlabelled.copy())


def cluster_reader(client) -> Callable:
    """A ``reader`` for ``core.prior.update_prior`` that reads and normalises each file on the cluster.

    The takes stay in the workers' memory between the two steps (the prior's labels need every
    take's marker set); only the label lists and the finished parts travel to the client.
    """
    def read(files: Sequence[str], labels: Sequence[str] | None) -> tuple[tuple[str, ...], list[SourcePart]]:
        takes = client.map(_read_take, list(files), pure=False)
        if labels is None:
            labels = default_labels(client.gather(client.map(_label_info, takes)))
        labels = tuple(labels)
        parts = client.gather(client.map(source_part, takes, [labels] * len(takes), range(len(takes))))
        del takes
        return labels, parts

    return read
