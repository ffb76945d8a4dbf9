"""``fill IN.c3d -o OUT.c3d [--method NAME] [--max-gap SECONDS] [--report R.json]``: fill a file headless.

Reads with ``read_c3d``, calls ``core.fill`` once, writes with ``write_c3d`` (the input is the template,
so parameters, analogs and events are kept; observed samples are unchanged). ``--report`` writes the
per-gap results as JSON. Every destination is checked before any work (``check_paths``); a prior of
another marker set is skipped with a note (``usable_prior``). ``fill_file`` is the per-file step that
``core.batch`` runs on a cluster, so a batch output equals this command's output.
"""
from __future__ import annotations

import json
import sys

import numpy as np

DEFAULT_METHOD = "auto"


def _method_names() -> list[str]:
    from .. import methods  # noqa: F401  (registers every method)
    from ..fill import METHODS

    return sorted(name for name in METHODS if not name.startswith("_"))


# The fill settings the command line sets, by flag (their constraints: ``FillSettings``).
SETTING_FLAGS = {"max_gap": "--max-gap", "min_confidence": "--min-confidence", "workers": "--workers",
                 "time_limit": "--time-limit"}


def add_fill_arguments(parser) -> None:
    """--method, --max-gap and --min-confidence, the same for ``fill`` and ``batch``."""
    names = _method_names()
    parser.add_argument("--method", choices=names, default=DEFAULT_METHOD if DEFAULT_METHOD in names else None,
                        metavar="METHOD", help=f"fill method: {', '.join(names)} (default {DEFAULT_METHOD})")
    parser.add_argument("--max-gap", type=float, default=None, metavar="SECONDS",
                        help="leave gaps longer than this missing (default: no limit)")
    parser.add_argument("--min-confidence", type=float, default=None, metavar="X",
                        help="leave gaps whose mean confidence is below X (0-1) unfilled (default: off)")


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("fill", help="fill the gaps of a C3D file and write a new file",
                                   description="Fill every gap of IN with one method and write OUT (the input "
                                               "file is the template: everything else in it is kept).")
    parser.add_argument("file", help="input C3D file")
    parser.add_argument("-o", "--output", required=True, help="output C3D file (required)")
    add_fill_arguments(parser)
    parser.add_argument("--prior", action="append", default=[], metavar="DIR_OR_CACHE",
                        help="prior database for datadriven/auto: a folder of C3D files, a C3D file or a "
                             "cache from 'prior build' (repeatable; default: none, the take's own frames)")
    parser.add_argument("--solver", default=None, metavar="{" + ",".join(_solvers()) + "}",
                        help="datadriven energy solver: banded (exact, default) or gradient (the paper's)")
    parser.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                        help="an option of the fill method (repeatable), e.g. --option window=5 for spline; "
                             "'none', 'true', 'false' and comma-separated names are understood (default: "
                             "the method's own)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="gap events filled at once (default: all cores but one); same result for any N")
    parser.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                        help="after this many seconds the remaining gap events get the cheap rigid / "
                             "linear fill, with a note (default 600)")
    parser.add_argument("--report", metavar="R.json", help="write per-gap results as JSON (default: none)")
    parser.add_argument("--overwrite", action="store_true",
                        help="allow replacing an existing OUT or report (and the input itself)")
    parser.set_defaults(run=run)


def _solvers() -> tuple[str, ...]:
    from ..constraints import choices
    from ..methods.datadriven import DataDrivenOptions

    return choices(DataDrivenOptions, "solver")


def check_settings(given: dict) -> dict:
    """``given`` (setting name -> value, None for a flag not given) without the flags not given,
    checked against ``FillSettings``' declared constraints with the flag's name in the message."""
    from ..constraints import validate
    from ..fill import FillSettings

    given = {name: value for name, value in given.items() if value is not None}
    validate(FillSettings, given, "fill setting", names=SETTING_FLAGS)
    return given


