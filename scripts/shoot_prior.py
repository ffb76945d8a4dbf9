"""Same-actor against cross-actor priors on c3d41 (the HDM05 ``dg`` takes as one shoot), as the paper's Fig. 4.

    .venv/bin/python scripts/shoot_prior.py --placements 1 --methods datadriven,auto

Tests every ``dg`` take long enough for the lengths (the evaluation protocol's placements, seeds and
scoring) with three priors: ``shoot`` (the other takes of the shoot, leave-self-out), ``others``
(every take of another actor), ``all`` (every other take, the evaluation's default). Prints mean
errors per scenario and length, and limbs 1-4 s / single markers pooled over the removed samples.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core import evaluation as ev  # noqa: E402
from core.prior import build_prior  # noqa: E402

SHOOT = "HDM_dg_"


def _name(take) -> str:
    return Path(take.source_path or "").name


def choosing(which: str):
    """A ``build_prior`` for ``evaluate`` that keeps only the shoot's takes, or only the others."""
    def build(others):
        if which == "shoot":
            others = [t for t in others if _name(t).startswith(SHOOT)]
        elif which == "others":
            others = [t for t in others if not _name(t).startswith(SHOOT)]
        return build_prior(others)
    return build


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--placements", type=int, default=1)
    parser.add_argument("--methods", default="datadriven,auto")
    parser.add_argument("--priors", default="shoot,others,all")
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, args.rate)
    longest = max(ev.DEFAULT_LENGTHS) + 2 * ev.MARGIN_SECONDS
    tested = [i for i, t in enumerate(takes) if _name(t).startswith(SHOOT) and t.duration >= longest]
    protocol = ev.Protocol(ev.SCENARIO_NAMES, ev.DEFAULT_LENGTHS, args.placements, 0, tested=tested)
    out = {}
    for which in args.priors.split(","):
        began = time.perf_counter()
        res = ev.evaluate(takes, args.methods.split(","), protocol, build_prior=choosing(which))
        out[which] = res["cells"]
        print(f"{which}: {time.perf_counter() - began:.0f} s", file=sys.stderr, flush=True)
    print(f"tested {', '.join(ev.take_name(takes[i]) for i in tested)} at {args.rate:g} Hz, "
          f"{args.placements} placement(s)\n")
    print("| method | prior | " + " | ".join(f"{s} {l:g} s" for s in ("limbs", "single") for l in ev.DEFAULT_LENGTHS)
          + " | limbs 1-4 s | single |")
    print("|" + "---|" * 12)
    for method in args.methods.split(","):
        for which, cells in out.items():
            mine = [c for c in cells if c["method"] == method and c["mean_cm"] is not None]
            row = []
            for group in ("limbs", "single"):
                for length in ev.DEFAULT_LENGTHS:
                    chosen = [c for c in mine if c["length"] == length and (c["scenario"] == "single") == (group == "single")]
                    row.append(_pooled(chosen))
            limbs = _pooled([c for c in mine if c["scenario"] != "single" and c["length"] >= 1.0])
            single = _pooled([c for c in mine if c["scenario"] == "single"])
            print(f"| {method} | {which} | " + " | ".join(row) + f" | {limbs} | {single} |")
    if args.json:
        Path(args.json).write_text(json.dumps(out))
    return 0


def _pooled(cells) -> str:
    n = sum(c["removed_samples"] - c["failures"] for c in cells)
    if not n:
        return "—"
    return f"{sum(c['mean_cm'] * (c['removed_samples'] - c['failures']) for c in cells) / n:.2f}"


if __name__ == "__main__":
    raise SystemExit(main())
