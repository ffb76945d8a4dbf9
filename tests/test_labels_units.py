"""Label edge cases (prefixes, unlabelled points, duplicates, more than 255 points) and units."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import data_dir
from core import C3DError, Take, read_c3d, write_c3d
from core import c3d_format as fmt
from core.c3d_io import clean_labels, normalise_units

ezc3d = pytest.importorskip("ezc3d")


def test_clean_labels_rules():
    labels, unlabelled = clean_labels(["Bastian:LFHD", "a:b:RFHD", " C7 ", "*0", "*12", "", "RBAC", "RBAC-1",
                                       "S1:RBAC", "x:RBAC", "RBAC#2"])
    assert labels == ["LFHD", "RFHD", "C7", "*0", "*12", "*5", "RBAC", "RBAC-1", "RBAC#3", "RBAC#4", "RBAC#2"]
    assert unlabelled.tolist() == [False, False, False, True, True, True, False, False, False, False, False]
    assert len(set(labels)) == len(labels)


def test_duplicate_labels_file_is_disambiguated_and_written_back(tmp_path):
    path = data_dir("formats") / "c3d_org" / "others" / "duplicate_labels.c3d"
    take = read_c3d(path)
    assert len(set(take.labels)) == take.n_markers
    assert take.labels.count("T8") == 1 and "T8#2" in take.labels and "T8#3" in take.labels
    assert take.original_labels.count("T8") == 3
    out = tmp_path / "dup.c3d"
    write_c3d(take, out)
    assert list(ezc3d.c3d(str(out))["parameters"]["POINT"]["LABELS"]["value"]) == take.original_labels
    assert read_c3d(out).labels == take.labels


def _synthetic(n_markers: int, frames: int = 20, units: str = "mm", seed: int = 0) -> Take:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-2000, 2000, (frames, n_markers, 3))
    positions[3:7, n_markers // 2] = np.nan
    original = [f"Subject:M{i:03d}" for i in range(n_markers)]
    labels, unlabelled = clean_labels(original)
    return Take(labels, positions, rate=100.0, units=units, original_labels=original, unlabelled=unlabelled)


def test_more_than_255_points_use_labels2(tmp_path):
    take = _synthetic(300)
    out = tmp_path / "p300.c3d"
    write_c3d(take, out)
    c3d = fmt.parse(out)
    assert len(c3d.param("POINT", "LABELS").strings()) == 255
    assert len(c3d.param("POINT", "LABELS2").strings()) == 45
    back = read_c3d(out)
    assert back.labels == [f"M{i:03d}" for i in range(300)] and back.original_labels == take.original_labels
    np.testing.assert_array_equal(back.missing, take.missing)
    np.testing.assert_allclose(back.positions, take.positions, rtol=2 ** -23, equal_nan=True)
    c = ezc3d.c3d(str(out))  # an independent reader agrees on all 300 labels
    ez = list(c["parameters"]["POINT"]["LABELS"]["value"]) + list(c["parameters"]["POINT"]["LABELS2"]["value"])
    assert ez == take.original_labels and c["data"]["points"].shape[1] == 300
    # and a template with LABELS2 whose take loses markers drops the stale LABELS2
    fewer = Take(back.labels[:10], back.positions[:, :10], rate=100.0, original_labels=back.original_labels[:10],
                 source_path=str(out))
    write_c3d(fewer, tmp_path / "p10.c3d")
    small = fmt.parse(tmp_path / "p10.c3d")
    assert small.param("POINT", "LABELS2") is None and read_c3d(tmp_path / "p10.c3d").labels == back.labels[:10]


@pytest.mark.parametrize("units,factor", [("mm", 1.0), ("cm", 10.0), ("m", 1000.0)])
def test_units_convert_to_millimetres_and_back(tmp_path, units, factor):
    take = _synthetic(4, units=units)
    out = tmp_path / f"{units}.c3d"
    write_c3d(take, out)
    c = ezc3d.c3d(str(out))
    assert c["parameters"]["POINT"]["UNITS"]["value"][0] == units
    stored = np.moveaxis(c["data"]["points"][:3], (0, 1, 2), (2, 1, 0))
    observed = ~take.missing
    np.testing.assert_allclose(stored[observed] * factor, take.positions[observed], rtol=1e-6)
    back = read_c3d(out)
    assert back.units == units
    np.testing.assert_allclose(back.positions[observed], take.positions[observed], rtol=1e-6)


def _with_units(source, out, units: str):
    c3d = fmt.parse(source)
    groups = c3d.groups
    groups["POINT"].params["UNITS"] = fmt.char_param("UNITS", [units])
    section = fmt.serialize_parameters(groups)
    start = 2 + len(section) // 512
    groups["POINT"].params["DATA_START"] = fmt.int_param("DATA_START", [start])
    section = fmt.serialize_parameters(groups)
    header = bytearray(c3d.header)
    header[16:18] = np.uint16(start).tobytes()
    out.write_bytes(bytes(header) + section + c3d.buffer[c3d.data_offset:])
    return out


@pytest.mark.parametrize("stored,expected", [("M", "m"), ("CM", "cm"), ("Mm", "mm"), ("", "mm"), ("metres", "m")])
def test_unit_spellings(tmp_path, stored, expected):
    base = tmp_path / "base.c3d"
    write_c3d(_synthetic(3), base)
    raw = read_c3d(base)
    take = read_c3d(_with_units(base, tmp_path / "u.c3d", stored))
    assert take.units == expected
    np.testing.assert_allclose(take.positions, raw.positions * {"mm": 1, "cm": 10, "m": 1000}[expected],
                               equal_nan=True)
    # written back in the file's own spelling when the take keeps its units
    write_c3d(take, tmp_path / "again.c3d")
    assert fmt.parse(tmp_path / "again.c3d").param("POINT", "UNITS").string() == stored


def test_unknown_units_are_refused(tmp_path):
    base = tmp_path / "base.c3d"
    write_c3d(_synthetic(3), base)
    bad = _with_units(base, tmp_path / "inch.c3d", "in")
    with pytest.raises(C3DError, match="units 'in'"):
        read_c3d(bad)
    assert normalise_units(" MM ") == "mm" and normalise_units("furlong") is None


def test_changing_units_on_write(tmp_path):
    take = read_c3d(data_dir("c3d41") / "02_01.c3d")
    metres = take.with_positions(take.positions)
    metres.units = "m"
    out = tmp_path / "m.c3d"
    write_c3d(metres, out)
    c = ezc3d.c3d(str(out))
    assert c["parameters"]["POINT"]["UNITS"]["value"][0] == "m"
    back = read_c3d(out)
    np.testing.assert_allclose(back.positions, take.positions, rtol=1e-6, equal_nan=True)