def settings_from(args):
    """The ``FillSettings`` of the flags given (``SETTING_FLAGS``), checked before any work."""
    from ..fill import FillSettings

    return FillSettings(**check_settings({name: getattr(args, name, None) for name in SETTING_FLAGS}))


def method_options(method: str, args) -> dict:
    """The method's options from ``--option NAME=VALUE`` (and ``--solver``), each value read by its
    declared constraints, all checked as ``fill`` would (``Method.parse``) before any work."""
    from ..fill import METHODS

    spec = METHODS[method]
    options = {}
    for item in getattr(args, "option", None) or []:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--option {item!r}: write NAME=VALUE")
        options[name.strip()] = _read(spec, name.strip(), text)
    if getattr(args, "solver", None):
        options["solver"] = _read(spec, "solver", args.solver, shown="--solver")
    spec.parse(options)
    return options


def _read(spec, name: str, text: str, shown: str | None = None):
    """Option ``name``'s value from ``text`` as the first method declaring it reads it (for ``auto``
    several may: rigid's and pattern's ``donors``); the first one's error when none does."""
    from ..constraints import from_text

    errors = []
    for owner in spec.declaring(name):
        try:
            return from_text(owner.options, name, text, f"fill method {owner.name!r} option", shown=shown)
        except ValueError as error:
            errors.append(error)
    raise errors[0]


def fill_options(args) -> dict:
    """Keyword arguments for ``fill_file`` from the command line but the prior (``method``,
    ``settings`` and the method's options): the one place options are built, every value checked
    before any work."""
    return {"method": args.method, "settings": settings_from(args), **method_options(args.method, args)}


def check_destination(path: str, overwrite: bool, what: str) -> None:
    """Refuse, before any work, a destination that cannot or must not be written (``core.files``):
    only regular files are ever replaced (never a device, FIFO or folder, even with ``--overwrite``),
    an existing file (or a dangling symbolic link) only with ``--overwrite``; the folder must exist
    and be writable; an empty name is refused."""
    from ..files import CLI_HINT, check_destination as check

    check(path, overwrite=overwrite, what=what, hint=CLI_HINT)


def check_paths(source: str, output: str, report: str | None, overwrite: bool) -> None:
    """Every destination of a fill checked before any work (see ``check_destination``)."""
    from ..c3d_io import same_file

    if same_file(source, output):
        if not overwrite:
            raise ValueError(f"{output}: is the input file; choose another output or pass --overwrite")
    else:
        check_destination(output, overwrite, "output")
    if report is not None and not report:
        raise ValueError("--report needs a file name")
    if report:  # a report must never replace the input or the output
        for other, what in ((source, "input"), (output, "output")):
            if same_file(report, other):
                raise ValueError(f"{report}: the report would replace the {what} file; choose another name")
        check_destination(report, overwrite, "report")


def usable_prior(prior, take, name: str) -> tuple[object, str]:
    """``(prior, "")`` when it fits the take's marker set, else ``(None, note)``: a prior of another
    marker set is skipped, since it fills worse than the take's own frames."""
    from ..prior import marker_set_mismatch

    if prior is None:
        return None, ""
    why = marker_set_mismatch(prior, take.labels, take.unlabelled)
    return (prior, "") if why is None else (None, f"{name}: {why}; filled without it")


def report_rows(take, result) -> list[dict]:
    return [{
        "marker": r.marker, "start": r.start, "stop": r.stop, "method": r.method, "filled": r.filled,
        "seconds": r.seconds, "reason": r.reason, "low_confidence": r.low_confidence, "info": r.info,
    } for r in result.reports]


