"""Every command's --help prints and exits 0 (argparse help strings are %-formatted: a stray % crashes)."""
import subprocess
import sys

import pytest

from conftest import ROOT

COMMANDS = [[], ["info"], ["gaps"], ["fill"], ["batch"], ["prior"], ["prior", "build"], ["prior", "info"],
            ["evaluate"], ["bench"], ["bench", "io"], ["bench", "fill"], ["bench", "corrupt"], ["bench", "batch"]]


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "top")
def test_help_prints(command):
    done = subprocess.run([sys.executable, "-m", "core", *command, "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "usage: python -m core" in done.stdout
    assert "Traceback" not in done.stderr
