"""``prior build DIR... -o CACHE`` / ``prior info CACHE``: the prior database of the datadriven method.

``build`` reads the C3D files under the given folders (and files) into a cache; if CACHE exists it
is updated: unchanged files are not re-read, new and changed ones are, and files of the cache
outside the given paths are kept while they exist (so ``build NEW_DIR -o CACHE`` adds a folder).
With ``--workers N`` or ``--scheduler ADDRESS`` the files are read and normalised on a Dask cluster
(``core.batch.cluster_reader``); the cache holds the same prior as the serial build.
"""
from __future__ import annotations

import sys
import time


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("prior", help="build or inspect a prior database cache (datadriven method)")
    actions = parser.add_subparsers(dest="action", required=True)
    build = actions.add_parser("build", help="build or update a cache from folders of C3D files")
    build.add_argument("paths", nargs="+", metavar="DIR", help="folders (searched recursively) or C3D files")
    build.add_argument("-o", "--output", required=True, metavar="CACHE", help="cache file (.npz; required)")
    build.add_argument("--labels", default=None,
                       help="comma-separated marker labels (default: CMU41 when every file has it, "
                            "else the markers common to all files)")
    build.add_argument("--replace", action="store_true", help="drop cached files that are not under the paths")
    where = build.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="read and normalise the files on a local Dask cluster of N worker processes "
                            "(default: in this process)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="read and normalise the files on the Dask cluster of the scheduler at ADDRESS "
                            "(default: none)")
    build.set_defaults(run=run_build)
    info = actions.add_parser("info", help="summarise a cache")
    info.add_argument("cache", metavar="CACHE", help="cache file from 'prior build'")
    info.set_defaults(run=run_info)


def run_build(args) -> int:
    from ..prior import describe, update_prior

    if not str(args.output).lower().endswith(".npz"):
        raise ValueError(f"{args.output}: the cache file name must end in .npz")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    labels = [n.strip() for n in args.labels.split(",") if n.strip()] if args.labels else None
    began = time.perf_counter()
    if args.workers is None and args.scheduler is None:
        prior = update_prior(args.paths, args.output, labels=labels, keep_others=not args.replace)
    else:
        prior = _build_on_cluster(args, labels)
    print(describe(prior))
    print(f"written {args.output} in {time.perf_counter() - began:.2f} s")
    return 0


def _build_on_cluster(args, labels):
    from ..batch import cluster_reader, start_client
    from ..prior import update_prior

    client, cluster, description = start_client(args.workers, args.scheduler)
    print(description, file=sys.stderr, flush=True)
    try:
        return update_prior(args.paths, args.output, labels=labels, keep_others=not args.replace,
                            reader=cluster_reader(client))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_info(args) -> int:
    from ..prior import describe, load_prior

    print(describe(load_prior(args.cache)))
    return 0
