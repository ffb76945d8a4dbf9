"""Headroom of auto's choice on the evaluation protocol (``core.oracle``): a table per scenario and length.

    .venv/bin/python scripts/oracle_headroom.py --quick                 # the evaluate --quick takes, 30 Hz
    .venv/bin/python scripts/oracle_headroom.py --quick --placements 3 --rate 120
    .venv/bin/python scripts/oracle_headroom.py --takes 85_02,01_01 --candidates linear,spline,rigid,pca,datadriven,kinematic

Prints the markdown table and pooled figures (limbs 1-4 s, single markers); ``--json`` also writes
every event's per-marker errors.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from core import evaluation as ev  # noqa: E402
from core import oracle  # noqa: E402


def _tested(takes, args) -> list[int] | None:
    if args.takes:
        names = [n.strip() for n in args.takes.split(",")]
        return [i for i, t in enumerate(takes) if ev.take_name(t, i) in names]
    if args.quick:  # as evaluate --quick: the shortest takes that fit every length
        longest = max(ev.DEFAULT_LENGTHS) + 2 * ev.MARGIN_SECONDS
        fits = sorted((i for i, t in enumerate(takes) if t.duration >= longest), key=lambda i: takes[i].duration)
        return sorted(fits[:2])
    return None


def _read(path: str) -> list:
    return [oracle.EventErrors(e["take"], e["scenario"], e["length"], tuple(e["markers"]), np.array(e["samples"]),
                               {k: np.array(v) for k, v in e["sums"].items()},
                               {k: np.array(v) for k, v in e["filled"].items()})
            for e in json.loads(Path(path).read_text())]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--quick", action="store_true", help="the two takes of evaluate --quick")
    parser.add_argument("--takes", default="", help="comma-separated take names to test (default all)")
    parser.add_argument("--placements", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenarios", default=",".join(ev.SCENARIO_NAMES))
    parser.add_argument("--candidates", default=",".join(oracle.CANDIDATES))
    parser.add_argument("--json", default="", help="write every event's per-marker errors here")
    parser.add_argument("--load", default="",
                        help="tabulate the events of earlier --json files (comma-separated, same protocol: merged)")
    parser.add_argument("--no-auto", action="store_true", help="run only the candidates (to merge with a run that has auto)")
    args = parser.parse_args()
    began = time.perf_counter()
    takes, _, notes = ev.load_takes(ev.DEFAULT_FOLDER, args.rate)
    tested = _tested(takes, args)
    protocol = ev.Protocol(tuple(args.scenarios.split(",")), ev.DEFAULT_LENGTHS, args.placements, args.seed,
                           tested=tested)
    candidates = tuple(args.candidates.split(","))
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    if args.load:
        events = oracle.merged([_read(path) for path in args.load.split(",")])
    else:
        events = oracle.collect(takes, protocol, candidates, progress=log, with_auto=not args.no_auto)
    if args.json:
        Path(args.json).write_text(json.dumps([{"take": e.take, "scenario": e.scenario, "length": e.length,
                                                "markers": e.markers, "samples": e.samples.tolist(),
                                                "sums": {k: v.tolist() for k, v in e.sums.items()},
                                                "filled": {k: v.tolist() for k, v in e.filled.items()}} for e in events]))
    if args.no_auto:
        return 0
    rows = oracle.headroom(events, candidates)
    names = [ev.take_name(takes[i], i) for i in (tested or range(len(takes)))]
    print(f"takes {', '.join(names)}; {notes[0]}; {args.placements} placement(s); {len(events)} events; "
          f"{time.perf_counter() - began:.0f} s\n")
    print(oracle.headroom_table(rows, candidates))
    keys = ["auto", "oracle_event", "oracle_marker"] + [c for c in candidates]
    for label, where in (("limbs 1-4 s", lambda r: r["scenario"] != "single" and r["length"] >= 1.0),
                         ("single", lambda r: r["scenario"] == "single")):
        pooled = oracle.pooled(rows, keys, where)
        print(f"\n{label}: " + ", ".join(f"{k} {v:.2f}" for k, v in pooled.items() if v is not None))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
