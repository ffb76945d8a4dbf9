"""``prior build DIR... -o CACHE`` / ``prior info CACHE``: the prior database of the datadriven method.

``build`` reads the C3D files under the given folders (and files) into a cache; if CACHE exists it
is updated: unchanged files are not re-read, new and changed ones are, and files of the cache
outside the given paths are kept while they exist (so ``build NEW_DIR -o CACHE`` adds a folder).
"""
from __future__ import annotations

import time


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("prior", help="build or inspect a prior database cache (datadriven method)")
    actions = parser.add_subparsers(dest="action", required=True)
    build = actions.add_parser("build", help="build or update a cache from folders of C3D files")
    build.add_argument("paths", nargs="+", metavar="DIR", help="folders (searched recursively) or C3D files")
    build.add_argument("-o", "--output", required=True, metavar="CACHE", help="cache file (.npz)")
    build.add_argument("--labels", default=None,
                       help="comma-separated marker labels (default: CMU41 when every file has it, "
                            "else the markers common to all files)")
    build.add_argument("--replace", action="store_true", help="drop cached files that are not under the paths")
    build.set_defaults(run=run_build)
    info = actions.add_parser("info", help="summarise a cache")
    info.add_argument("cache", metavar="CACHE")
    info.set_defaults(run=run_info)


def run_build(args) -> int:
    from ..prior import describe, update_prior

    if not str(args.output).lower().endswith(".npz"):
        raise ValueError(f"{args.output}: the cache file name must end in .npz")
    labels = [n.strip() for n in args.labels.split(",") if n.strip()] if args.labels else None
    began = time.perf_counter()
    prior = update_prior(args.paths, args.output, labels=labels, keep_others=not args.replace)
    print(describe(prior))
    print(f"written {args.output} in {time.perf_counter() - began:.2f} s")
    return 0


def run_info(args) -> int:
    from ..prior import describe, load_prior

    print(describe(load_prior(args.cache)))
    return 0
