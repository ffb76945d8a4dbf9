"""Where auto's choice loses on one scenario: every candidate's fill, auto's, the oracles and other blends of the same fills.

    .venv/bin/python scripts/choice_breakdown.py --scenario left_arm --lengths 0.5,1 --placements 3

On the evaluation protocol (all c3d41 takes unless ``--quick``; the evaluation's seeds,
leave-one-take-out priors), each placement is filled by every candidate on its own (``kinematic``
included) and by ``auto``. Per length it prints the mean error (cm) of each, of the event oracle
(best candidate per event, with and without kinematic) and the marker oracle, of the validation's
own pick and of blends of the candidates' fills weighted by auto's validation errors ** -power
(calibrated as auto does, without the plausibility term), how often the validation's best is the
truth's best, and the events where auto is furthest above the best candidate.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core import evaluation as ev  # noqa: E402
from core.evaluation import leave_one_out_priors, make_placements, punch, take_name  # noqa: E402
from core.fill import fill  # noqa: E402
from core.methods import auto  # noqa: E402

CANDIDATES = ("linear", "spline", "rigid", "pca", "datadriven", "kinematic")
POWERS = (1.0, 2.0, 4.0, 8.0)


def event_fills(take, placement, prior) -> dict:
    """Each method's fill of the placement's removed samples (frames, markers, 3), the truth, auto's info."""
    punched, gaps = punch(take, placement)
    rows, markers = slice(placement.start, placement.stop), list(placement.markers)
    out = {"truth": take.positions[rows][:, markers], "labels": [take.labels[m] for m in markers]}
    for method in CANDIDATES + ("auto",):
        result = fill(punched, gaps=gaps, method=method, prior=prior if method in ("auto", "datadriven") else None)
        out[method] = result.positions[rows][:, markers]
        if method == "auto":
            out["info"] = result.reports[0].info if result.reports else {}
    return out


def scores(event: dict) -> dict[str, float]:
    """auto's pooled, calibrated validation error per candidate it validated."""
    per_marker = event["info"].get("auto_validation_mm_per_marker", {})
    out = {}
    for c in CANDIDATES:
        values = [per_marker.get(label, {}).get(c) for label in event["labels"]]
        if values and all(v is not None for v in values):
            out[c] = float(np.mean(values)) * auto.CALIBRATION.get(c, 1.0)
    return out


def errors(event: dict) -> dict[str, np.ndarray]:
    """(frames, markers) error in mm of every method and derived fill of one event."""
    truth = event["truth"]
    err = lambda f: np.linalg.norm(f - truth, axis=2)  # noqa: E731
    out = {m: err(event[m]) for m in CANDIDATES + ("auto",)}
    complete = [c for c in CANDIDATES if np.isfinite(out[c]).all()]
    if complete:
        out["oracle: event"] = out[min(complete, key=lambda c: out[c].mean())]
        five = [c for c in complete if c != "kinematic"]
        out["oracle: event, no kinematic"] = out[min(five, key=lambda c: out[c].mean())] if five else out["auto"]
    columns = []
    for j in range(truth.shape[1]):
        ok = [c for c in CANDIDATES if np.isfinite(out[c][:, j]).all()]
        columns.append(out[min(ok, key=lambda c: out[c][:, j].mean())][:, j] if ok else out["auto"][:, j])
    out["oracle: marker"] = np.stack(columns, axis=1)
    validated = {c: s for c, s in scores(event).items() if np.isfinite(event[c]).all()}
    if validated:
        out["validation's pick"] = out[min(validated, key=validated.get)]
        for power in POWERS:
            w = {c: s ** -power for c, s in validated.items()}
            out[f"blend, power {power:g}"] = err(sum(w[c] * event[c] for c in w) / sum(w.values()))
    return out


def report(length: float, events: list[dict], worst: int) -> None:
    table: dict[str, list[np.ndarray]] = {}
    agree = ranked = 0
    losses = []
    for event in events:
        e = errors(event)
        for k, v in e.items():
            table.setdefault(k, []).append(v.ravel())
        means = {c: float(e[c].mean()) for c in CANDIDATES if np.isfinite(e[c]).all()}
        validated = scores(event)
        if means and validated:
            ranked += 1
            agree += min(validated, key=validated.get) == min(means, key=means.get)
        if means:
            best = min(means, key=means.get)
            losses.append((float(e["auto"].mean()) - means[best], event["name"], best, means, validated,
                           event["info"].get("auto_note", "")))
    print(f"\n{length:g} s: {len(events)} events; the validation's best is the truth's best in {agree} of {ranked}")
    for k, v in table.items():
        values = np.concatenate(v)
        share = np.isfinite(values).mean()
        print(f"  {k:28s} {np.nanmean(values) / 10:6.2f} cm" + ("" if share > 0.995 else f"  ({100 * share:.0f} % filled)"))
    print("  auto furthest above the event's best candidate (truth cm | validation mm):")
    for loss, name, best, means, validated, note in sorted(losses, reverse=True)[:worst]:
        print(f"    {name}: +{loss / 10:.2f} cm, best {best} | " + " ".join(f"{c} {v / 10:.2f}" for c, v in means.items())
              + " | " + " ".join(f"{c} {v:.1f}" for c, v in validated.items()) + (f" | {note[:70]}" if note else ""))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--scenario", default="left_arm")
    parser.add_argument("--lengths", default="0.5,1")
    parser.add_argument("--placements", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="the two takes of evaluate --quick")
    parser.add_argument("--worst", type=int, default=8)
    args = parser.parse_args()
    takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, args.rate)
    tested = list(range(len(takes)))
    if args.quick:
        longest = max(ev.DEFAULT_LENGTHS) + 2 * ev.MARGIN_SECONDS
        tested = sorted(sorted((i for i, t in enumerate(takes) if t.duration >= longest), key=lambda i: takes[i].duration)[:2])
    lengths = tuple(float(x) for x in args.lengths.split(","))
    placements, _ = make_placements(takes, (args.scenario,), lengths, args.placements, 0)
    priors, _ = leave_one_out_priors(takes, None, None, tested)
    events: dict[float, list[dict]] = {length: [] for length in lengths}
    for t in tested:
        for placement in (p for p in placements if p.take == t):
            event = event_fills(takes[t], placement, priors[t])
            event["name"] = f"{take_name(takes[t], t)} @{placement.start}"
            events[placement.length].append(event)
        print(f"{take_name(takes[t], t)} done", file=sys.stderr, flush=True)
    for length in lengths:
        report(length, events[length], args.worst)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
