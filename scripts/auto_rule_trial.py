"""A/B of auto with an extra candidate for one-marker events, on the evaluation protocols (measurement only).

    .venv/bin/python scripts/auto_rule_trial.py c3d41 --rate 120 --scenarios single --extra kinematic
    .venv/bin/python scripts/auto_rule_trial.py masks --extra kinematic
    .venv/bin/python scripts/auto_rule_trial.py gait --extra kinematic
    .venv/bin/python scripts/auto_rule_trial.py plausibility --baseline ""   # real_gaps: p95 mm (as "cm")

Runs ``auto`` whose one-marker events try the five ``auto.CANDIDATES`` (A) and those and ``--extra`` (B) on the
``--quick`` subset of the protocol (the takes of ``evaluate --quick``; masks: the 4 shortest takes;
gait: the 2 shortest trials that fit 2 s, 1 placement), alternating A and B ``--rounds`` times; prints
per cell A, B, B / A and the fill times.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core import evaluation as ev  # noqa: E402
from core.fill import METHODS  # noqa: E402
from core.methods import auto  # noqa: E402

PLAIN = METHODS["auto"]


def with_extra(extra: tuple[str, ...]):
    """``auto`` whose one-marker events (with the default candidates) try ``auto.CANDIDATES`` and
    ``extra`` (none: exactly the five, whatever auto's own default for them)."""
    def function(take, event, prior, opts):
        inner = getattr(opts, "options", opts)  # a planned event wraps its options
        if len(event.markers) == 1 and inner.candidates is None:
            wider = dataclasses.replace(inner, candidates=auto.CANDIDATES + extra)
            opts = dataclasses.replace(opts, options=wider) if inner is not opts else wider
        return PLAIN.function(take, event, prior, opts)
    return dataclasses.replace(PLAIN, function=function)


def _quick(takes, count, shortest=0.0):
    fits = sorted((i for i, t in enumerate(takes) if t.duration >= shortest), key=lambda i: takes[i].duration)
    return sorted(fits[:count] or range(min(count, len(takes))))


def run(kind: str, args, methods) -> list[dict]:
    if kind == "plausibility":
        paths = sorted(ev.data_path(ev.REAL_GAPS_FOLDER).glob("*.c3d"))
        rows = ev.evaluate_real(paths, methods)["rows"]
        return [dict(r, scenario=r["file"], mean_cm=r["p95_deviation_mm"] or 0.0,
                     ms_per_gap_second=1000.0 * r["seconds"]) for r in rows]
    if kind == "masks":
        masks = {Path(p).name: ev.mask_by_label(ev.data_path(ev.MASK_FOLDER) / p)[0] for p in ev.DEFAULT_MASKS}
        takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, 120.0)
        return ev.evaluate_masks(takes, masks, methods, tested=_quick(takes, 4))["cells"]
    if kind == "gait":
        takes, subjects, _ = ev.load_gait(ev.GAIT_FOLDER)
        tested = _quick(takes, 2, max(ev.GAIT_LENGTHS) + 2 * ev.MARGIN_SECONDS)
        protocol = ev.Protocol(list(ev.GAIT_LIMBS), ev.GAIT_LENGTHS, 1, 0, groups=ev.GAIT_LIMBS, tested=tested,
                               subjects=subjects)
        return ev.evaluate(takes, methods, protocol)["cells"]
    takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, args.rate)
    tested = None if args.all else _quick(takes, 2, max(ev.DEFAULT_LENGTHS) + 2 * ev.MARGIN_SECONDS)
    protocol = ev.Protocol(tuple(args.scenarios.split(",")), ev.DEFAULT_LENGTHS, args.placements, 0, tested=tested)
    return ev.evaluate(takes, methods, protocol)["cells"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("c3d41", "masks", "gait", "plausibility"))
    parser.add_argument("--all", action="store_true", help="c3d41: every take, not the --quick two")
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--scenarios", default=",".join(ev.SCENARIO_NAMES))
    parser.add_argument("--placements", type=int, default=1)
    parser.add_argument("--extra", default="kinematic")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--baseline", default="pca", help="also run these methods once (for ratios)")
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    extra = tuple(args.extra.split(","))
    out = {"baseline": run(args.kind, args, args.baseline.split(",")) if args.baseline else [], "A": [], "B": []}
    for _ in range(args.rounds):
        for arm in ("A", "B"):
            METHODS["auto"] = with_extra(() if arm == "A" else extra)
            began = time.perf_counter()
            out[arm].append({"cells": run(args.kind, args, ["auto"]), "seconds": time.perf_counter() - began})
            print(f"{arm}: {out[arm][-1]['seconds']:.0f} s", file=sys.stderr, flush=True)
    METHODS["auto"] = PLAIN
    if args.json:
        Path(args.json).write_text(json.dumps(out))
    key = lambda c: (c.get("scenario", c.get("mask")), c.get("length"))  # noqa: E731
    base = {(c["method"],) + key(c): c for c in out["baseline"]}
    a, b = ({key(c): c for c in out[arm][0]["cells"]} for arm in ("A", "B"))
    print("| cell | A cm | B cm | B / A | A ms/gap-s | B ms/gap-s | " + " | ".join(f"B / {m}" for m in args.baseline.split(",") if m) + " |")
    for k in a:
        ms = [sorted(r["cells"][i]["ms_per_gap_second"] for r in out[arm]) for arm in ("A", "B")
              for i in [list(map(key, out[arm][0]["cells"])).index(k)]]
        ratios = [b[k]["mean_cm"] / base[(m,) + k]["mean_cm"] for m in args.baseline.split(",") if m and (m,) + k in base]
        print(f"| {k} | {a[k]['mean_cm']:.3f} | {b[k]['mean_cm']:.3f} | {b[k]['mean_cm'] / a[k]['mean_cm'] if a[k]['mean_cm'] else float('nan'):.3f} | "
              f"{ms[0][len(ms[0]) // 2]:.0f} | {ms[1][len(ms[1]) // 2]:.0f} | " + " | ".join(f"{r:.3f}" for r in ratios) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
