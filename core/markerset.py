"""The 41-marker CMU / HDM05 Vicon marker set: reliable markers (Baumann et al. 2011, Table 1),
body parts and rigid segments."""
from __future__ import annotations

CMU41: tuple[str, ...] = (
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAC",
    "LSHO", "LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN",
    "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN",
    "LFWT", "RFWT", "LBWT", "RBWT",
    "LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5",
    "RTHI", "RKNE", "RSHN", "RANK", "RHEE", "RTOE", "RMT5",
)

# Table 1 of the paper: markers whose placement is well defined enough for the kNN search (m~ = 1).
RELIABLE: frozenset[str] = frozenset({
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "STRN",
    "LELB", "LWRA", "LWRB", "LFIN", "RELB", "RWRA", "RWRB", "RFIN",
    "LKNE", "LANK", "LHEE", "RKNE", "RANK", "RHEE",
})

BODY_PARTS: dict[str, tuple[str, ...]] = {
    "head": ("LFHD", "RFHD", "LBHD", "RBHD"),
    "torso": ("C7", "T10", "CLAV", "STRN", "RBAC", "LSHO", "RSHO"),
    "pelvis": ("LFWT", "RFWT", "LBWT", "RBWT"),
    "left_arm": ("LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN"),
    "right_arm": ("RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN"),
    "left_leg": ("LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5"),
    "right_leg": ("RTHI", "RKNE", "RSHN", "RANK", "RHEE", "RTOE", "RMT5"),
}

# Named segments: markers on one bone (joint markers shared by both bones); read only by
# ``core.segments``, as hints for the segment model it learns from each take.
SEGMENTS: dict[str, tuple[str, ...]] = {
    "head": ("LFHD", "RFHD", "LBHD", "RBHD"),
    "thorax": ("C7", "T10", "CLAV", "STRN", "RBAC"),
    "pelvis": ("LFWT", "RFWT", "LBWT", "RBWT"),
    "left_upper_arm": ("LSHO", "LUPA", "LELB"),
    "left_forearm": ("LELB", "LFRM", "LWRA", "LWRB"),
    "left_hand": ("LWRA", "LWRB", "LFIN"),
    "right_upper_arm": ("RSHO", "RUPA", "RELB"),
    "right_forearm": ("RELB", "RFRM", "RWRA", "RWRB"),
    "right_hand": ("RWRA", "RWRB", "RFIN"),
    "left_thigh": ("LFWT", "LBWT", "LTHI", "LKNE"),
    "left_shank": ("LKNE", "LSHN", "LANK"),
    "left_foot": ("LANK", "LHEE", "LTOE", "LMT5"),
    "right_thigh": ("RFWT", "RBWT", "RTHI", "RKNE"),
    "right_shank": ("RKNE", "RSHN", "RANK"),
    "right_foot": ("RANK", "RHEE", "RTOE", "RMT5"),
}

# Evaluation scenarios (docs/design.md#evaluation-protocol) (``single`` picks one marker per placement).
SCENARIOS: dict[str, tuple[str, ...]] = {
    "left_arm": BODY_PARTS["left_arm"],
    "right_arm": BODY_PARTS["right_arm"],
    "both_arms": BODY_PARTS["left_arm"] + BODY_PARTS["right_arm"],
    "left_leg": BODY_PARTS["left_leg"],
    "right_leg": BODY_PARTS["right_leg"],
    "both_legs": BODY_PARTS["left_leg"] + BODY_PARTS["right_leg"],
}


def body_part(label: str) -> str | None:
    """The body part a CMU41 label belongs to, or None for labels outside the marker set."""
    for part, labels in BODY_PARTS.items():
        if label in labels:
            return part
    return None


def mirror_label(label: str) -> str:
    """The left/right counterpart of a CMU41 label (``LELB`` <-> ``RELB``); others unchanged."""
    if label in CMU41 and label[0] in "LR":
        other = ("R" if label[0] == "L" else "L") + label[1:]
        if other in CMU41:
            return other
    return label

