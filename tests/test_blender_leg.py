"""scripts/blender_leg.py: an optional leg skips with a message saying why; a required one fails."""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import blender_leg  # noqa: E402


def run(tmp_path, *extra):
    req = tmp_path / "requirements.txt"
    req.write_text("bpy==9.9.0\n")
    return blender_leg.main(["--name", "bpy 9.9", "--python-version", "3.99", "--requirements", str(req),
                             "--venv", str(tmp_path / "venv"), *extra, "--", "-q", "tests/blender"])


def test_optional_leg_without_interpreter_skips_with_a_reason(tmp_path, capsys):
    assert run(tmp_path, "--optional") == 0
    out = capsys.readouterr().out
    assert "SKIPPED Blender test leg bpy 9.9 (Python 3.99): no python3.99 found" in out
    assert not (tmp_path / "venv").exists()


def test_required_leg_without_interpreter_fails(tmp_path, capsys):
    assert run(tmp_path) == 1
    assert "FAILED Blender test leg bpy 9.9" in capsys.readouterr().err


def test_find_python_checks_the_version():
    version = "%d.%d" % sys.version_info[:2]
    assert blender_leg.find_python(version, sys.executable) is not None
    assert blender_leg.find_python("3.99", sys.executable) is None
    assert blender_leg.find_python("3.99", None) is None
