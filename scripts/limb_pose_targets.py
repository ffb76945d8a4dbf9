"""Pose-target error of the data-driven neighbours' mean against the local ridge regression.

    .venv/bin/python scripts/limb_pose_targets.py [--rate 30]

On the two ``evaluate --quick`` takes (every other take as the library), one placement per limb
scenario and length 1 / 2 / 4 s: the mean Euclidean error (cm) of the pose targets over the gap
samples, before the energy. Compared: the neighbours' weighted mean, ridge at fixed ratios, and the
ratio chosen by held-out error with neighbours held out alone or with their near-copies.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from core import evaluation as ev  # noqa: E402
from core.gaps import group_events  # noqa: E402
from core.methods import datadriven as dd  # noqa: E402

import ridge_regression as rg  # noqa: E402


def event_errors(take, punched, event, prior, rate) -> dict:
    options = dd.DataDrivenOptions()
    setup = dd.event_problem(punched, event, prior, options)
    query, neighbours = setup.query, setup.neighbours
    p, _, _ = dd.align(query, neighbours, options, rate)
    window = take.positions[query.window_start:query.window_start + len(query.window)]
    truth = dd.to_z_up(window, query.up)[:, list(query.markers)]
    unknown = setup.problem.unknown
    error = lambda c: float(np.linalg.norm(rg.combine(c, p) - truth, axis=2)[unknown].mean() / 10)  # noqa: E731
    qfeat, nfeat, source, frame = rg.neighbour_features(query, neighbours)
    row = {"mean": error(neighbours.weights)}
    for ratio in (0.3, 1.0, 3.0):
        row[f"ratio {ratio:g}"] = error(rg.ridge_coefficients(nfeat, qfeat, neighbours.weights, p, ratios=(ratio,))[0])
    alone, _, chosen_alone = rg.ridge_coefficients(nfeat, qfeat, neighbours.weights, p)
    row["held out alone"], row["chosen alone"] = error(alone), chosen_alone
    together = rg.near_duplicates(source, frame, int(round(rg.DUPLICATE_SECONDS * rate)))
    grouped, _, chosen = rg.ridge_coefficients(nfeat, qfeat, neighbours.weights, p, together=together)
    row["held out with near-copies"], row["chosen"] = error(grouped), chosen
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0)
    args = parser.parse_args()
    takes, _, _ = ev.load_takes(ev.DEFAULT_FOLDER, args.rate)
    longest = max(ev.DEFAULT_LENGTHS) + 2 * ev.MARGIN_SECONDS
    tested = sorted(sorted((i for i, t in enumerate(takes) if t.duration >= longest), key=lambda i: takes[i].duration)[:2])
    placements, _ = ev.make_placements(takes, list(ev.SCENARIO_NAMES)[1:], [1.0, 2.0, 4.0], 1, 0)
    priors, _ = ev.leave_one_out_priors(takes, tested=tested)
    rows = []
    for placement in (p for p in placements if p.take in tested):
        take = takes[placement.take]
        punched, gaps = ev.punch(take, placement)
        row = event_errors(take, punched, group_events(gaps)[0], priors[placement.take], args.rate)
        print(ev.take_name(take, placement.take), placement.scenario, placement.length,
              " ".join(f"{k}: {v:.2f}" for k, v in row.items()), flush=True)
        rows.append(row)
    print("mean over events:", " ".join(f"{k}: {np.mean([r[k] for r in rows]):.2f}" for k in rows[0]
                                        if not k.startswith("chosen")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
