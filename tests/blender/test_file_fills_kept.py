"""Samples the file marks as calculated (residual 0 among measured ones) are data to a fill here,
as to ``python -m core fill``: Fill Gaps fills what is missing around them and keeps their values."""
from __future__ import annotations

import numpy as np

from core import read_c3d
from .conftest import data_file


def test_fill_keeps_the_samples_the_file_calculated(scene, tmp_path):
    import bpy

    source = data_file("real_gaps", "03_rolling.c3d")
    take = read_c3d(source)
    assert take.generated.any()  # residual 0 among measured samples: another tool's fill
    bpy.ops.mocap_gapfill.import_c3d(filepath=str(source))
    bpy.ops.mocap_gapfill.fill_gaps(method='LINEAR')
    out = tmp_path / "filled.c3d"
    bpy.ops.mocap_gapfill.export_c3d(filepath=str(out))
    again = read_c3d(out)
    present = ~take.missing  # measured and file-calculated samples alike
    np.testing.assert_allclose(again.positions[present], take.positions[present], atol=1e-3)
    assert again.missing.sum() < take.missing.sum()  # and the fill did fill something
