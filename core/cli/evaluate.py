"""``evaluate``: the evaluation protocol (docs/design.md#evaluation-protocol) on a folder of CMU41 takes; prints a markdown table, writes JSON."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

QUICK_TAKES = 2
QUICK_PLACEMENTS = 1
# --masks --quick: the shortest takes (on c3d41 about 15 s of the 310 s at 120 Hz; the full run takes
# over half an hour on a loaded 2-core machine).
QUICK_MASK_TAKES = 4
# Placements per take, scenario and length by default: the whole grid stays well within 15 minutes
# on a 2-core machine (docs/measurements.md).
PLACEMENTS = 3


def _list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def add_parser(subparsers) -> None:
    from ..evaluation import (DEFAULT_FOLDER, DEFAULT_RATE, GAIT_FOLDER, GAIT_METHODS, MARGIN_SECONDS,
                              REAL_GAPS_FOLDER, SCENARIO_NAMES)

    parser = subparsers.add_parser(
        "evaluate", help="remove known data from real takes, fill with each method, print the error table",
        description="Takes restricted to the CMU41 markers and resampled to --rate (120 -> 30 Hz "
                    "keeps every 4th sample; non-integer ratios interpolate linearly); each scenario's markers "
                    f"removed for each gap length at seeded placements with >= {MARGIN_SECONDS:g} s of data each "
                    "side; methods using a prior (datadriven, auto) get every other take (leave-one-take-out; "
                    "datadriven adds the tested take's own complete frames). "
                    "Cells: mean error in cm over removed samples, p95 in brackets. "
                    "The protocol: docs/design.md#evaluation-protocol.")
    parser.add_argument("--data", default=DEFAULT_FOLDER, help=f"folder of C3D takes (default {DEFAULT_FOLDER})")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE,
                        help=f"evaluation rate in Hz (default {DEFAULT_RATE:g}, as in the paper; 120 -> 30 Hz "
                             "by keeping every 4th sample, other ratios by linear interpolation)")
    parser.add_argument("--methods", type=_list, default=None, help="comma-separated (default: every registered method)")
    parser.add_argument("--scenarios", type=_list, default=None,
                        help="comma-separated from " + ", ".join(SCENARIO_NAMES) + " (default: all; --gait: single and its limbs)")
    parser.add_argument("--lengths", type=lambda t: [float(x) for x in _list(t)], default=None,
                        help="gap lengths in seconds, comma-separated (default 0.5,1,2,4; --gait 0.5,1,2)")
    parser.add_argument("--placements", type=int, default=None,
                        help=f"placements per take, scenario and length (default {PLACEMENTS}; --quick {QUICK_PLACEMENTS})")
    parser.add_argument("--seed", type=int, default=0, help="seed of the placements")
    parser.add_argument("--quick", action="store_true",
                        help=f"under a minute: the {QUICK_TAKES} shortest takes long enough for every length, "
                             f"{QUICK_PLACEMENTS} placement each")
    parser.add_argument("--plausibility", nargs="?", const=REAL_GAPS_FOLDER, default=None, metavar="FOLDER",
                        help="instead of the protocol: fill every take of FOLDER (default "
                             f"{REAL_GAPS_FOLDER}) with each method, no prior, and report the 95th "
                             "percentile rigid-pair deviation of the filled samples and the share of "
                             "missing samples filled (overall, interior gaps <= 2 s)")
    parser.add_argument("--masks", nargs="+", default=None, metavar="FILE",
                        help="instead of the protocol: lay the missing-sample masks of these real takes "
                             f"(e.g. {REAL_GAPS_FOLDER}/squat.c3d) by label over every take of --data at the "
                             "masks' rate (cropped, or tiled when shorter), fill each with every method "
                             "(leave-one-take-out priors) and score the masked samples; with --quick "
                             f"only the {QUICK_MASK_TAKES} shortest takes are tested (default: none, the c3d41 protocol)")
    parser.add_argument("--gait", nargs="?", const=GAIT_FOLDER, default=None, metavar="FOLDER",
                        help=f"instead of the protocol: the Plug-in-Gait trials of FOLDER (default {GAIT_FOLDER}; "
                             "static trials skipped), limb gaps (default 0.5,1,2 s), leave-one-subject-out "
                             f"priors, methods {','.join(GAIT_METHODS)} unless --methods")
    parser.add_argument("--json", default="out/evaluation.json", help="results file (default out/evaluation.json)")
    parser.add_argument("--markdown", default=None, help="also write the tables to this markdown file (default: none)")
    parser.add_argument("--overwrite", action="store_true", help="allow replacing an existing results or markdown file")
    parser.set_defaults(run=run)


def run(args) -> int:
    from .. import evaluation as ev

    began = time.perf_counter()
    _check_outputs(args)
    if sum(bool(x) for x in (args.plausibility, args.masks, args.gait)) > 1:
        raise ValueError("--plausibility, --masks and --gait are separate runs: give one")
    if args.plausibility:
        return _run_plausibility(ev, args, began)
    if args.masks:
        return _run_masks(ev, args, began)
    if args.gait:
        return _run_gait(ev, args, began)
    args.scenarios = args.scenarios or list(ev.SCENARIO_NAMES)
    args.lengths = args.lengths or list(ev.DEFAULT_LENGTHS)
    takes, skipped, notes = ev.load_takes(args.data, args.rate)
    tested = None
    if args.quick:
        # The shortest takes that fit every length (the cost of within-take methods grows with take
        # length), tested against priors of all the other takes.
        longest = max(args.lengths) + 2 * ev.MARGIN_SECONDS
        fits = sorted((i for i, t in enumerate(takes) if t.duration >= longest), key=lambda i: takes[i].duration)
        tested = sorted(fits[:QUICK_TAKES] or range(min(QUICK_TAKES, len(takes))))
    per_take = args.placements or (QUICK_PLACEMENTS if args.quick else PLACEMENTS)
    if per_take < 1:
        raise ValueError("--placements must be at least 1")
    methods = ev.ordered_methods(args.methods)
    log = lambda message: print(message, file=sys.stderr, flush=True)  # noqa: E731
    for message in skipped:
        log(message)
    count = len(takes) if tested is None else len(tested)
    log(f"{count} of {len(takes)} takes tested ({', '.join(notes)}), methods {', '.join(methods)}, "
        f"{per_take} placement(s) per cell")
    protocol = ev.Protocol(args.scenarios, args.lengths, per_take, args.seed, tested=tested)
    results = ev.evaluate(takes, methods, protocol, progress=log)
    results["skipped"] = skipped + results["skipped"]
    results["config"]["resampling"] = notes
    results["config"]["data"] = str(args.data)
    elapsed = time.perf_counter() - began
    results["seconds"] = elapsed
    text = _report(ev, results, count, len(takes), notes, per_take, elapsed)
    print(text)
    _write(args, results, text)
    return 0


def _check_outputs(args) -> None:
    """The results and markdown files checked before any work (``core.files``): never a folder or
    device, an existing file only with --overwrite. Their folders are created."""
    from ..files import CLI_HINT, check_destination, same_file

    if args.markdown is not None and same_file(args.json, args.markdown):
        raise ValueError(f"{args.markdown}: --markdown and --json name the same file")
    for path, what in ((args.json, "results file"), (args.markdown, "markdown file")):
        if path is None:
            continue
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        check_destination(path, overwrite=args.overwrite, what=what, hint=CLI_HINT)


def _write(args, results: dict, text: str) -> None:
    from ..files import CLI_HINT, write_atomic

    write_atomic(args.json, json.dumps(results, indent=1), overwrite=args.overwrite, what="results file",
                 hint=CLI_HINT)
    print(f"\nwrote {args.json}")
    if args.markdown:
        write_atomic(args.markdown, text + "\n", overwrite=args.overwrite, what="markdown file", hint=CLI_HINT)
        print(f"wrote {args.markdown}")


def _run_plausibility(ev, args, began: float) -> int:
    folder = ev.data_path(args.plausibility, "--plausibility")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".c3d")
    if not paths:
        raise OSError(f"{folder}: no C3D files")
    methods = args.methods or ["auto", "datadriven", "spline", "pca"]
    log = lambda message: print(message, file=sys.stderr, flush=True)  # noqa: E731
    results = ev.evaluate_real(paths, methods, progress=log)
    elapsed = time.perf_counter() - began
    results["seconds"] = elapsed
    text = "\n".join([
        f"Plausibility on {len(paths)} real takes of {args.plausibility} (no prior, default options): 95th percentile "
        f"of |distance - observed mean| over rigid pairs (std <= {ev.RIGID_STD_MM:g} mm where both are seen) "
        f"at filled samples; share of missing samples filled, overall and in interior gaps <= "
        f"{ev.SHORT_GAP_SECONDS:g} s.", "", ev.plausibility_table(results), "", f"Run time {elapsed:.0f} s."])
    print(text)
    _write(args, results, text)
    return 0


def _report(ev, results, count, total, notes, per_take, elapsed) -> str:
    removed = sum(c["removed_samples"] for c in results["cells"]) // max(1, len(results["config"]["methods"]))
    tested = f"{count} takes" if count == total else f"{count} of {total} takes (priors from all others)"
    lines = [
        f"Evaluation (docs/design.md#evaluation-protocol): {tested} at {results['config']['rate']:g} Hz ({'; '.join(notes)}), "
        f"{per_take} seeded placement(s) per take, scenario and length (seed {results['config']['seed']}), "
        f">= {ev.MARGIN_SECONDS:g} s of data each side, leave-one-take-out priors; {removed} removed samples per method.",
        "",
        "Mean error in cm over removed samples (95th percentile in brackets):",
        "",
        ev.markdown_table(results),
        "",
        "Fill time in ms per second of gap (all scenarios), removed samples left unfilled, observed samples changed:",
        "",
        ev.timing_table(results),
    ]
    if results["skipped"]:
        lines += ["", "Skipped:"] + [f"- {s}" for s in results["skipped"]]
    lines += ["", f"Run time {elapsed:.0f} s."]
    return "\n".join(lines)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _quick_takes(takes, count: int, shortest: float = 0.0) -> list[int]:
    """The ``count`` shortest takes of at least ``shortest`` seconds (all takes if none is)."""
    fits = sorted((i for i, t in enumerate(takes) if t.duration >= shortest), key=lambda i: takes[i].duration)
    return sorted(fits[:count] or range(min(count, len(takes))))


def _run_masks(ev, args, began: float) -> int:
    masks, rates = {}, set()
    for name in args.masks:
        path = Path(name)
        if not path.is_file():
            raise OSError(f"{path}: no such file (--masks takes real C3D files)")
        masks[path.name], rate = ev.mask_by_label(path)
        rates.add(rate)
    if len(rates) > 1:
        raise ValueError(f"--masks: the files have different rates ({', '.join(f'{r:g}' for r in sorted(rates))} Hz)")
    rate = rates.pop()
    takes, skipped, notes = ev.load_takes(args.data, rate)
    for message in skipped:
        _log(message)
    tested = _quick_takes(takes, QUICK_MASK_TAKES) if args.quick else None
    methods = ev.ordered_methods(args.methods or ["spline", "pca", "datadriven", "auto"])
    results = ev.evaluate_masks(takes, masks, methods, progress=_log, tested=tested)
    elapsed = time.perf_counter() - began
    results.update(seconds=elapsed, skipped=skipped)
    results["config"].update(data=str(args.data), resampling=notes)
    count = len(takes) if tested is None else len(tested)
    text = "\n".join([
        f"Real occlusion masks ({', '.join(masks)}, {rate:g} Hz) laid by label over {count} of {len(takes)} takes "
        f"of {args.data} at {rate:g} Hz (mask cropped to each take, or tiled when shorter), leave-one-take-out "
        "priors; scored at the masked samples the take observed. Mean error in cm (95th percentile), share of "
        "masked samples filled:", "", ev.mask_table(results), "", f"Run time {elapsed:.0f} s."])
    print(text)
    _write(args, results, text)
    return 0


def _run_gait(ev, args, began: float) -> int:
    takes, subjects, skipped = ev.load_gait(args.gait)
    for message in skipped:
        _log(message)
    lengths = args.lengths or list(ev.GAIT_LENGTHS)
    scenarios = args.scenarios or list(ev.GAIT_LIMBS)
    tested = _quick_takes(takes, QUICK_TAKES, max(lengths) + 2 * ev.MARGIN_SECONDS) if args.quick else None
    per_take = args.placements or (QUICK_PLACEMENTS if args.quick else PLACEMENTS)
    methods = ev.ordered_methods(args.methods or list(ev.GAIT_METHODS))
    count = len(takes) if tested is None else len(tested)
    _log(f"{count} of {len(takes)} trials of {len(set(subjects))} subjects tested, methods {', '.join(methods)}")
    protocol = ev.Protocol(scenarios, lengths, per_take, args.seed, groups=ev.GAIT_LIMBS, tested=tested,
                           subjects=subjects)
    results = ev.evaluate(takes, methods, protocol, progress=_log)
    elapsed = time.perf_counter() - began
    results["skipped"] = skipped + results["skipped"]
    results["config"]["data"] = str(args.gait)
    results["seconds"] = elapsed
    removed = sum(c["removed_samples"] for c in results["cells"]) // max(1, len(methods))
    text = "\n".join([
        f"gait_pig (Plug-in-Gait + Oxford foot, {takes[0].n_markers} markers, {takes[0].rate:g} Hz): {count} of "
        f"{len(takes)} walking trials, {per_take} seeded placement(s) per trial, limb and length (seed {args.seed}), "
        f">= {ev.MARGIN_SECONDS:g} s of data each side, leave-one-subject-out priors; {removed} removed samples "
        "per method.", "", "Mean error in cm over removed samples (95th percentile in brackets):", "",
        ev.markdown_table(results), "", "Fill time in ms per second of gap, unfilled, observed changed:", "",
        ev.timing_table(results)] + (["", "Skipped:"] + [f"- {m}" for m in results["skipped"]]) +
        ["", f"Run time {elapsed:.0f} s."])
    print(text)
    _write(args, results, text)
    return 0
