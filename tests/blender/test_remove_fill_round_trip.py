"""Fill Gaps then Remove Fill gives back the take exactly as imported: every sample's position and
key type, the samples the file itself marked as calculated (GENERATED keys on import) included.
Remove Fill removes this session's fills; a file's own fill goes only when its gap list row is
removed explicitly."""
from __future__ import annotations

import numpy as np
import pytest

from core import read_c3d, write_c3d
from core.take import FilledRange, Take
from .conftest import data_file

N_FRAMES, N_MARKERS = 240, 6


@pytest.fixture
def synthetic_file(tmp_path):
    """Smooth marker paths with gaps, some samples of them calculated by "another tool" (the file's
    MOCAP_GAPFILL ranges, residual 0): a calculated run before a missing run in the same gap, a
    wholly calculated gap, and a plain gap."""
    t = np.arange(N_FRAMES) / 100.0
    positions = np.empty((N_FRAMES, N_MARKERS, 3))
    for m in range(N_MARKERS):
        positions[:, m] = np.column_stack((100 * np.sin(t + m), 80 * np.cos(1.3 * t + m), 900 + 10 * m + 5 * t))
    truth = positions.copy()
    for m, start, stop in ((0, 60, 100), (1, 130, 150), (2, 30, 70), (3, 170, 200)):
        positions[start:stop, m] = np.nan
    filled = (FilledRange("M0", 60, 75, "spline", 0.9), FilledRange("M1", 130, 150, "", float("nan")),
              FilledRange("M3", 180, 190, "pattern", 0.7))
    for r in filled:  # the other tool's values: near the true path
        m = int(r.marker[1:])
        positions[r.start:r.stop, m] = truth[r.start:r.stop, m] + 2.0
    take = Take(labels=[f"M{m}" for m in range(N_MARKERS)], positions=positions, rate=100.0,
                original_labels=[f"M{m}" for m in range(N_MARKERS)], filled=filled)
    path = tmp_path / "calculated.c3d"
    write_c3d(take, path)
    assert read_c3d(path).generated.sum() == 45
    return path


def _state(root):
    """Every marker's x/y/z keys: (frame, value) and type, as arrays."""
    from mocap_gapfill.scene import anim_compat, keys, take_data

    out = []
    for obj in take_data.markers(root):
        for axis in range(3):
            co, kind, _ = keys.read(anim_compat.find_fcurve(obj, "location", axis))
            out.append((co.copy(), kind.copy()))
    return out


def _assert_same(before, after):
    assert len(before) == len(after)
    for n, ((co0, kind0), (co1, kind1)) in enumerate(zip(before, after)):
        np.testing.assert_array_equal(co1, co0, err_msg=f"marker {n // 3} axis {n % 3}: keys differ")
        np.testing.assert_array_equal(kind1, kind0, err_msg=f"marker {n // 3} axis {n % 3}: key types differ")


def _import_fill_remove(path, method, rounds=1, old_records=False):
    import bpy

    from mocap_gapfill.scene import take_data

    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    root = take_data.active_root(bpy.context)
    file_take = read_c3d(path)
    imported, generated = take_data.read(root)
    np.testing.assert_array_equal(generated, file_take.generated)  # the file's calculated samples: GENERATED
    before = _state(root)
    if old_records:  # as imported before the records said which samples the file calculated
        root[take_data.FILLS] = {k: {n: v for n, v in r.items() if n != "runs"}
                                 for k, r in take_data.fill_records(root).items()}
    for _ in range(rounds):
        _fill_remove(root, method, file_take, imported, generated, before)
    return root


def _fill_remove(root, method, file_take, imported, generated, before):
    import bpy

    from mocap_gapfill.scene import take_data

    bpy.ops.mocap_gapfill.fill_gaps(method=method)
    filled, _ = take_data.read(root)
    assert filled.missing.sum() < imported.missing.sum()  # the fill did fill something
    assert bpy.ops.mocap_gapfill.remove_fill(scope='ALL') == {'FINISHED'}
    after, generated_after = take_data.read(root)
    lost = ~imported.missing & after.missing
    assert not lost.any(), (f"{lost.sum()} samples lost ({(lost & ~file_take.generated).sum()} measured, "
                            f"{(lost & file_take.generated).sum()} calculated by the file)")
    np.testing.assert_array_equal(generated_after, generated)
    np.testing.assert_array_equal(after.positions, imported.positions)
    _assert_same(before, _state(root))


def test_fill_then_remove_fill_gives_back_the_imported_synthetic_take(scene, synthetic_file):
    import bpy

    from mocap_gapfill.scene import take_data

    # twice on the same take: the second fill and its removal round-trip too
    root = _import_fill_remove(synthetic_file, 'LINEAR', rounds=2)
    assert not bpy.ops.mocap_gapfill.remove_fill.poll()  # nothing of this session is left to remove
    # the file's own fill goes only when its row is removed explicitly (and only that row's)
    settings = bpy.context.scene.mocap_gapfill
    row = next(k for k, g in enumerate(settings.gaps) if g.marker_index == 1 and g.status != 'UNFILLED')
    assert bpy.ops.mocap_gapfill.remove_gap_fill(index=row) == {'FINISHED'}
    take, generated = take_data.read(root)
    assert take.missing[130:150, 1].all() and generated.sum() == 25


def test_fill_then_remove_fill_round_trips_a_take_imported_with_older_records(scene, synthetic_file):
    _import_fill_remove(synthetic_file, 'LINEAR', rounds=2, old_records=True)


def test_fill_then_remove_fill_gives_back_the_imported_real_take(scene):
    # the loss does not depend on the method: linear keeps the test fast
    _import_fill_remove(data_file("real_gaps", "03_rolling.c3d"), 'LINEAR')
