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
