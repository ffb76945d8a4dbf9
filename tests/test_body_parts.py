"""Body parts for any marker set (core.body_parts): CMU41, Plug-in-Gait, nearest named marker."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_dir
from core.body_parts import PARTS, body_parts, plug_in_gait_part
from core.c3d_io import read_c3d
from core.gaps import find_gaps


def test_plug_in_gait_markers_and_segment_outputs():
    assert [plug_in_gait_part(l) for l in ("LASI", "RPSI", "LTIB", "RFRA", "RBAK", "HEDO", "LFEA", "RTOP")] == [
        "pelvis", "pelvis", "left_leg", "right_arm", "torso", "head", "left_leg", "right_leg"]
    assert plug_in_gait_part("LKneeAngles") is None and plug_in_gait_part("XYZO") is None


def test_names_first_then_the_nearest_named_marker_in_a_chain():
    labels = ["LELB", "INNER", "FURTHER", "FAR", "LASI"]
    frame = np.array([[0, 0, 1000], [0, 60, 1000], [0, 200, 1000], [0, 1000, 1000], [0, 0, 900]], float)
    positions = np.repeat(frame[None], 5, axis=0)
    positions[2:, 3] = np.nan  # seen in two frames only: still a median
    assert body_parts(labels, positions) == ["left_arm", "left_arm", "left_arm", "other", "pelvis"]
    assert body_parts(labels) == ["left_arm", "other", "other", "other", "pelvis"]
    with pytest.raises(ValueError, match="positions"):
        body_parts(labels, positions[:, :3])


def test_squat_gap_rows_get_body_parts():
    # The issue: 70 of 147 gap rows of squat.c3d were "other" with CMU41 names only.
    take = read_c3d(data_dir("real_gaps") / "squat.c3d")
    parts = body_parts(take.labels, take.positions)
    gaps = find_gaps(take.missing)
    assert len(gaps) == 147
    assert sum(parts[g.marker] == "other" for g in gaps) == 0
    assert set(parts) <= set(PARTS)
    assert parts[take.index("LIEL")] == "left_arm" and parts[take.index("RKNI")] == "right_leg"


def test_a_plug_in_gait_take_gets_its_markers_body_parts():
    take = read_c3d(data_dir("other_sets") / "plugin_gait_fullbody" / "PiG_Motion-FlatFoot-Full.c3d")
    parts = dict(zip(take.labels, body_parts(take.labels, take.positions)))
    markers = ["RFHD", "C7", "RBAK", "LASI", "RPSI", "LWRA", "RFIN", "LTHI", "LTIB", "RANK", "RHEE", "HEDO"]
    assert [parts[m] for m in markers] == ["head", "torso", "torso", "pelvis", "pelvis", "left_arm", "right_arm",
                                           "left_leg", "left_leg", "right_leg", "right_leg", "head"]


class Clusters:
    """Stands in for core.segments' model: only ``clusters`` is read."""

    def __init__(self, clusters):
        self.clusters = clusters


def test_learned_segments_name_the_rest():
    labels = ["LELB", "ARM2", "XA", "XB", "XC", "LONE"]
    segments = Clusters(((0, 1), (2, 3), (3, 4), (5, 6), (6, 7)))
    labels = ["LELB", "ARM2", "XA", "XB", "XC", "YA", "YB", "YC", "LONE"]
    assert body_parts(labels, segments=segments) == ["left_arm", "left_arm", "segment_1", "segment_1",
                                                     "segment_1", "segment_2", "segment_2", "segment_2", "other"]
    # A marker in clusters of two named parts takes the more common one (ties: alphabetical).
    labels = ["LELB", "LWRA", "RKNE", "M"]
    assert body_parts(labels, segments=Clusters(((0, 1, 3), (2, 3))))[3] == "left_arm"


def test_learned_segments_of_a_real_take():
    segments_module = pytest.importorskip("core.segments", reason="core.segments (branch core) not merged yet")
    take = read_c3d(data_dir("real_gaps") / "03_rolling.c3d")  # 68 markers, no known names
    parts = body_parts(take.labels, take.positions, segments=segments_module.find_segments(take))
    assert sum(p.startswith("segment_") for p in parts) > 34
