"""What pruning auto's validation trials could save, and what it would risk (prints figures).

Runs a ``python -m core`` command (an ``evaluate`` or a ``fill --workers 1``) with auto's
``validate``, ``combine`` and candidate runs recorded, then replays three pruning rules on the
recorded errors: ruling a candidate out after the first trial at F x the best score, a lower rule-out
ratio R after two trials, and skipping the third trial for every candidate when the runner-up is
above R x the best after two. For each it prints the CPU seconds of candidate runs it would save
and how many of the dropped candidates still held blend weight in the real run (the risk to the
fills). The replay scores use the validation errors only (no plausibility term).

    python scripts/auto_pruning.py -- evaluate --quick --rate 120 --methods auto --json /tmp/e.json --overwrite
    python scripts/auto_pruning.py -- fill ../shared/data/real_gaps/squat.c3d -o /tmp/s.c3d --overwrite --workers 1
"""
from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.methods import auto  # noqa: E402


def record(log: list) -> None:
    """Wrap auto's validate, combine and _run so that each call appends to ``log``."""
    validate, combine, run = auto.validate, auto.combine, auto._run

    def recorded_validate(take, event, names, trials, pattern, prior, options, shortcuts=auto.Shortcuts()):
        log.append(("start",))
        errors, notes = validate(take, event, names, trials, pattern, prior, options, shortcuts)
        log.append(("validate", list(names), {k: v.copy() for k, v in errors.items()}, shortcuts))
        return errors, notes

    def recorded_combine(pattern, names, scores, ranking, answer, mode="blend", rule=auto.BlendRule()):
        out = combine(pattern, names, scores, ranking, answer, mode, rule)
        log.append(("combine", list(names), out[2]))
        return out

    def recorded_run(name, take, event, prior, options):
        start = time.process_time()
        out = run(name, take, event, prior, options)
        log.append(("run", name, time.process_time() - start))
        return out

    auto.validate, auto.combine, auto._run = recorded_validate, recorded_combine, recorded_run


def events(log: list) -> list[dict]:
    """Per validation: its candidates, errors, shortcuts, trial runs (name, CPU s), all runs up to
    the next validation (the events' own fills included) and each candidate's largest blend weight
    in the events that used it."""
    out, current = [], None
    for entry in log:
        if entry[0] == "start":
            current = {"runs": [], "weights": {}}
            out.append(current)
        elif entry[0] == "validate":
            current.update(names=entry[1], errors=entry[2], shortcuts=entry[3], trial_runs=list(current["runs"]))
        elif entry[0] == "combine" and current is not None and "names" in current:
            # events sharing the validation (same gap pattern) each combine: the largest weight counts
            for c, name in enumerate(entry[1]):
                weight = max((w.get(c, 0.0) for w in entry[2]), default=0.0)
                current["weights"][name] = max(current["weights"].get(name, 0.0), weight)
        elif entry[0] == "run" and current is not None:
            current["runs"].append(entry[1:])
    return [e for e in out if "names" in e and e["errors"] and e["shortcuts"].rule_out is not None]


def scores(event: dict, count: int) -> np.ndarray:
    """(candidates,) calibrated pooled score from the first ``count`` trials (auto's ranking)."""
    names = event["names"]
    calibration = np.array([auto.CALIBRATION.get(n, 1.0) for n in names])[:, None]
    raw = np.array([auto._marker_scores(event["errors"][n][:count]) for n in names])
    return auto.pooled(raw * calibration).min(axis=1)


def ran(event: dict, name: str, k: int) -> bool:
    errors = event["errors"][name]
    return k < errors.shape[0] and not np.isnan(errors[k]).all()


def mean_run(event: dict, name: str) -> float:
    times = [t for n, t in event["trial_runs"] if n == name]
    return float(np.mean(times)) if times else 0.0


def replay(found: list[dict], dropped) -> tuple[float, int, float]:
    """CPU s saved; of the candidates whose weight the rule puts at risk (those it drops, or the
    runner-ups when it skips a trial for all), how many held blend weight > 1 %, and the largest."""
    saved, risky, largest = 0.0, 0, 0.0
    for event in found:
        for name, trials, at_risk in dropped(event):
            saved += mean_run(event, name) * sum(ran(event, name, k) for k in trials)
            weight = event["weights"].get(name, 0.0) if at_risk else 0.0
            risky += weight > 0.01
            largest = max(largest, weight)
    return saved, risky, largest


def after_first(factor):
    def dropped(event):
        s = scores(event, 1)
        best = np.nanmin(np.where(np.isfinite(s), s, np.nan)) if np.isfinite(s).any() else np.inf
        return [(n, (1, 2), True) for n, v in zip(event["names"], s)
                if ran(event, n, 0) and np.isfinite(best) and v > factor * max(best, 1e-6)]
    return dropped


def after_second(ratio):
    def dropped(event):
        s = scores(event, 2)
        if not np.isfinite(s).any():
            return []
        best = np.min(s[np.isfinite(s)])
        return [(n, (2,), True) for n, v in zip(event["names"], s) if v > ratio * max(best, 1e-6)]
    return dropped


def clear_after_second(ratio):
    def dropped(event):
        s = scores(event, 2)
        order = np.argsort(s)
        if s.size < 2 or not np.isfinite(s[order[1]]) or s[order[1]] <= ratio * max(s[order[0]], 1e-6):
            return []
        return [(n, (2,), c != order[0]) for c, n in enumerate(event["names"])]  # the runner-ups' weights at risk
    return dropped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- then a python -m core command")
    args = parser.parse_args()
    command = [a for a in args.command if a != "--"] if args.command[:1] == ["--"] else args.command
    log: list = []
    record(log)
    from core.__main__ import main as core_main
    core_main(command)
    found = events(log)
    runs = [r for e in found for r in e["runs"]]
    per = collections.defaultdict(float)
    for name, seconds in runs:
        per[name] += seconds
    print(f"{len(found)} validated events; candidate runs {sum(per.values()):.1f} s CPU: "
          + ", ".join(f"{n} {s:.1f}" for n, s in sorted(per.items(), key=lambda x: -x[1])))
    rules = ([(f"out after trial 1 at {f}x", after_first(f)) for f in (6, 10, 16)]
             + [(f"out after trial 2 at {r}x", after_second(r)) for r in (2, 3)]
             + [(f"no trial 3 when runner-up > {r}x", clear_after_second(r)) for r in (3, 4, 6)])
    for label, rule in rules:
        saved, risky, largest = replay(found, rule)
        print(f"{label:34s} saves {saved:5.2f} s CPU; dropped with weight > 1 %: {risky} (largest {largest:.3f})")


if __name__ == "__main__":
    main()
