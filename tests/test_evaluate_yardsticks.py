"""evaluate's real-take yardsticks: real occlusion masks (--masks) and the gait_pig marker set (--gait)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from core import evaluation as ev
from core.c3d_io import read_c3d
from core.take import Take
from core import c3d_format as fmt
from tests.conftest import data_dir
from tests.test_evaluate import fake_methods, linear_take  # noqa: F401  (fixture)


def test_fit_mask_crops_and_tiles():
    mask = {"A": np.array([True, False, False])}
    assert ev.fit_mask(mask, 2)["A"].tolist() == [True, False]
    assert ev.fit_mask(mask, 7)["A"].tolist() == [True, False, False, True, False, False, True]


def test_mask_lands_exactly_on_the_masked_observed_samples():
    take = linear_take(frames=100)
    take.positions[5:8, take.index("LELB")] = np.nan  # missing in the take itself: never scored
    a, b = np.zeros(30, bool), np.zeros(30, bool)
    a[3:10] = True
    b[0:2] = True
    mask = {"LELB": a, "RKNE": b, "NOT_IN_TAKE": ~a}
    gapped, removed = ev.masked(take, mask)
    want = np.zeros(take.missing.shape, bool)
    for label, m in (("LELB", a), ("RKNE", b)):
        want[:, take.index(label)] = np.resize(m, 100)
    want &= ~take.missing
    assert np.array_equal(removed, want)
    assert np.array_equal(gapped.missing, want | take.missing)
    kept = ~gapped.missing
    assert np.array_equal(gapped.positions[kept], take.positions[kept])  # bit-identical elsewhere


def test_mask_scoring(fake_methods):  # noqa: F811
    takes = [linear_take(frames=130, rate=120.0, name=f"t{i}", seed=i) for i in range(2)]
    m = np.zeros(50, bool)
    m[10:20] = True
    masks = {"m.c3d": {"LWRA": m, "RANK": np.roll(m, 20)}}
    results = ev.evaluate_masks(takes, masks, ["linear", "offset5", "half"])
    cells = {c["method"]: c for c in results["cells"]}
    samples = sum(int(ev.masked(t, masks["m.c3d"])[1].sum()) for t in takes)
    assert samples == 2 * (3 * 10 + 2 * 10)  # LWRA 10-19, 60-69, 110-119; RANK 30-39, 80-89 (tiled)
    assert cells["linear"]["removed_samples"] == samples and cells["linear"]["mean_cm"] < 1e-9
    assert cells["offset5"]["mean_cm"] == pytest.approx(0.5) and cells["offset5"]["p95_cm"] == pytest.approx(0.5)
    assert cells["half"]["failures"] > 0 and cells["half"]["mean_cm"] < 1e-9
    assert all(c["changed_observed"] == 0 for c in results["cells"])
    # On the samples every method filled (half's first halves), the exact method scores 0 and offset5 0.5 cm.
    assert cells["linear"]["common_samples"] == cells["half"]["removed_samples"] - cells["half"]["failures"]
    assert cells["linear"]["common_mean_cm"] < 1e-9 and cells["offset5"]["common_mean_cm"] == pytest.approx(0.5)
    table = ev.mask_table(results)
    assert "| m | offset5 | 0.50 (0.5) | 0.50 (0.5) |" in table


def test_score_mask_of_the_truth_is_zero():
    take = linear_take(frames=60)
    removed = np.zeros(take.missing.shape, bool)
    removed[10:20, 3] = removed[30:33, 7] = True
    punched = take.with_positions(np.where(removed[..., None], np.nan, take.positions))
    errors, failures, changed = ev.score_mask(take, punched, removed, take.positions.copy())
    assert errors.size == 13 and not errors.any() and failures == 0 and changed == 0
    wrong = take.positions.copy()
    wrong[removed] += [0.0, 30.0, 40.0]
    wrong[31, 7] = np.nan
    errors, failures, changed = ev.score_mask(take, punched, removed, wrong)
    assert errors.size == 12 and np.allclose(errors, 50.0) and failures == 1


def test_gait_markers_exclude_model_outputs():
    labels = ["HEDO", "HEDA", "LCLO", "LFHD", "RFHD", "LKNE", "CentreOfMass", "LAJC", "LHipAngles"]
    assert ev.gait_markers(labels) == ["LFHD", "RFHD", "LKNE"]
    assert ev.gait_markers(labels, outputs=["LKNE"]) == ["LFHD", "RFHD"]
    assert ev.gait_markers(["HEDO", "LKNE"]) == []
    assert ev.majority_markers([["A", "B", "X"], ["A", "B"], ["B", "A", "Y"]]) == ["A", "B"]


def test_leave_one_subject_out_priors():
    takes = [linear_take(name=f"t{i}", seed=i) for i in range(4)]
    built = []
    priors, _ = ev.leave_one_out_priors(takes, lambda others: built.append([t.source_path for t in others]) or 0,
                                        subjects=["S1", "S1", "S2", "S3"])
    assert built[0] == built[1] == ["/nowhere/t2.c3d", "/nowhere/t3.c3d"]
    assert built[2] == ["/nowhere/t0.c3d", "/nowhere/t1.c3d", "/nowhere/t3.c3d"]


def test_gait_limb_scenarios_remove_the_named_markers():
    labels = list(dict.fromkeys(sum(ev.GAIT_LIMBS.values(), ())))
    take = linear_take(frames=200, rate=100.0)
    take = Take(labels=labels, positions=take.positions[:, :len(labels)], rate=100.0, source_path="/x/HC001A02.c3d")
    placements, _ = ev.make_placements([take], list(ev.GAIT_LIMBS), [0.5], 2, 0, groups=ev.GAIT_LIMBS)
    assert {p.scenario for p in placements} == set(ev.GAIT_LIMBS)
    for p in placements:
        assert [labels[m] for m in p.markers] == list(ev.GAIT_LIMBS[p.scenario]) and p.stop - p.start == 50
    with pytest.raises(ValueError, match="unknown scenario"):
        ev.make_placements([take], ["left_arm", "torso"], [0.5], 1, 0, groups=ev.GAIT_LIMBS)


def test_load_gait_real_folder():
    folder = data_dir("gait_pig")
    takes, subjects, skipped = ev.load_gait(folder)
    assert len(takes) == len(subjects) >= 10 and len(set(subjects)) >= 8
    path = folder / "HC002D25.c3d"
    full = read_c3d(path).labels
    c3d = fmt.parse(str(path))
    outputs = {n.strip() for g in ev.GAIT_OUTPUT_GROUPS for n in c3d.param("POINT", g).strings()}
    markers = set(takes[0].labels)
    assert not markers & set(full[:76]) and not markers & outputs
    assert markers >= set(sum(ev.GAIT_LIMBS.values(), ()))
    assert not any(t.n_frames == 300 or t.n_frames < 100 for t in takes)
    assert any("static trial, 300 frames" in s for s in skipped) and any("51 frames" in s for s in skipped)


def test_cli_masks_writes_json(tmp_path, capsys):
    from core.__main__ import main

    c3d41 = data_dir("c3d41")
    mask = data_dir("real_gaps") / "nick_freeform_001.c3d"
    out = tmp_path / "m.json"
    code = main(["evaluate", "--data", str(c3d41), "--masks", str(mask), "--quick", "--methods", "linear",
                 "--json", str(out)])
    assert code == 0
    results = json.loads(out.read_text())
    assert results["config"]["rate"] == 120.0 and results["cells"][0]["removed_samples"] > 0
    assert "| nick_freeform_001 | linear |" in capsys.readouterr().out


def test_cli_gait_quick_subset(tmp_path, capsys):
    from core.__main__ import main

    folder = data_dir("gait_pig")
    out = tmp_path / "g.json"
    code = main(["evaluate", "--gait", str(folder), "--quick", "--methods", "linear", "--scenarios", "left_leg",
                 "--lengths", "0.5", "--json", str(out)])
    assert code == 0
    results = json.loads(out.read_text())
    cell = results["cells"][0]
    assert (cell["scenario"], cell["placements"]) == ("left_leg", 2) and cell["removed_samples"] == 2 * 50 * 6
    assert any("static trial" in s for s in results["skipped"])
    assert "| left_leg | linear |" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--masks", "nosuch.c3d"], "nosuch.c3d: no such file"),
    (["--gait", "/nonexistent"], "/nonexistent: no such folder"),
    (["--gait", "--masks", "x.c3d"], "separate runs"),
])
def test_cli_yardstick_bad_input_is_one_line(argv, message, capsys, tmp_path):
    from core.__main__ import main

    # A results file of its own: a checkout's out/evaluation.json from an earlier run is refused first.
    assert main(["evaluate", *argv, "--json", str(tmp_path / "results.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
