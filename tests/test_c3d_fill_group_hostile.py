"""The MOCAP_GAPFILL group is a hint, the residual words decide what was measured: a present sample
with a word > 0 is never generated, whatever the group claims; a group whose rows are all invalid
does not turn calculated samples (word 0) into measured ones; confidences outside [0, 1] are
clipped with a note. Removing the generated samples (Remove Fill) can then never remove a measured one."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import data_dir
from core import c3d_format as fmt
from core import read_c3d, write_c3d
from core.benchmarks.io import _rewrite_parameters
from core.c3d_io import FILL_GROUP
from core.take import FilledRange


def _words(path) -> np.ndarray:
    return fmt.parse(path).raw_points()[..., 3]


def _with_rows(source, out, rows, methods=("linear",)):
    """A copy of ``source`` whose MOCAP_GAPFILL group holds ``rows`` (point, start, stop, method,
    confidence) as they are, however wrong."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 5)

    def edit(groups):
        groups.pop(FILL_GROUP, None)
        used = {g.id for g in groups.values()}
        group = fmt.Group(next(i for i in range(1, 128) if i not in used), FILL_GROUP)
        group.params["METHODS"] = fmt.char_param("METHODS", list(methods))
        group.params["METHODS"].dims = (group.params["METHODS"].dims[0], len(methods))
        group.params["RANGES"] = fmt.Parameter("RANGES", fmt.FLOAT, (5, len(rows)), rows.astype("<f4").tobytes())
        groups[FILL_GROUP] = group

    _rewrite_parameters(str(source), str(out), edit)
    return out


def _filled_file(tmp_path):
    """02_01 (measured words > 0) with a linear fill of a cut gap: (path, the samples filled)."""
    take = read_c3d(data_dir("c3d41") / "02_01.c3d")
    ranges = tuple(FilledRange(take.labels[k], 100, 160, "linear", 0.8) for k in (3, 10, 20))
    path = tmp_path / "filled.c3d"
    write_c3d(take.with_positions(take.positions, filled=ranges), path)
    words = _words(path)
    generated = (words == 0) & ~read_c3d(path).missing
    assert generated[100:160, [3, 10, 20]].all()
    return path, generated


def test_rows_claiming_measured_samples_do_not_make_them_generated(tmp_path):
    source = data_dir("c3d41") / "02_01.c3d"
    take = read_c3d(source)
    rows = [[k, 0, take.n_frames, 0, 0.9] for k in range(take.n_markers)]  # every sample "filled"
    path = _with_rows(source, tmp_path / "claims.c3d", rows)
    notes: list[str] = []
    back = read_c3d(path, notes=notes)
    words = _words(path)
    assert (words > 0).sum() > 10_000
    assert not back.generated[words > 0].any()
    np.testing.assert_array_equal(back.generated, (words == 0) & ~back.missing)
    assert len(notes) == 1 and notes[0].startswith(f"{path}: {FILL_GROUP}") and "\n" not in notes[0]


def test_all_rows_invalid_leave_the_calculated_samples_generated(tmp_path):
    path, generated = _filled_file(tmp_path)
    n = read_c3d(path).n_frames
    rows = [[99, 0, 10, 0, 0.5], [-1, 0, 10, 0, 0.5], [0, 50, 10, 0, 0.5], [0, 0, n + 5, 0, 0.5],
            [math.nan, 0, 10, 0, 0.5], [1.5, 0, 10, 0, 0.5], [0, math.inf, 10, 0, 0.5]]
    hostile = _with_rows(path, tmp_path / "invalid.c3d", rows)
    notes: list[str] = []
    back = read_c3d(hostile, notes=notes)
    np.testing.assert_array_equal(back.generated, generated)
    assert any(f"{len(rows)} range(s) that do not fit" in note for note in notes)


def test_a_group_of_the_wrong_type_leaves_the_residuals_in_charge(tmp_path):
    path, generated = _filled_file(tmp_path)

    def edit(groups):
        group = groups[FILL_GROUP]
        group.params["RANGES"] = fmt.int_param("RANGES", [1, 2, 3])

    hostile = tmp_path / "wrong_type.c3d"
    _rewrite_parameters(str(path), str(hostile), edit)
    notes: list[str] = []
    np.testing.assert_array_equal(read_c3d(hostile, notes=notes).generated, generated)
    assert notes and "RANGES is not a float" in notes[0]


def test_invalid_rows_are_ignored_one_by_one(tmp_path):
    path, generated = _filled_file(tmp_path)
    rows = [[3, 100, 160, 0, 0.7], [99, 0, 10, 0, 0.5], [10, 100, 160, 0, 0.6]]
    back = read_c3d(_with_rows(path, tmp_path / "mixed.c3d", rows))
    described = {(r.marker, r.start, r.stop): r.confidence for r in back.filled if r.method == "linear"}
    labels = back.labels
    assert described == {(labels[3], 100, 160): pytest.approx(0.7), (labels[10], 100, 160): pytest.approx(0.6)}
    np.testing.assert_array_equal(back.generated, generated)


