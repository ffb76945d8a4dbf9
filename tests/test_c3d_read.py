"""read_c3d against ezc3d 1.7.2 (an independent C++ reader) on every real file, and the quirks the
data README lists."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_dir, data_files
from core import C3DError, read_c3d

ezc3d = pytest.importorskip("ezc3d")

REAL = data_files("c3d41") + data_files("real_gaps") + data_files("gait_pig") + data_files("other_sets")
FORMATS = data_files("formats")
# Files where ezc3d 1.7.2 is the one that is wrong or refuses (checked by hand):
#  - MIPS/SGI byte order: ezc3d raises "MIPS processor type not supported";
#  - badParameterOffset, mocap36: ezc3d raises "Parameter type unrecognized";
#  - 561xxa01_anonym: no ANALOG:RATE, ezc3d ignores the 18 analog words per frame and misreads
#    every frame after the first (its frame 2 is all zeros); ours continues the motion smoothly.
EZC3D_DIFFERS = {"sgi_int.c3d", "sgi_real.c3d", "badParameterOffset.c3d", "mocap36.c3d", "561xxa01_anonym.C3D"}


def _ezc3d_view(path):
    """ezc3d's points as (frames, points, 3), its missing mask (NaN or all-zero) and labels."""
    c = ezc3d.c3d(str(path))
    xyz = np.moveaxis(c["data"]["points"][:3], (0, 1, 2), (2, 1, 0))
    missing = np.isnan(xyz).any(axis=2) | (xyz == 0).all(axis=2)
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"]) if "LABELS" in c["parameters"]["POINT"] else []
    k = 2
    while f"LABELS{k}" in c["parameters"]["POINT"]:
        labels += list(c["parameters"]["POINT"][f"LABELS{k}"]["value"])
        k += 1
    return c, xyz, missing, labels


def _compare_with_ezc3d(path):
    take = read_c3d(path)
    c, xyz, missing, labels = _ezc3d_view(path)
    assert take.positions.shape == xyz.shape
    assert take.original_labels == [s.strip() for s in labels[:take.n_markers]]
    np.testing.assert_array_equal(take.missing, missing)
    units = list(c["parameters"]["POINT"].get("UNITS", {}).get("value", [])) or ["mm"]
    units = units[0].strip().lower()
    factor = {"mm": 1.0, "cm": 10.0, "m": 1000.0}.get(units, 1.0)
    np.testing.assert_allclose(take.positions[~missing], xyz[~missing] * factor, rtol=1e-6, atol=1e-4)
    assert take.rate == pytest.approx(c["header"]["points"]["frame_rate"])
    assert take.first_frame == c["header"]["points"]["first_frame"] + 1  # ezc3d counts from 0
    return take


@pytest.mark.parametrize("path", REAL, ids=lambda p: p.name)
def test_real_files_match_ezc3d(path):
    take = _compare_with_ezc3d(path)
    assert take.units in ("mm", "cm", "m") and take.rate > 0
    assert take.source_path and take.source_path.endswith(path.name)


def test_real_data_present():
    """Properties, not counts (the data grows): each folder holds takes, every c3d41 take has the 41
    markers of the paper's set, and every real_gaps take has gaps."""
    from core.markerset import CMU41

    for folder in ("c3d41", "real_gaps"):
        data_dir(folder)
        assert data_files(folder), f"no C3D files in ../shared/data/{folder}"
    for path in data_files("c3d41"):
        assert set(CMU41) <= set(read_c3d(path).labels), path.name
    for path in data_files("real_gaps"):
        assert read_c3d(path).missing.any(), path.name


@pytest.mark.parametrize("path", [p for p in FORMATS if p.name not in EZC3D_DIFFERS], ids=lambda p: p.name)
def test_formats_match_ezc3d(path):
    _compare_with_ezc3d(path)


def _plausible(take):
    observed = take.positions[~take.missing]
    assert np.isfinite(observed).all()
    if observed.size:
        assert np.abs(observed).max() < 1e5  # within 100 m of the origin
        # trajectories move continuously: median per-frame step below 5 % of the capture volume
        steps = np.abs(np.diff(take.positions, axis=0))
        spread = np.nanmax(observed, axis=0) - np.nanmin(observed, axis=0)
        if np.isfinite(steps).any() and take.n_frames > 2:
            assert np.nanmedian(steps) < 0.05 * spread.max() + 1e-9
    assert len(take.labels) == take.n_markers == len(set(take.labels))
    assert take.rate > 0 and take.n_frames >= 1


@pytest.mark.parametrize("path", FORMATS, ids=lambda p: p.name)
def test_every_format_file_loads_plausibly_or_refuses(path):
    data_dir("formats")
    try:
        take = read_c3d(path)
    except C3DError as error:
        message = str(error)
        assert str(path) in message and "\n" not in message
        return
    _plausible(take)


def test_byte_orders_agree():
    """Intel, DEC and SGI copies of the same recording read identically (integer and float)."""
    folder = data_dir("formats") / "c3d_org" / "Sample02"
    for kind in ("int", "real"):
        pc, dec, sgi = (read_c3d(folder / f"{cpu}_{kind}.c3d") for cpu in ("pc", "dec", "sgi"))
        # SGI is a byte-swapped copy of the PC file: identical values
        assert sgi.labels == pc.labels
        np.testing.assert_array_equal(sgi.positions, pc.positions)
        # the DEC copy was re-digitised: same markers and gaps, values within one integer step
        assert dec.labels == pc.labels
        np.testing.assert_array_equal(dec.missing, pc.missing)
        np.testing.assert_allclose(dec.positions, pc.positions, equal_nan=True, atol=0.29)
    # integer and float storage of the same data agree within the integer scale
    pc_int, pc_real = read_c3d(folder / "pc_int.c3d"), read_c3d(folder / "pc_real.c3d")
    both = ~pc_int.missing & ~pc_real.missing
    assert np.abs(pc_int.positions[both] - pc_real.positions[both]).max() < 0.3


def test_quirks_of_the_c3d41_set():
    folder = data_dir("c3d41")
    take = read_c3d(folder / "01_01.c3d")
    assert "RBAC" in take.labels and "RBAC-1" in take.labels
    rbac = take.missing[:, take.index("RBAC")]
    runs = np.flatnonzero(np.diff(np.r_[0, rbac.astype(int), 0]))
    assert len(runs) == 2 and runs[1] - runs[0] == 30  # one real 30-frame gap
    hdm = read_c3d(folder / "HDM_bd_05-01_01_120.c3d")
    virtual = [label for label, flag in zip(hdm.labels, hdm.unlabelled) if flag]
    assert virtual == ["*0", "*1", "*2"]
    assert not any(":" in label for label in hdm.labels)
    assert any(":" in label for label in read_c3d(folder / "135_02.c3d").original_labels)
    # first frames from the header (1-based, as in the file)
    assert take.first_frame == 40


def test_all_zero_and_negative_residual_are_missing():
    """squat.c3d marks some gaps by residual -1 and others only by x = y = z = 0."""
    path = data_dir("real_gaps") / "squat.c3d"
    c = ezc3d.c3d(str(path))
    residual_missing = (c["data"]["meta_points"]["residuals"][0] < 0).T
    take = read_c3d(path)
    assert take.missing[residual_missing].all()
    assert take.missing.sum() >= residual_missing.sum()


@pytest.mark.parametrize("bad", ["", "nope.c3d"])
def test_missing_and_odd_paths(tmp_path, bad):
    target = tmp_path / bad if bad else tmp_path
    with pytest.raises(C3DError) as info:
        read_c3d(target)
    assert str(target) in str(info.value)
