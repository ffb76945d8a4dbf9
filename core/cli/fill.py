"""``fill IN.c3d -o OUT.c3d [--method NAME] [--max-gap SECONDS] [--report R.json]``: fill a file headless.

Reads with ``read_c3d``, calls ``core.fill`` once, writes with ``write_c3d`` (the input is the template,
so parameters, analogs and events are kept; observed samples are unchanged). ``--report`` writes the
per-gap results as JSON.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile

DEFAULT_METHOD = "auto"


def _method_names() -> list[str]:
    from .. import methods  # noqa: F401  (registers every method)
    from ..fill import METHODS

    return sorted(name for name in METHODS if not name.startswith("_"))


def add_parser(subparsers) -> None:
    names = _method_names()
    parser = subparsers.add_parser("fill", help="fill the gaps of a C3D file and write a new file",
                                   description="Fill every gap of IN with one method and write OUT (the input "
                                               "file is the template: everything else in it is kept).")
    parser.add_argument("file", help="input C3D file")
    parser.add_argument("-o", "--output", required=True, help="output C3D file")
    parser.add_argument("--method", choices=names, default=DEFAULT_METHOD if DEFAULT_METHOD in names else None,
                        help=f"fill method (default {DEFAULT_METHOD})")
    parser.add_argument("--max-gap", type=float, default=None, metavar="SECONDS",
                        help="leave gaps longer than this missing")
    parser.add_argument("--prior", action="append", default=[], metavar="DIR_OR_CACHE",
                        help="prior database for datadriven/auto: a folder of C3D files, a C3D file or a "
                             "cache from 'prior build' (repeatable)")
    parser.add_argument("--solver", choices=("banded", "gradient"), default=None,
                        help="datadriven energy solver: banded (exact, default) or gradient (the paper's)")
    parser.add_argument("--min-confidence", type=float, default=None, metavar="X",
                        help="leave gaps whose mean confidence is below X (0-1) unfilled")
    parser.add_argument("--report", metavar="R.json", help="write per-gap results as JSON")
    parser.add_argument("--overwrite", action="store_true", help="allow replacing OUT (and the input itself)")
    parser.set_defaults(run=run)


def fill_options(args) -> dict:
    """Keyword arguments for ``core.fill`` from the command line: the one place options are built."""
    options = {"method": args.method, "max_gap": args.max_gap,
               "min_confidence": getattr(args, "min_confidence", None)}
    if getattr(args, "prior", None):
        from ..prior import prior_from_paths

        options["prior"] = prior_from_paths(args.prior)
    if getattr(args, "solver", None):
        options["solver"] = args.solver
    return options


def report_rows(take, result) -> list[dict]:
    return [{
        "marker": r.marker, "start": r.start, "stop": r.stop, "method": r.method, "filled": r.filled,
        "seconds": r.seconds, "reason": r.reason, "low_confidence": r.low_confidence, "info": r.info,
    } for r in result.reports]


def run(args) -> int:
    from ..c3d_io import read_c3d, same_file, write_c3d
    from ..fill import fill

    if args.method is None:
        raise ValueError(f"no method given and the default {DEFAULT_METHOD!r} is not available; "
                         f"choose one of {', '.join(_method_names())}")
    if args.max_gap is not None and args.max_gap <= 0:
        raise ValueError(f"--max-gap must be positive, got {args.max_gap:g}")
    if same_file(args.file, args.output) and not args.overwrite:
        raise ValueError(f"{args.output}: is the input file; choose another output or pass --overwrite")
    if args.report:  # checked before any work: a report must never replace the input or the output
        for other, what in ((args.file, "input"), (args.output, "output")):
            if same_file(args.report, other):
                raise ValueError(f"{args.report}: the report would replace the {what} file; choose another name")
        folder = os.path.dirname(os.path.abspath(args.report))
        if not os.path.isdir(folder):
            raise ValueError(f"{args.report}: folder {folder} does not exist")
    take = read_c3d(args.file)
    result = fill(take, **fill_options(args))
    write_c3d(take.with_positions(result.positions), args.output, overwrite=args.overwrite, template=args.file)
    if args.report:
        payload = {"file": args.file, "output": args.output, "method": args.method, "max_gap": args.max_gap,
                   "rate": take.rate, "first_frame": take.first_frame,
                   "indexing": "start/stop: 0-based sample indices, stop exclusive (C3D frame = index + first_frame)",
                   "gaps": report_rows(take, result)}
        _write_atomic(args.report, json.dumps(payload, indent=1, default=_jsonable))
    unfilled, low = len(result.unfilled), len(result.low_confidence)
    print(f"{args.output}: filled {result.n_filled_gaps} of {len(result.reports)} gaps "
          f"({int(result.filled.sum())} samples) with {args.method}"
          + (f", {low} with low confidence" if low else "")
          + (f"; {unfilled} left missing (see --report)" if unfilled else ""), file=sys.stderr)
    return 0


def _write_atomic(path: str, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it over ``path``."""
    handle, temp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp",
                                    dir=os.path.dirname(os.path.abspath(path)))
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.unlink(temp)
        raise


def _jsonable(value):
    """numpy scalars/arrays in gap diagnostics."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)