def test_confidences_outside_zero_one_are_clipped_with_a_note(tmp_path):
    path, _ = _filled_file(tmp_path)
    rows = [[3, 100, 160, 0, 5.0], [10, 100, 160, 0, -1.0], [20, 100, 160, 0, math.nan]]
    notes: list[str] = []
    back = read_c3d(_with_rows(path, tmp_path / "confidence.c3d", rows), notes=notes)
    by_marker = {r.marker: r.confidence for r in back.filled if r.method == "linear"}
    labels = back.labels
    assert by_marker[labels[3]] == 1.0 and by_marker[labels[10]] == 0.0 and math.isnan(by_marker[labels[20]])
    assert all(0 <= r.confidence <= 1 for r in back.filled if not math.isnan(r.confidence))
    assert any("2 confidence(s) outside [0, 1] clipped" in note for note in notes)


def test_a_range_over_measured_samples_keeps_only_its_calculated_part(tmp_path):
    path, generated = _filled_file(tmp_path)
    back = read_c3d(_with_rows(path, tmp_path / "wide.c3d", [[3, 0, 300, 0, 0.9]]))
    mine = [r for r in back.filled if r.method == "linear"]
    assert [(r.start, r.stop) for r in mine] == [(100, 160)]
    np.testing.assert_array_equal(back.generated, generated)


def test_files_without_measured_words_still_take_the_groups_ranges(tmp_path):
    """135_02 stores word 0 everywhere: the group says which samples were filled, on word-0 samples."""
    source = data_dir("c3d41") / "135_02.c3d"
    path = _with_rows(source, tmp_path / "zeros.c3d", [[2, 10, 20, 0, 0.5], [2, 30, 20, 0, 0.5]])
    back = read_c3d(path)
    assert [(r.marker, r.start, r.stop) for r in back.filled] == [(back.labels[2], 10, 20)]


@pytest.mark.parametrize("case", ["claims", "invalid", "confidence"])
def test_removing_the_fill_never_removes_a_measured_sample(tmp_path, case):
    """Core's Remove Fill: the generated samples set missing and written back. Every sample the
    file measured (word > 0) is still there, with its word, after the hostile group."""
    path, _ = _filled_file(tmp_path)
    take = read_c3d(path)
    rows = {"claims": [[k, 0, take.n_frames, 0, 0.9] for k in range(take.n_markers)],
            "invalid": [[99, 0, 10, 0, 0.5]] * 4, "confidence": [[3, 0, take.n_frames, 0, 5.0]]}[case]
    hostile = _with_rows(path, tmp_path / f"{case}.c3d", rows)
    back = read_c3d(hostile)
    positions = back.positions.copy()
    positions[back.generated] = np.nan
    out = tmp_path / f"removed_{case}.c3d"
    write_c3d(back.with_positions(positions, filled=()), out)
    before, after = _words(hostile), _words(out)
    measured = before > 0
    assert (after[measured] == before[measured]).all()
    assert not read_c3d(out).generated.any() and (after[before == 0] == -1).all()


def test_info_prints_the_note_in_one_line(tmp_path, capsys):
    from core.__main__ import main

    path, _ = _filled_file(tmp_path)
    hostile = _with_rows(path, tmp_path / "info.c3d", [[99, 0, 10, 0, 0.5], [3, 100, 160, 0, 7.0]])
    assert main(["info", str(hostile)]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and str(hostile) in notes[0] and "1 range(s) that do not fit" in notes[0]
    assert "1 confidence(s) outside [0, 1] clipped" in notes[0]


def test_fill_reports_the_note_and_keeps_measured_words(tmp_path, capsys):
    import json

    from core.__main__ import main

    path, _ = _filled_file(tmp_path)
    take = read_c3d(path)
    hostile = _with_rows(path, tmp_path / "fill.c3d", [[k, 0, take.n_frames, 0, 0.9] for k in range(take.n_markers)])
    out, report = tmp_path / "out.c3d", tmp_path / "out.json"
    assert main(["fill", str(hostile), "-o", str(out), "--method", "linear", "--report", str(report)]) == 0
    assert any(line.startswith(f"note: {hostile}: {FILL_GROUP}") for line in capsys.readouterr().err.splitlines())
    assert any(FILL_GROUP in note for note in json.loads(report.read_text())["notes"])
    before, after = _words(hostile), _words(out)
    assert (after[before > 0] == before[before > 0]).all()  # no measured sample was marked as filled
