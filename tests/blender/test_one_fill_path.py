"""Fill This Gap, Fill Gaps and the per-row actions share one path: the same reading of the take
(the samples a file marks as calculated are kept as data), the same long job (cancellable), the
same writing and report."""
from __future__ import annotations

import bpy
import numpy as np
import pytest

from .conftest import _enable, data_file


@pytest.fixture
def calculated_file(tmp_path, addon):
    """squat.c3d with the first half of one inner gap filled and marked as calculated in the file
    (the add-on's MOCAP_GAPFILL group): its gap list row is partly filled by the file."""
    core = addon.core
    take = core.c3d_io.read_c3d(data_file("real_gaps", "squat.c3d"))
    gap = max((g for g in core.find_gaps(take.missing) if not g.is_edge), key=lambda g: g.length)
    half = gap.start + gap.length // 2
    positions = take.positions.copy()
    ends = positions[[gap.start - 1, gap.stop], gap.marker]
    steps = (np.arange(gap.start, half) - gap.start + 1) / (gap.length + 1)
    positions[gap.start:half, gap.marker] = ends[0] + steps[:, None] * (ends[1] - ends[0])  # a straight line
    marked = take.with_positions(positions)
    marked.filled = (core.take.FilledRange(take.labels[gap.marker], gap.start, half, "linear", float("nan")),)
    path = tmp_path / "calculated.c3d"
    core.c3d_io.write_c3d(marked, path)
    return path, gap, half


def _import(path):
    bpy.ops.wm.read_homefile(use_empty=True)
    _enable()
    assert bpy.ops.mocap_gapfill.import_c3d(filepath=str(path)) == {'FINISHED'}
    return bpy.context.scene.mocap_gapfill


def _row(settings, gap):
    index = next(k for k, g in enumerate(settings.gaps) if (g.marker_index, g.start, g.stop) ==
                 (gap.marker, gap.start, gap.stop))
    settings.is_refreshing = True
    settings.gap_index = index
    settings.is_refreshing = False
    return index


def _keys(addon, settings, marker):
    obj = addon.scene.take_data.markers(settings.take)[marker]
    out = []
    for axis in range(3):
        co, kind, _ = addon.scene.keys.read(addon.scene.anim_compat.find_fcurve(obj, "location", axis))
        out.append((co.copy(), kind.copy()))
    return out


def test_fill_this_gap_fills_what_fill_gaps_fills_on_a_file_with_calculated_samples(addon, calculated_file):
    path, gap, half = calculated_file
    settings = _import(path)
    index = _row(settings, gap)
    assert settings.gaps[index].status == 'PARTIAL'  # the file's half is filled, the rest missing
    before = addon.scene.take_data.read(settings.take)[0].positions[gap.start:half, gap.marker]
    assert np.isfinite(before).all()
    assert bpy.ops.mocap_gapfill.fill_gap(index=index, method='SPLINE') == {'FINISHED'}
    one_row = _keys(addon, settings, gap.marker)
    kept = addon.scene.take_data.read(settings.take)[0].positions[gap.start:half, gap.marker]
    np.testing.assert_array_equal(kept, before)  # the file's calculated samples stay as they were
    assert settings.gaps[_row(settings, gap)].status == 'FILLED'

    settings = _import(path)
    _row(settings, gap)
    assert bpy.ops.mocap_gapfill.fill_gaps(method='SPLINE', scope='SELECTED_GAP') == {'FINISHED'}
    scoped = _keys(addon, settings, gap.marker)
    for (co_a, kind_a), (co_b, kind_b) in zip(one_row, scoped):
        np.testing.assert_array_equal(co_a, co_b)
        np.testing.assert_array_equal(kind_a, kind_b)


def test_fill_this_gap_runs_as_a_cancellable_job(addon, calculated_file, monkeypatch):
    """Esc (or Cancel) sets the job's ``cancelled``; here it is set before the fill's first step:
    core stops there, nothing is written, and the row says why."""
    path, gap, _ = calculated_file
    settings = _import(path)
    fill_ops = addon.operators.fill
    assert issubclass(addon.operators.navigate.MOCAP_GAPFILL_OT_fill_gap, fill_ops.FillJobMixin)
    real_job = fill_ops.FillPlan.job
    jobs = []

    def cancelled_job(plan):
        job = real_job(plan)
        job.cancelled = True
        jobs.append(job)
        return job

    monkeypatch.setattr(fill_ops.FillPlan, "job", cancelled_job)
    index = _row(settings, gap)
    before = _keys(addon, settings, gap.marker)
    assert bpy.ops.mocap_gapfill.fill_gap(index=index, method='SPLINE') == {'FINISHED'}
    assert len(jobs) == 1 and {r.reason for r in jobs[0].result.reports} == {"cancelled"}
    for (co_a, kind_a), (co_b, kind_b) in zip(before, _keys(addon, settings, gap.marker)):
        np.testing.assert_array_equal(co_a, co_b)
        np.testing.assert_array_equal(kind_a, kind_b)
    row = settings.gaps[_row(settings, gap)]
    assert row.status == 'PARTIAL' and row.reason == "cancelled"
    assert settings.take[addon.scene.take_data.LAST_FILL]["cancelled"]
