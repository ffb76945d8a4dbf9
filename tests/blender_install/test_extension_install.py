"""The linux extension zip installs into a clean Blender user folder and the whole flow runs headless.

Builds the zip with scripts/build_extension.py (only the linux wheels of the running Python, cached in
wheels/), installs it with bpy.ops.extensions.package_install_files into a temporary
BLENDER_USER_RESOURCES (a child process: the variable must be set before bpy is imported), enables it,
and runs import -> fill -> export through bpy.ops on a real take with real gaps, with the virtualenv's
scipy and ezc3d hidden: scipy must come from the zip's wheel, and ezc3d must be neither packed nor ever
imported (core does its own C3D I/O). The export is checked against the source file with ezc3d directly,
here in the test process, as an independent reader.
"""
from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest


# Not `from conftest import ...`: with several conftest.py files that name is ambiguous.
ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT / "scripts"))
import build_extension as bx  # noqa: E402

pytestmark = [pytest.mark.blender, pytest.mark.slow]

CHILD = Path(__file__).with_name("extension_flow.py")
TAKE = "nick_freeform_001.c3d"   # 53 markers, 120 Hz, 9.2 s, 6.4 % missing (real occlusions)
METHOD = "SPLINE"                # uses scipy: proves the packed scipy wheel works inside Blender
PYTHON = "%d.%d" % sys.version_info[:2]


def c3d_points(path: Path) -> tuple[list[str], np.ndarray]:
    """Labels and (frames, markers, 3) positions with NaN where missing, read by ezc3d itself."""
    import ezc3d
    c3d = ezc3d.c3d(str(path))
    points = np.asarray(c3d["data"]["points"][:3], float).transpose(2, 1, 0)
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"][0], float).T
    missing = (residuals < 0) | np.all(points == 0, axis=2)
    points[missing] = np.nan
    return list(c3d["parameters"]["POINT"]["LABELS"]["value"]), points


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory) -> Path:
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip(f"the install test builds the linux-x64 zip; this is {platform.system()} {platform.machine()}")
    if PYTHON not in bx.PYTHONS:
        pytest.skip(f"no wheels are packed for Python {PYTHON} (packed: {', '.join(bx.PYTHONS)})")
    if bx.importlib.util.find_spec("bpy") is None:
        pytest.skip("the bpy module is not installed")
    tmp = tmp_path_factory.mktemp("extension")
    (zip_path,) = bx.build(["linux-x64"], [PYTHON], update_manifest=False, log=lambda *_: None,
                           paths=bx.BuildPaths(wheels=ROOT / "wheels", dist=tmp / "dist",
                                               stage=tmp / "stage" / "mocap_gapfill"))
    return zip_path


def test_zip_holds_the_add_on_and_only_its_wheels(linux_zip):
    version = bx.re.search(r'^version = "([^"]+)"', (ROOT / "blender_manifest.toml").read_text(), bx.re.M).group(1)
    assert linux_zip.name == f"mocap_gapfill-{version}-linux_x64.zip"
    names = zipfile.ZipFile(linux_zip).namelist()
    for required in ("blender_manifest.toml", "__init__.py", "core/__init__.py", "core/c3d_io.py",
                     "operators/__init__.py", "scene/__init__.py", "ui/__init__.py"):
        assert required in names
    assert "LICENSE" in names and "GNU GENERAL PUBLIC LICENSE" in zipfile.ZipFile(linux_zip).read("LICENSE").decode()
    top = {n.split("/")[0] for n in names}
    assert not top & {"tests", "scripts", "dist", "out", "Makefile", "pytest.ini", "requirements.txt"}
    # Only what runs in Blender: core's command line, benchmarks and evaluation stay out.
    assert not [n for n in names if n.startswith(("core/cli/", "core/benchmarks/", "core/evaluation/"))
                or n == "core/__main__.py"]
    assert not [n for n in names if n.startswith(".") or "/." in n or "__pycache__" in n or n.endswith(".pyc")]
    cp = "cp" + PYTHON.replace(".", "")
    wheels = sorted(n.split("/", 1)[1].split("-")[0] for n in names if n.startswith("wheels/"))
    assert wheels == ["scipy", "threadpoolctl"]    # no ezc3d: core reads and writes C3D itself
    assert all(f"-{cp}-" in n and "linux" in n for n in names if n.startswith("wheels/scipy"))
    assert all(n.endswith("-py3-none-any.whl") for n in names if n.startswith("wheels/threadpoolctl"))
    manifest = zipfile.ZipFile(linux_zip).read("blender_manifest.toml").decode()
    assert 'platforms = ["linux-x64"]' in manifest
    assert re.search(r'^maintainer = ".+ <[^@ ]+@[^@ ]+>"$', manifest, re.M), "the maintainer has a contact"


def test_zip_passes_blenders_archive_validator(linux_zip):
    tool = bx.blender_ext_script()
    args = [sys.executable, str(tool), "validate", str(linux_zip)]
    if (tags := bx.blender_tags_file(tool)) is not None:
        args.append(f"--valid-tags={tags}")
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "Success" in proc.stdout, proc.stdout + proc.stderr


def test_installed_zip_imports_fills_and_exports_a_real_take(linux_zip, tmp_path):
    take = DATA / "real_gaps" / TAKE
    if not take.is_file():
        pytest.skip(f"real data not found: {take} (place the shared data folder beside the checkout)")
    out = tmp_path / "filled.c3d"
    user = tmp_path / "blender_user"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    proc = subprocess.run([sys.executable, str(CHILD), str(linux_zip), str(take), str(out), METHOD],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    log = (proc.stdout + proc.stderr)[-4000:]
    assert proc.returncode == 0, log
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, log
    result = json.loads(lines[-1][len("RESULT "):])

    assert result["install"] == ["FINISHED"] and result["enabled"] and result["loaded"], result
    assert Path(result["addon_file"]).is_relative_to(user / "extensions" / "user_default" / "mocap_gapfill")
    # scipy was imported from the wheel the zip carried, not the venv.
    assert Path(result["scipy"]).is_relative_to(user / "extensions" / ".local"), result["scipy"]
    assert Path(result["threadpoolctl"]).is_relative_to(user / "extensions" / ".local"), result["threadpoolctl"]
    # ezc3d: never looked up by Blender or the add-on during the flow, and not importable at all there.
    assert result["ezc3d_lookups"] == 0 and not result["ezc3d_in_sys_modules"], result
    assert result["ezc3d"] is None, f"ezc3d importable inside the installed extension: {result['ezc3d']}"
    assert result["import"] == result["fill"] == result["export"] == ["FINISHED"], result

    labels, source = c3d_points(take)
    out_labels, filled = c3d_points(out)
    assert out_labels == labels and filled.shape == source.shape
    was_missing, now_missing = np.isnan(source[..., 0]), np.isnan(filled[..., 0])
    assert not (now_missing & ~was_missing).any(), "observed samples became missing"
    np.testing.assert_allclose(filled[~was_missing], source[~was_missing], rtol=1e-6, atol=1e-3)
    assert now_missing.sum() < was_missing.sum(), "the fill changed nothing"
    assert np.isfinite(filled[was_missing & ~now_missing]).all()
