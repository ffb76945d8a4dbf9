"""``batch IN_DIR OUT_DIR``: fill every C3D file under IN_DIR on a Dask cluster (``core.batch``).

Each file ``IN_DIR/a/b.c3d`` is written to ``OUT_DIR/a/b.c3d`` with its report ``a/b.c3d.json`` (under
``--report-dir``, default OUT_DIR). The log names the cluster and its workers; a progress line per
file (files done, gaps filled, ETA); a summary table at the end. Exit 1 when any file failed.
"""
from __future__ import annotations

import os
import sys
import time

from .fill import DEFAULT_METHOD, add_fill_arguments, check_settings


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "batch", help="fill every C3D file of a folder on a Dask cluster (one task per file)",
        description="Fill every C3D file under IN_DIR (recursively) and write it to the same relative path "
                    "under OUT_DIR, one task per file on a dask.distributed cluster: a LocalCluster of "
                    "--workers processes, or the scheduler at --scheduler.")
    parser.add_argument("in_dir", metavar="IN_DIR", help="folder of C3D files (searched recursively)")
    parser.add_argument("out_dir", metavar="OUT_DIR", help="output folder (same relative paths)")
    add_fill_arguments(parser)
    library = parser.add_mutually_exclusive_group()
    library.add_argument("--prior", action="append", default=[], metavar="CACHE",
                         help="prior database (a cache from 'prior build', a folder or C3D file), sent to "
                              "every worker once; skipped for takes of another marker set (default: none, each "
                              "take's own frames)")
    library.add_argument("--shoot-prior", action="store_true",
                         help="each take's prior is every other take under IN_DIR with the same marker set "
                              "(the shoot as the library; built once, sent to every worker once)")
    parser.add_argument("--shoot-cache", metavar="DIR",
                        help="with --shoot-prior: keep the shoot's priors as caches in DIR, so that a later "
                             "run normalises only new or changed takes (default: none)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes of the local cluster (default: one per CPU)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="use the Dask scheduler at ADDRESS, e.g. tcp://host:8786 "
                       "(default: a local cluster)")
    parser.add_argument("--resume", action="store_true",
                        help="skip files whose output and report are complete; redo the others")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs and reports")
    parser.add_argument("--report-dir", metavar="DIR", help="folder of the per-file reports (default OUT_DIR)")
    parser.set_defaults(run=run)


def _check_args(args) -> None:
    if args.method is None:
        raise ValueError(f"no method given and the default {DEFAULT_METHOD!r} is not available")
    check_settings({"max_gap": args.max_gap, "min_confidence": args.min_confidence})
    if args.shoot_cache and not args.shoot_prior:
        raise ValueError("--shoot-cache needs --shoot-prior")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")


def batch_settings(args):
    """The fill settings of every task: --max-gap, --min-confidence, one fill thread per task."""
    from dataclasses import replace

    from ..batch import BATCH_SETTINGS

    return replace(BATCH_SETTINGS, max_gap=args.max_gap, min_confidence=args.min_confidence)


def _pending(jobs, resume: bool, overwrite: bool):
    """The jobs to run and the number skipped as complete; refuses existing destinations up front."""
    from ..batch import is_complete

    todo, skipped, existing = [], 0, []
    for job in jobs:
        if resume and is_complete(job):
            skipped += 1
            continue
        for path, what in ((job.output, "output"), (job.report, "report")):
            _check_kind(path, what)
            if os.path.exists(path) and not (resume or overwrite):
                existing.append(path)
        todo.append(job)
    if existing:
        raise ValueError(f"{existing[0]}: exists ({len(existing)} outputs or reports exist); "
                         "pass --resume to skip the complete ones or --overwrite to replace them")
    return todo, skipped


def _check_kind(path: str, what: str) -> None:
    """A destination that exists must be a regular file (never a folder, FIFO or device)."""
    if os.path.lexists(path) and not os.path.isfile(path):
        raise ValueError(f"{path}: the {what} is not a regular file; not replaced")


