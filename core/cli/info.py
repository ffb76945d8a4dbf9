"""``info FILE``: markers, frames, rate, units and missing data of a take."""
from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("info", help="markers, frames, rate, units, missing %%")
    parser.add_argument("file", help="C3D file")
    parser.set_defaults(run=run)


def run(args) -> int:
    from ..c3d_io import read_c3d
    from ..gaps import summarise

    notes: list[str] = []
    take = read_c3d(args.file, notes=notes)
    for note in notes:  # what the file's fill marking said that its residuals overrule
        print(f"note: {note}", file=sys.stderr)
    summary = summarise(take.labels, take.missing, take.rate)
    unlabelled = int(take.unlabelled.sum())
    print(f"file      {args.file}")
    print(f"markers   {take.n_markers}" + (f" ({unlabelled} unlabelled)" if unlabelled else ""))
    print(f"frames    {take.n_frames} (first frame {take.first_frame})")
    print(f"rate      {take.rate:g} Hz ({take.duration:.2f} s)")
    print(f"units     {take.units}")
    print(f"missing   {summary.missing_percent:.2f} % of samples, {summary.n_gaps} gaps, "
          f"longest {summary.longest_gap} frames ({summary.longest_gap / take.rate:.2f} s)")
    print("labels    " + " ".join(take.labels))
    return 0
