"""The CMU41 marker set tables against the paper (Table 1) and the evaluation protocol (docs/design.md#evaluation-protocol)."""
from core import markerset


def test_cmu41_has_41_unique_markers():
    assert len(markerset.CMU41) == 41
    assert len(set(markerset.CMU41)) == 41


def test_reliable_markers_are_table_1():
    # Table 1 of Baumann et al. 2011: the 20 markers with m~ = 1.
    table_1 = "LFHD RFHD LBHD RBHD C7 STRN LELB LWRA LWRB LFIN RELB RWRA RWRB RFIN LKNE LANK LHEE RKNE RANK RHEE"
    assert markerset.RELIABLE == set(table_1.split())


def test_body_parts_partition_the_marker_set():
    labels = [m for part in markerset.BODY_PARTS.values() for m in part]
    assert sorted(labels) == sorted(markerset.CMU41)
    assert markerset.body_part("LELB") == "left_arm"
    assert markerset.body_part("C7") == "torso"
    assert markerset.body_part("NOT_A_MARKER") is None


def test_scenarios_match_design():
    assert markerset.SCENARIOS["left_arm"] == ("LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN")
    assert markerset.SCENARIOS["left_leg"] == ("LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5")
    assert len(markerset.SCENARIOS["both_legs"]) == 14


def test_segments_use_known_markers_and_mirror():
    for part, labels in markerset.SEGMENTS.items():
        assert set(labels) <= set(markerset.CMU41), part
        assert len(labels) >= 3, part
    assert markerset.mirror_label("LELB") == "RELB"
    assert markerset.mirror_label("RFIN") == "LFIN"
    assert markerset.mirror_label("C7") == "C7"
    assert markerset.mirror_label("RBAC") == "RBAC"  # no LBAC in the set