def fill_ranges(take, result) -> tuple:
    """The samples ``result`` filled as ``FilledRange``s: one per run of filled samples inside each
    gap, with the gap's method and the run's mean confidence (what ``write_c3d`` stores in the file)."""
    from ..take import FilledRange

    ranges = []
    for report in result.reports:
        column = take.labels.index(report.marker)
        done = result.filled[report.start:report.stop, column]
        edges = np.flatnonzero(np.diff(np.r_[0, done.astype(np.int8), 0]))
        for start, stop in zip(edges[::2] + report.start, edges[1::2] + report.start):
            confidence = float(result.confidence[start:stop, column].mean())
            ranges.append(FilledRange(report.marker, int(start), int(stop), report.method, confidence))
    return tuple(ranges)


def fill_file(source: str, output: str, *, method: str, prior=None, settings=None,
              overwrite: bool = False, options: dict | None = None) -> dict:
    """Read ``source``, fill it (``settings``: a ``FillSettings``, None for the defaults), write
    ``output`` (atomically); the report payload (``notes`` included).

    ``prior`` is used only when it fits the take's marker set (``usable_prior``).
    """
    from ..c3d_io import read_c3d, write_c3d
    from ..fill import FillSettings, fill

    settings = FillSettings() if settings is None else settings
    read_notes: list[str] = []  # what the file's fill marking said that its residuals overrule
    take = read_c3d(source, notes=read_notes)
    prior, note = usable_prior(prior, take, source)
    result = fill(take, method=method, prior=prior, settings=settings, **(options or {}))
    filled = take.filled + fill_ranges(take, result)
    written = write_c3d(take.with_positions(result.positions, filled=filled), output, overwrite=overwrite,
                        template=source)
    return {"file": source, "output": output, "method": method, "max_gap": settings.max_gap,
            "rate": take.rate, "first_frame": take.first_frame, "prior_used": prior is not None,
            "notes": read_notes + ([note] if note else []) + list(result.notes) + written,
            "indexing": "start/stop: 0-based sample indices, stop exclusive (C3D frame = index + first_frame)",
            "gaps": report_rows(take, result),
            "summary": {"gaps": len(result.reports), "filled_gaps": result.n_filled_gaps,
                        "filled_samples": int(result.filled.sum()),
                        "low_confidence_gaps": len(result.low_confidence)}}


def run(args) -> int:
    if args.method is None:
        raise ValueError(f"no method given and the default {DEFAULT_METHOD!r} is not available; "
                         f"choose one of {', '.join(_method_names())}")
    options = fill_options(args)
    check_paths(args.file, args.output, args.report, args.overwrite)
    prior = None
    if args.prior:
        from ..prior import prior_from_paths

        prior = prior_from_paths(args.prior)
    from ..progress import ConsoleProgress

    options["progress"] = ConsoleProgress(label="fill", steps="gap events", stream=sys.stderr)
    method, settings = options.pop("method"), options.pop("settings")
    payload = fill_file(args.file, args.output, method=method, prior=prior, settings=settings,
                        overwrite=args.overwrite, options=options)
    for note in payload["notes"]:
        print(f"note: {note}", file=sys.stderr)
    if args.report:
        write_report(args.report, payload, overwrite=args.overwrite)
    summary = payload["summary"]
    unfilled, low = summary["gaps"] - summary["filled_gaps"], summary["low_confidence_gaps"]
    print(f"{args.output}: filled {summary['filled_gaps']} of {summary['gaps']} gaps "
          f"({summary['filled_samples']} samples) with {args.method}"
          + (f", {low} with low confidence" if low else "")
          + (f"; {unfilled} left missing (see --report)" if unfilled else ""), file=sys.stderr)
    return 0


def write_report(path: str, payload: dict, overwrite: bool = False) -> None:
    """The report as JSON, atomically (``core.files``: checked again, the fill may have taken
    minutes; only ever over a regular file)."""
    from ..files import CLI_HINT, write_atomic

    write_atomic(path, json.dumps(payload, indent=1, default=_jsonable), overwrite=overwrite, what="report",
                 hint=CLI_HINT)


def _jsonable(value):
    """numpy scalars/arrays in gap diagnostics."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)
