"""Import of a file whose MOCAP_GAPFILL group lies: only samples with residual 0 get GENERATED keys,
so removing the file's fills deletes no key of a measured sample (residual > 0), and the calculated
samples of a file whose rows are all invalid are still removable (row by row: Remove Fill itself
keeps the fills a file came with)."""
from __future__ import annotations

import numpy as np
import pytest

from core import c3d_format as fmt
from core import read_c3d, write_c3d
from core.benchmarks.io import _rewrite_parameters
from core.c3d_io import FILL_GROUP
from core.take import FilledRange
from .conftest import data_file


def _with_rows(source, out, rows):
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 5)

    def edit(groups):
        group = groups[FILL_GROUP]
        group.params["RANGES"] = fmt.Parameter("RANGES", fmt.FLOAT, (5, len(rows)), rows.astype("<f4").tobytes())

    _rewrite_parameters(str(source), str(out), edit)
    return out


@pytest.fixture
def filled_file(tmp_path):
    take = read_c3d(data_file("c3d41", "02_01.c3d"))
    ranges = tuple(FilledRange(take.labels[k], 100, 160, "linear", 0.8) for k in (3, 10, 20))
    path = tmp_path / "filled.c3d"
    write_c3d(take.with_positions(take.positions, filled=ranges), path)
    return path


def _keys_after_remove_fill(path):
    import bpy

    from mocap_gapfill.scene import take_data

    bpy.ops.mocap_gapfill.import_c3d(filepath=str(path))
    root = take_data.active_root(bpy.context)
    _, generated = take_data.read(root)
    assert not bpy.ops.mocap_gapfill.remove_fill.poll()  # no fill of this session: the file's are kept
    rows = bpy.context.scene.mocap_gapfill.gaps
    for _ in range(len(rows)):  # each filled row explicitly (the list is rebuilt after each)
        index = next((k for k, row in enumerate(rows) if row.status != 'UNFILLED'), None)
        if index is None:
            break
        assert bpy.ops.mocap_gapfill.remove_gap_fill(index=index) == {'FINISHED'}
    after, _ = take_data.read(root)
    return generated, ~after.missing


@pytest.mark.parametrize("case", ["claims", "invalid", "confidence"])
def test_remove_fill_after_a_hostile_group_keeps_every_measured_key(scene, tmp_path, filled_file, case):
    n_frames, n_markers = read_c3d(filled_file).positions.shape[:2]
    rows = {"claims": [[k, 0, n_frames, 0, 0.9] for k in range(n_markers)],
            "invalid": [[99, 0, 10, 0, 0.5], [0, 50, 10, 0, 0.5]],
            "confidence": [[3, 0, n_frames, 0, 5.0], [10, 100, 160, 0, -1.0]]}[case]
    path = _with_rows(filled_file, tmp_path / f"{case}.c3d", rows)
    words = fmt.parse(path).raw_points()[..., 3]
    present = ~read_c3d(path).missing
    measured, calculated = present & (words > 0), present & (words == 0)
    assert measured.sum() > 10_000 and calculated[100:160, [3, 10, 20]].all()
    generated, kept = _keys_after_remove_fill(path)
    np.testing.assert_array_equal(generated, calculated)  # GENERATED keys exactly on the residual-0 samples
    assert kept[measured].all()  # removing the file's fills deleted no measured key
    assert not kept[calculated].any()  # and removed every calculated one