class Progress:
    """One line per finished file on stderr: done/total, gaps filled so far, ETA from the mean rate."""

    def __init__(self, stream=sys.stderr):
        self.stream, self.began, self.gaps = stream, time.perf_counter(), 0

    def __call__(self, row: dict, done: int, total: int) -> None:
        self.gaps += row["filled_gaps"]
        elapsed = time.perf_counter() - self.began
        eta = elapsed / done * (total - done)
        what = (f"filled {row['filled_gaps']} of {row['gaps']} gaps" if row["status"] == "filled"
                else f"FAILED: {row['error']}")
        print(f"[{done}/{total}] {row['file']}: {what} ({row['seconds']:.1f} s) | gaps filled {self.gaps} | "
              f"ETA {_clock(eta)}", file=self.stream, flush=True)
        for note in row.get("notes", []):
            print(f"note: {note}", file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def summary_table(rows: list[dict], skipped: int, wall: float) -> str:
    width = max([len(r["file"]) for r in rows] + [4])
    lines = [f"{'file':<{width}}  {'status':<7}{'gaps':>6}{'filled':>8}{'samples':>9}{'seconds':>9}{'retries':>8}  worker"]
    for r in rows:
        lines.append(f"{r['file']:<{width}}  {r['status']:<7}{r['gaps']:>6}{r['filled_gaps']:>8}"
                     f"{r['filled_samples']:>9}{r['seconds']:>9.2f}{r['retries']:>8}  {r['worker']}")
        if r["status"] != "filled":
            lines.append(f"{'':<{width}}  error: {r['error']}")
    failed = sum(r["status"] != "filled" for r in rows)
    lines.append(f"total: {len(rows) + skipped} files: {len(rows) - failed} filled, {failed} failed, "
                 f"{skipped} skipped as complete; {sum(r['retries'] > 0 for r in rows)} retried after a worker "
                 f"died; {sum(r['filled_gaps'] for r in rows)} of {sum(r['gaps'] for r in rows)} gaps filled; "
                 f"{wall:.1f} s")
    return "\n".join(lines)


def run(args) -> int:
    from ..batch import clean_temps, plan_jobs, run_batch, start_client, unreadable_entries

    _check_args(args)
    settings = batch_settings(args)  # checked before any file is read
    jobs = plan_jobs(args.in_dir, args.out_dir, args.report_dir)
    todo, skipped = _pending(jobs, args.resume, args.overwrite)
    log = lambda message: print(message, file=sys.stderr, flush=True)  # noqa: E731
    unreadable = unreadable_entries(args.in_dir)
    if unreadable:
        log(f"{args.in_dir}: skipped {len(unreadable)} entr{'y' if len(unreadable) == 1 else 'ies'} that "
            f"cannot be read: {', '.join(unreadable)}")
    removed = clean_temps(jobs)
    if removed:
        log(f"removed {len(removed)} temporary file(s) left by an interrupted run")
    prior, task = None, None
    if args.prior:
        from ..prior import prior_from_paths

        prior = prior_from_paths(args.prior)
    elif args.shoot_prior:
        from ..shoot import build_shoot, fill_with_shoot, read_shoot

        prior, task = build_shoot(read_shoot([job.source for job in jobs]), args.shoot_cache), fill_with_shoot
    log(f"{args.in_dir}: {len(jobs)} C3D files, {len(todo)} to fill"
        + (f", {skipped} complete (skipped)" if skipped else "") + f"; method {args.method}")
    began = time.perf_counter()
    rows = []
    if todo:
        client, cluster, description = start_client(args.workers, args.scheduler)
        log(description)
        try:
            rows = run_batch(client, todo, method=args.method, prior=prior, settings=settings,
                             progress=Progress(), **({"task": task} if task is not None else {}))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    print(summary_table(rows, skipped, time.perf_counter() - began))
    return 1 if any(r["status"] != "filled" for r in rows) else 0
