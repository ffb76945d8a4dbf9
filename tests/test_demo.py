"""``make demo`` (scripts/demo.py): end to end on the real data; a clear message without it."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from conftest import DATA, ROOT, data_dir
from core.markerset import SCENARIOS


def load_demo():
    spec = importlib.util.spec_from_file_location("demo", ROOT / "scripts" / "demo.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_without_data_it_runs_on_the_sample_take(tmp_path, capsys):
    """A clone without ../shared: part 2 runs on samples/, every method fills the punched arm."""
    from core import read_c3d

    demo = load_demo()
    out = tmp_path / "out"
    assert demo.main(["--data", str(tmp_path / "nowhere"), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "using the sample take samples/" in captured.out and "Traceback" not in captured.err
    for method in ("linear", "spline", "rigid", "pca", "datadriven", "auto"):
        assert f"\n{method:<12}" in captured.out
    source = read_c3d(demo.SAMPLE)
    filled = read_c3d(out / f"{demo.SAMPLE.stem}_{demo.KNOWN_PART}_auto.c3d")
    assert filled.n_frames == source.n_frames and not filled.missing.any()
    assert (out / "demo_fill.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_data_or_sample_it_says_how_to_point_at_a_folder(tmp_path, capsys, monkeypatch):
    demo = load_demo()
    monkeypatch.setattr(demo, "SAMPLE", tmp_path / "no_sample.c3d")
    code = demo.main(["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")])
    assert code == 2
    err = capsys.readouterr().err
    assert "make demo DATA=/path/to/folder" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_sample_take_is_small_and_licensed():
    sample = ROOT / "samples" / "cmu_dribble_shoot_basketball.c3d"
    assert sample.stat().st_size <= 300_000
    assert "mocap.cs.cmu.edu" in (ROOT / "samples" / "README.md").read_text()


@pytest.mark.slow
def test_demo_end_to_end(tmp_path, capsys):
    data_dir("real_gaps"), data_dir("c3d41")
    from core import read_c3d

    demo = load_demo()
    out = tmp_path / "out"
    assert demo.main(["--data", str(DATA), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for method in ("linear", "spline", "rigid", "pca", "datadriven", "auto"):
        assert f"\n{method:<12}" in text
    assert "read back: same samples and gaps" in text
    assert (out / "demo_fill.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The known gap is filled in the written file and every observed sample is as in the source.
    source = read_c3d(DATA / "c3d41" / demo.KNOWN_TAKE)
    filled = read_c3d(out / f"{demo.KNOWN_TAKE[:-4]}_{demo.KNOWN_PART}_auto.c3d")
    assert filled.labels == source.labels and filled.n_frames == source.n_frames
    observed = ~source.missing
    same = np.isclose(filled.positions, source.positions, atol=1e-3).all(axis=2)
    changed = observed & ~same  # only the punched samples, which hold the fill now
    arm = source.indices(SCENARIOS[demo.KNOWN_PART])
    rows, cols = np.nonzero(changed)
    assert set(cols) <= set(arm) and changed.sum() > 0.9 * len(arm) * demo.KNOWN_SECONDS * source.rate
    assert rows.max() - rows.min() < demo.KNOWN_SECONDS * source.rate
    assert (filled.missing == source.missing).all()
    # The real-gaps take: every gap auto filled is filled in the file, observed samples unchanged.
    real_name = next(p for p in demo.REAL_GAPS if (DATA / "real_gaps" / p).is_file())
    real = read_c3d(DATA / "real_gaps" / real_name)
    real_filled = read_c3d(out / f"{real_name[:-4]}_auto.c3d")
    seen = ~real.missing
    assert np.allclose(real_filled.positions[seen], real.positions[seen], atol=1e-3)
    assert real_filled.missing.sum() < real.missing.sum()
