"""Tests of the real Blender application (the binary), run by scripts/blender_app_leg.py
(`make test-blender-app`), which finds or installs the Blender and sets

    MOCAP_GAPFILL_APP_RUN   JSON list: command prefix that runs a program where that Blender is
                            ([] directly; the trixie chroot's runner on older Debian)
    MOCAP_GAPFILL_BLENDER   the blender command there

Without them (the main `pytest tests` run) this folder is not collected: it needs that set-up.
The extension zip is built once per session for the Blender's own Python version.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"

if "MOCAP_GAPFILL_APP_RUN" not in os.environ:
    collect_ignore_glob = ["test_*.py"]


@dataclass(frozen=True)
class App:
    """The Blender application: `run` a blender command line (or another program next to it)."""

    prefix: tuple[str, ...]
    blender: str
    version: str
    python: str

    def run(self, args, *, user=None, program=None, timeout=600, cwd=None) -> subprocess.CompletedProcess:
        env = dict(os.environ)
        for name in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV"):   # the host venv's, not Blender's
            env.pop(name, None)
        if user is not None:
            env["BLENDER_USER_RESOURCES"] = str(user)
        cmd = [*self.prefix, *(program or [self.blender]), *map(str, args)]
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout, cwd=cwd or ROOT)


def output(proc: subprocess.CompletedProcess) -> str:
    return proc.stdout + proc.stderr


@pytest.fixture(scope="session")
def app() -> App:
    prefix = tuple(json.loads(os.environ["MOCAP_GAPFILL_APP_RUN"]))
    blender = os.environ.get("MOCAP_GAPFILL_BLENDER", "blender")
    probe = App(prefix, blender, "", "")
    proc = probe.run(["-b", "--factory-startup", "--python-expr",
                      "import sys, bpy; print('PROBE', bpy.app.version_string, '%d.%d' % sys.version_info[:2])"],
                     timeout=300)
    m = re.search(r"^PROBE (\S+) (\d+\.\d+)$", proc.stdout, re.M)
    assert proc.returncode == 0 and m, output(proc)[-3000:]
    return App(prefix, blender, m.group(1), m.group(2))


@pytest.fixture(scope="session")
def extension_zip(app, tmp_path_factory) -> Path:
    """dist/mocap_gapfill-<version>-linux_x64.zip with the scipy wheel of the Blender's Python."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import build_extension as bx

    if app.python not in bx.PYTHONS:
        pytest.fail(f"Blender {app.version} runs Python {app.python}; the zip packs wheels for {bx.PYTHONS}")
    tmp = tmp_path_factory.mktemp("extension")
    (zip_path,) = bx.build(["linux-x64"], [app.python], update_manifest=False, log=lambda *_: None,
                           paths=bx.BuildPaths(wheels=ROOT / "wheels", dist=tmp / "dist",
                                               stage=tmp / "stage" / "mocap_gapfill"))
    return zip_path


@pytest.fixture(scope="session")
def installed(app, extension_zip, tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """A user folder with the extension installed by Blender's command line installer."""
    user = tmp_path_factory.mktemp("blender_user")
    proc = app.run(["--command", "extension", "install-file", "-r", "user_default", "-e", extension_zip],
                   user=user)
    return user, proc


def real_take(name: str) -> Path:
    path = DATA / "real_gaps" / name
    if not path.is_file():
        pytest.skip(f"real data not found: {path} (place the shared data folder beside the checkout)")
    return path
