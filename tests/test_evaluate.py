"""The evaluation harness (docs/design.md#evaluation-protocol): resampling, placements, scoring, leave-one-take-out, CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

from core import evaluation as ev
from core.fill import METHODS, EventFill, Method
from core.markerset import CMU41, SCENARIOS
from core.methods._support import empty_answer, event_gaps, rows
from core.take import Take


def linear_take(frames=300, rate=30.0, name="synthetic", seed=0) -> Take:
    """CMU41 markers moving on straight lines at constant speed (linear interpolation is exact)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / rate
    positions = rng.uniform(-1000, 1000, (1, 41, 3)) + rng.uniform(-300, 300, (1, 41, 3)) * t
    return Take(labels=list(CMU41), positions=positions, rate=rate, source_path=f"/nowhere/{name}.c3d")


def wavy_take(frames=400, rate=30.0, name="wavy", seed=1) -> Take:
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / rate
    base = rng.uniform(-1000, 1000, (1, 41, 3))
    positions = base + 200 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, (1, 41, 3)) * t + rng.uniform(0, 6, (1, 41, 3)))
    return Take(labels=list(CMU41), positions=positions, rate=rate, source_path=f"/nowhere/{name}.c3d")


def offset_linear(take, event, prior=None, **options):
    """Linear interpolation plus (3, 4, 0) mm: exactly 5 mm of error on linear motion."""
    out = empty_answer(event)
    for column, gap in event_gaps(event):
        before, after = take.positions[gap.start - 1, gap.marker], take.positions[gap.stop, gap.marker]
        f = np.arange(1, gap.length + 1)[:, None] / (gap.length + 1)
        out[rows(event, gap), column] = before + f * (after - before) + np.array([3.0, 4.0, 0.0])
    return EventFill(out, method="offset5")


