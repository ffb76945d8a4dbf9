"""No Python warning reaches a user of ``python -m core`` as a raw multi-line warning (issue 15)."""
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from core.__main__ import main
from core.c3d_io import write_c3d
from core.take import Take

ROOT = Path(__file__).resolve().parents[1]


def _gappy_take_file(folder: Path) -> Path:
    rng = np.random.default_rng(0)
    positions = rng.normal(0, 300, (100, 5, 3))
    positions[10:30, 0] = np.nan
    positions[40:45, 1:3] = np.nan
    path = folder / "gappy.c3d"
    write_c3d(Take([f"M{i}" for i in range(5)], positions, 120.0), path)
    return path


# ``python -m core`` with a pca fill that makes numpy warn (the log of 0) before filling: pca's
# own numerics no longer warn on any coordinates a C3D file can hold.
_WARNING_FILL = """
import dataclasses, sys
import numpy as np
from core.__main__ import main
from core.fill import METHODS

pca = METHODS["pca"]

def warning_pca(take, event, prior, options):
    np.log(np.zeros(1))  # RuntimeWarning: divide by zero
    return pca.function(take, event, prior, options)

METHODS["pca"] = dataclasses.replace(pca, function=warning_pca)
sys.exit(main(sys.argv[1:]))
"""


def _run(*argv, flags=()):
    return subprocess.run([sys.executable, *flags, "-c", _WARNING_FILL, *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


def test_a_fill_that_warns_inside_numpy_prints_one_line(tmp_path):
    source = _gappy_take_file(tmp_path)
    run = _run("fill", str(source), "-o", str(tmp_path / "out.c3d"), "--method", "pca")
    assert run.returncode == 0
    assert len(run.stderr.strip().splitlines()) == 1 and "Warning" not in run.stderr, run.stderr


def test_a_refusal_after_a_warning_is_one_line(tmp_path, monkeypatch, capsys):
    import core.cli.info as info

    def warn_then_refuse(args):
        np.log(np.zeros(1))  # RuntimeWarning: divide by zero
        warnings.warn("a library deprecation", DeprecationWarning)
        raise ValueError(f"{args.file}: refused\nwith a second line")

    monkeypatch.setattr(info, "run", warn_then_refuse)
    monkeypatch.setattr(sys, "warnoptions", [])
    assert main(["info", "x.c3d"]) == 2
    captured = capsys.readouterr()
    assert captured.err == "error: x.c3d: refused with a second line\n" and captured.out == ""


def test_developers_still_see_warnings_with_W(tmp_path):  # and the fill above really makes numpy warn
    source = _gappy_take_file(tmp_path)
    run = _run("fill", str(source), "-o", str(tmp_path / "out.c3d"), "--method", "pca", flags=("-W", "default"))
    assert run.returncode == 0 and "RuntimeWarning" in run.stderr, run.stderr
