"""``gaps FILE [--json]``: the gap table (0-based, half-open sample indices)."""
from __future__ import annotations

import json


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser("gaps", help="list the gaps of a take")
    parser.add_argument("file", help="C3D file")
    parser.add_argument("--json", action="store_true", help='print {"gaps": [{"marker", "start", "stop"}]}')
    parser.set_defaults(run=run)


def run(args) -> int:
    from ..c3d_io import read_c3d
    from ..gaps import find_gaps

    take = read_c3d(args.file)
    gaps = find_gaps(take.missing)
    if args.json:
        rows = [{"marker": take.labels[g.marker], "start": g.start, "stop": g.stop} for g in gaps]
        print(json.dumps({"gaps": rows}))
        return 0
    print(f"{'marker':<16}{'start':>8}{'stop':>8}{'frames':>8}{'seconds':>9}  edge")
    for g in gaps:
        edge = "start" if g.at_start else "end" if g.at_end else ""
        print(f"{take.labels[g.marker]:<16}{g.start:>8}{g.stop:>8}{g.length:>8}{g.length / take.rate:>9.3f}  {edge}")
    print(f"{len(gaps)} gaps in {take.n_markers} markers, {take.n_frames} frames at {take.rate:g} Hz")
    return 0