def half_filler(take, event, prior=None, **options):
    """Fills only the first half of every gap (with the exact linear values)."""
    out = empty_answer(event)
    for column, gap in event_gaps(event):
        before, after = take.positions[gap.start - 1, gap.marker], take.positions[gap.stop, gap.marker]
        f = np.arange(1, gap.length + 1)[:, None] / (gap.length + 1)
        values = before + f * (after - before)
        values[gap.length // 2:] = np.nan
        out[rows(event, gap), column] = values
    return EventFill(out, method="half")


@pytest.fixture
def fake_methods(monkeypatch):
    monkeypatch.setitem(METHODS, "offset5", Method("offset5", offset_linear))
    monkeypatch.setitem(METHODS, "half", Method("half", half_filler))


def test_resample_integer_ratio_keeps_every_kth_sample():
    take = wavy_take(frames=120, rate=120.0)
    out = ev.resample(take, 30.0)
    assert out.rate == 30.0 and out.n_frames == 30
    assert np.array_equal(out.positions, take.positions[::4])
    assert "every 4th sample" in ev.resample_note(120.0, 30.0)


def test_resample_other_ratio_interpolates_linearly_and_keeps_nan():
    take = linear_take(frames=100, rate=100.0)
    take.positions[50, 3] = np.nan
    out = ev.resample(take, 30.0)
    times = np.arange(out.n_frames) / 30.0
    expected = linear_take(frames=100, rate=100.0).positions[0] + np.zeros((out.n_frames, 1, 1))
    speed = (take.positions[1] - take.positions[0]) * 100.0
    expected = expected + speed[None] * times[:, None, None]
    finite = np.isfinite(out.positions)
    assert np.allclose(out.positions[finite], expected[finite], atol=1e-9)
    # Output samples next to the missing input sample (t = 0.5 s) are missing, the rest present.
    near = np.abs(times - 0.5) < 0.01 + 1e-9
    assert np.isnan(out.positions[near, 3]).all()
    assert np.isfinite(out.positions[~near]).all()
    assert "linear interpolation" in ev.resample_note(100.0, 30.0)


def test_restrict_selects_by_name_and_refuses_missing_markers():
    take = linear_take()
    order = list(reversed(range(41)))
    shuffled = Take(labels=[CMU41[i] for i in order] + ["EXTRA"],
                    positions=np.concatenate([take.positions[:, order], take.positions[:, :1]], axis=1),
                    rate=take.rate, source_path=take.source_path)
    assert np.array_equal(ev.restrict(shuffled).positions, take.positions)
    with pytest.raises(Exception, match="lacks 1 of the 41 markers"):
        ev.restrict(Take(labels=list(CMU41[:40]), positions=take.positions[:, :40], rate=30.0))


def test_placements_respect_margins_and_observed_data():
    take = wavy_take(frames=600)
    # Real gaps: the placements must keep 0.5 s of observed data of their markers on each side.
    take.positions[100:130, take.index("LELB")] = np.nan
    take.positions[300:310, take.index("RKNE")] = np.nan
    placements, skipped = ev.make_placements([take], per_take=6, seed=3)
    assert not skipped
    margin = int(np.ceil(ev.MARGIN_SECONDS * take.rate))
    counts = {}
    for p in placements:
        assert p.stop - p.start == int(round(p.length * take.rate))
        assert p.start - margin >= 0 and p.stop + margin <= take.n_frames
        assert (~take.missing[p.start - margin:p.stop + margin, list(p.markers)]).all()
        if p.scenario != "single":
            assert [take.labels[m] for m in p.markers] == list(SCENARIOS[p.scenario])
        else:
            assert len(p.markers) == 1
        counts[(p.scenario, p.length)] = counts.get((p.scenario, p.length), 0) + 1
    assert set(counts) == {(s, l) for s in ev.SCENARIO_NAMES for l in ev.DEFAULT_LENGTHS}
    # Seeded: the same seed gives the same placements, another seed others.
    assert ev.make_placements([take], per_take=6, seed=3)[0] == placements
    assert ev.make_placements([take], per_take=6, seed=4)[0] != placements


def test_too_short_takes_are_skipped_with_a_message():
    placements, skipped = ev.make_placements([wavy_take(frames=55)], scenarios=["left_arm"], lengths=[0.5, 1.0])
    assert {p.length for p in placements} == {0.5}
    assert skipped == ["wavy (1.8 s): 1 s gaps skipped for every scenario (needs 2 s of observed data)"]


def test_errors_are_over_removed_samples_only(fake_methods):
    take = linear_take()
    take.positions[10:20, take.index("C7")] = np.nan  # a real gap elsewhere: never scored, never filled
    results = ev.evaluate([take], ["linear", "offset5", "half"],
                          ev.Protocol(scenarios=["single", "left_arm"], lengths=[0.5, 1.0], per_take=2, seed=0))
    cells = {(c["method"], c["scenario"], c["length"]): c for c in results["cells"]}
    for scenario, markers in (("single", 1), ("left_arm", 6)):
        for length in (0.5, 1.0):
            n = int(round(length * 30))
            samples = n * markers * 2
            exact, offset, half = (cells[(m, scenario, length)] for m in ("linear", "offset5", "half"))
            assert exact["removed_samples"] == offset["removed_samples"] == samples
            assert exact["mean_cm"] < 1e-9 and exact["failures"] == 0
            assert offset["mean_cm"] == pytest.approx(0.5) and offset["p95_cm"] == pytest.approx(0.5)
            assert half["failures"] == (n - n // 2) * markers * 2 and half["mean_cm"] < 1e-9
            assert exact["changed_observed"] == offset["changed_observed"] == 0
            assert exact["ms_per_gap_second"] > 0
    table = ev.markdown_table(results)
    assert "| left_arm | offset5 | 0.50 (0.5) | 0.50 (0.5) |" in table
    assert "⚠" in table  # the half filler's unfilled samples are flagged


def test_score_counts_changed_observed_samples():
    take = linear_take()
    placement = ev.Placement(0, "single", 0.5, 40, 55, (5,))
    punched, gaps = ev.punch(take, placement)
    assert len(gaps) == 1 and (gaps[0].start, gaps[0].stop, gaps[0].marker) == (40, 55, 5)
    positions = take.positions.copy()
    errors, failures, changed = ev.score(take, punched, placement, positions)
    assert errors.size == 15 and failures == 0 and changed == 0 and np.all(errors == 0)
    positions[3, 7, 0] += 1e-9  # an observed sample altered
    positions[45, 5] = np.nan  # a removed sample left unfilled
    errors, failures, changed = ev.score(take, punched, placement, positions)
    assert (errors.size, failures, changed) == (14, 1, 1)


def test_leave_one_out_prior_never_contains_the_tested_take(monkeypatch):
    takes = [linear_take(name=f"take{i}", seed=i) for i in range(3)]
    seen = []

    def spy(take, event, prior=None, **options):
        seen.append((take.source_path, prior))
        return offset_linear(take, event)

    monkeypatch.setitem(METHODS, "spy", Method("spy", spy))
    built = []

    def fake_build(others):
        built.append([t.source_path for t in others])
        return tuple(t.source_path for t in others)

    ev.evaluate(takes, ["spy", "linear"],
                ev.Protocol(scenarios=["single"], lengths=[0.5], per_take=2, prior_methods={"spy"}),
                build_prior=fake_build)
    assert len(built) == 3  # once per tested take, reused for all its placements
    assert len(seen) == 6
    for path, prior in seen:
        assert path not in prior and len(prior) == 2
    # Testing a subset: its priors still hold every other take, tested or not.
    built.clear(), seen.clear()
    results = ev.evaluate(takes, ["spy"],
                          ev.Protocol(scenarios=["single"], lengths=[0.5], per_take=2, prior_methods={"spy"},
                                      tested=[1]), build_prior=fake_build)
    assert built == [["/nowhere/take0.c3d", "/nowhere/take2.c3d"]]
    assert {path for path, _ in seen} == {"/nowhere/take1.c3d"}
    assert [t["tested"] for t in results["takes"]] == [False, True, False]


def test_leave_one_out_with_the_real_prior_builder(monkeypatch):
    prior_module = pytest.importorskip("core.prior")
    takes = [linear_take(name=f"take{i}", seed=i) for i in range(3)]
    seen = []

    def spy(take, event, prior=None, **options):
        seen.append((take.source_path, [s["path"] for s in prior.sources], prior.n_frames))
        return offset_linear(take, event)

    monkeypatch.setitem(METHODS, "spy", Method("spy", spy))
    ev.evaluate(takes, ["spy"],
                ev.Protocol(scenarios=["left_arm"], lengths=[1.0], per_take=1, prior_methods={"spy"}),
                build_prior=prior_module.build_prior)
    assert len(seen) == 3
    for path, sources, frames in seen:
        assert path not in sources and len(sources) == 2 and frames == 600


def test_real_subset(c3d41_dir):
    takes, skipped, notes = ev.load_takes(c3d41_dir, 30.0)
    assert len(takes) >= 2 and all(t.labels == list(CMU41) and t.rate == 30.0 for t in takes)
    assert notes == ["120 -> 30 Hz by keeping every 4th sample"]
    subset = [t for t in takes if t.duration > 5][:2]
    results = ev.evaluate(subset, ["linear"], ev.Protocol(scenarios=["single", "left_arm"], lengths=[0.5], per_take=2))
    for cell in results["cells"]:
        assert cell["failures"] == 0 and cell["changed_observed"] == 0
        assert cell["removed_samples"] == 2 * 2 * 15 * (1 if cell["scenario"] == "single" else 6)
        assert 0.05 < cell["mean_cm"] < 100  # real motion: neither exact nor absurd
    assert len(results["placements"]) == 8


def test_cli_writes_json_and_prints_the_table(c3d41_dir, tmp_path, capsys):
    from core.__main__ import main

    out = tmp_path / "eval.json"
    code = main(["evaluate", "--data", str(c3d41_dir), "--methods", "linear,spline", "--scenarios", "single",
                 "--lengths", "0.5", "--placements", "1", "--quick", "--json", str(out),
                 "--markdown", str(tmp_path / "eval.md")])
    assert code == 0
    text = capsys.readouterr().out
    assert "| single | linear |" in text and "| single | spline |" in text and "every 4th sample" in text
    results = json.loads(out.read_text())
    assert results["config"]["methods"] == ["linear", "spline"]
    assert sum(t["tested"] for t in results["takes"]) == 2
    assert len(results["takes"]) == len(list(c3d41_dir.glob("*.c3d")))
    assert (tmp_path / "eval.md").read_text().startswith("Evaluation")


def test_cli_unknown_method_is_a_one_line_error(c3d41_dir, tmp_path, capsys):
    from core.__main__ import main

    code = main(["evaluate", "--data", str(c3d41_dir), "--methods", "nosuch", "--quick",
                 "--json", str(tmp_path / "x.json")])
    assert code == 2
    assert "unknown fill method(s) nosuch" in capsys.readouterr().err


def test_placements_do_not_depend_on_the_other_takes():
    a, b = wavy_take(name="a", seed=1), wavy_take(name="b", seed=2)
    both, _ = ev.make_placements([a, b], scenarios=["single", "left_leg"], per_take=3, seed=7)
    alone, _ = ev.make_placements([b], scenarios=["single", "left_leg"], per_take=3, seed=7)
    strip = lambda ps: [(p.scenario, p.length, p.start, p.markers) for p in ps]  # noqa: E731
    assert strip(p for p in both if p.take == 1) == strip(alone)


def test_plausibility_measures_rigid_pair_deviation_and_filled_shares():
    from tests.test_segments import two_bodies

    take = two_bodies()
    positions = take.positions.copy()
    positions[100:110, 0] = np.nan  # interior, 0.1 s
    positions[:50, 7] = np.nan  # edge gap of the free marker
    gappy = take.with_positions(positions)
    filled_positions = positions.copy()
    filled_positions[100:110, 0] = take.positions[100:110, 0] + [20.0, 0.0, 0.0]  # 20 mm off
    filled = np.zeros(positions.shape[:2], dtype=bool)
    filled[100:110, 0] = True
    got = ev.plausibility(gappy, filled_positions, filled)
    assert 5.0 < got["p95_deviation_mm"] <= 20.0 + 1e-9
    assert got["short_interior_filled_percent"] == 100.0
    assert got["filled_percent"] == pytest.approx(100.0 * 10 / 60)
    assert ev.plausibility(gappy, take.positions, filled)["p95_deviation_mm"] < 1e-6


def test_protocol_keeps_its_sequences_immutable_and_checks_placements():
    protocol = ev.Protocol(scenarios=["single"], lengths=[0.5], tested=[2, 0])
    assert protocol.scenarios == ("single",) and protocol.lengths == (0.5,) and protocol.tested == (2, 0)
    with pytest.raises(ValueError, match="placements per take"):
        ev.Protocol(per_take=0)


def test_default_data_folders_sit_beside_the_checkout_whatever_the_working_directory(tmp_path, monkeypatch):
    """The defaults name folders beside the checkout, not the working directory; a missing one says so."""
    from pathlib import Path

    checkout = Path(ev.__file__).resolve().parents[2]
    monkeypatch.chdir(tmp_path)
    for default in (ev.DEFAULT_FOLDER, ev.REAL_GAPS_FOLDER, ev.GAIT_FOLDER, ev.MASK_FOLDER):
        expected = (checkout / str(default)).resolve()
        if expected.is_dir():
            assert ev.data_path(default) == expected
    with pytest.raises(OSError, match="no such folder .*beside the checkout; point --data at a folder"):
        ev.data_path(ev.BesideCheckout("../no-such-data-folder"))
    with pytest.raises(OSError, match=r"^no-such-folder: no such folder \(point --gait at"):
        ev.data_path("no-such-folder", "--gait")  # a folder the user names is taken from the working directory


def test_evaluate_from_another_working_directory_finds_the_default_data(c3d41_dir, tmp_path, monkeypatch, capsys):
    from pathlib import Path

    if ev.data_path(ev.DEFAULT_FOLDER) != Path(c3d41_dir).resolve():
        pytest.skip("the default data folder is not the one the tests use")
    monkeypatch.chdir(tmp_path)
    takes, skipped, notes = ev.load_takes(ev.DEFAULT_FOLDER, 30.0)
    assert len(takes) >= 2 and notes
