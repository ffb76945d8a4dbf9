"""The installable package: the source archive and wheel that `make release` builds (scripts/release.py,
from a copy of the checkout), the wheel installed with pip into a fresh venv, give the `mocap-gapfill`
command and `import mocap_gapfill`, with no checkout on the path.

`python -m build` makes the source archive, then the wheel from it, each in an isolated environment
with the pinned setuptools of pyproject.toml. Dependencies are pinned to requirements.txt's versions so
pip reuses what its cache holds; pip needs PyPI or that cache.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "scripts"))
import release  # noqa: E402

SAMPLE = ROOT / "samples" / "cmu_dribble_shoot_basketball.c3d"
VERSION = tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]
DEPENDENCIES = ("numpy", "scipy", "threadpoolctl")
SKIP_DIRS = {".git", "out", "dist", "wheels", "build", "__pycache__", ".pytest_cache", ".hypothesis"}


def run(cmd, timeout=300, **kwargs) -> subprocess.CompletedProcess:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kwargs)
    assert done.returncode == 0, f"{' '.join(map(str, cmd))}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def copy_checkout(target: Path) -> None:
    """The tracked (and new, not ignored) files of the checkout, as a clean clone would have them."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                            capture_output=True, text=True)
    if listed.returncode == 0:
        for name in filter(None, listed.stdout.split("\0")):
            source = ROOT / name
            if source.is_file() and not name.startswith(".venv"):
                (target / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target / name)
        return
    shutil.copytree(ROOT, target, dirs_exist_ok=True, ignore=lambda d, names: {
        n for n in names if n in SKIP_DIRS or n.startswith(".venv")})


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, Path]:
    """(source archive, wheel) of the release build."""
    tmp = tmp_path_factory.mktemp("package")
    source = tmp / "source"
    copy_checkout(source)
    sdist, wheel = release.build_python(source, tmp / "dist", tmp / "tools")
    assert sorted(p.name for p in (tmp / "dist").iterdir()) == sorted(release.artefact_names(VERSION)[-2:])
    return sdist, wheel


@pytest.fixture(scope="module")
def wheel(built) -> Path:
    return built[1]


def test_the_source_archive_holds_what_builds_the_wheel(built):
    names = {n.split("/", 1)[1] for n in tarfile.open(built[0]).getnames() if "/" in n}
    for needed in ("pyproject.toml", "setup.py", "blender_manifest.toml", "LICENSE", "README.md",
                   "core/__init__.py", "core/methods/datadriven.py", "core/cli/fill.py"):
        assert needed in names, needed
    assert not {n for n in names if n.startswith(("tests/", "operators/", "ui/", "scene/", ".venv"))}


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A venv with nothing but the wheel and its dependencies (pip run from outside it: no ensurepip)."""
    env = tmp_path_factory.mktemp("venv") / "env"
    run([sys.executable, "-m", "venv", "--without-pip", env])
    pins = [line for line in (ROOT / "requirements.txt").read_text().splitlines()
            if line.split("==")[0].strip().lower() in DEPENDENCIES]
    constraints = env.parent / "constraints.txt"
    constraints.write_text("\n".join(pins) + "\n")
    run([sys.executable, "-m", "pip", "--python", env / "bin" / "python", "install", "--quiet", "--no-compile",
         "--constraint", constraints, wheel])
    return env


def in_venv(venv: Path, *args, cwd: Path) -> subprocess.CompletedProcess:
    return run([venv / "bin" / args[0], *args[1:]], cwd=cwd)


def test_the_wheel_holds_only_mocap_gapfill(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names}
    assert tops == {"mocap_gapfill", f"mocap_gapfill-{VERSION}.dist-info"}, tops
    modules = {n[len("mocap_gapfill/"):] for n in names if n.startswith("mocap_gapfill/") and n.endswith(".py")}
    assert modules == {p.relative_to(ROOT / "core").as_posix() for p in (ROOT / "core").rglob("*.py")}, \
        "every module of core/ (a new sub-package too: pyproject.toml's packages) goes into the wheel"
    metadata = zipfile.ZipFile(wheel).read(f"mocap_gapfill-{VERSION}.dist-info/METADATA").decode()
    assert re.search(rf"^Version: {re.escape(VERSION)}$", metadata, re.M)
    requires = re.findall(r"^Requires-Dist: (\S+)", metadata, re.M)
    assert {re.split(r"[<>=;\[]", r)[0].lower() for r in requires} == {*DEPENDENCIES, "dask", "distributed"}
    assert not re.search(r"^Requires-Dist: (bpy|pytest|hypothesis|ezc3d|ruff)", metadata, re.M | re.I)
    assert all("extra == \"farm\"" in line for line in metadata.splitlines()
               if line.startswith("Requires-Dist: dask") or line.startswith("Requires-Dist: distributed"))
    entry = zipfile.ZipFile(wheel).read(f"mocap_gapfill-{VERSION}.dist-info/entry_points.txt").decode()
    assert "mocap-gapfill = mocap_gapfill.__main__:main" in entry


def test_version_comes_from_the_manifest(venv, tmp_path):
    assert in_venv(venv, "mocap-gapfill", "--version", cwd=tmp_path).stdout.strip() == f"mocap-gapfill {VERSION}"
    checkout = run([sys.executable, "-m", "core", "--version"], cwd=ROOT).stdout.strip()
    assert checkout == f"python -m core {VERSION}"


def test_no_top_level_core_and_the_sub_commands(venv, tmp_path):
    site = next((venv / "lib").glob("python3*/site-packages"))
    assert not (site / "core").exists()
    probe = ("import importlib.util, mocap_gapfill; print(importlib.util.find_spec('core') is None, "
             "mocap_gapfill.__file__)")
    found = in_venv(venv, "python", "-c", probe, cwd=tmp_path).stdout.split()
    assert found[0] == "True" and Path(found[1]).is_relative_to(site)
    usage = in_venv(venv, "mocap-gapfill", "--help", cwd=tmp_path).stdout
    assert usage.startswith("usage: mocap-gapfill")
    for command in ("info", "gaps", "fill", "batch", "prior", "bench", "evaluate"):
        assert command in usage


def test_batch_tasks_travel_as_the_installed_package(venv, tmp_path):
    # Dask pickles task functions by module name: a worker with the package installed imports them.
    probe = "import pickle, mocap_gapfill.batch as b; print(b'mocap_gapfill.batch' in pickle.dumps(b.fill_task))"
    assert in_venv(venv, "python", "-c", probe, cwd=tmp_path).stdout.strip() == "True"


def test_the_installed_command_fills_the_sample_take(venv, tmp_path):
    punch = (
        "import sys, numpy as np\n"
        "from mocap_gapfill import read_c3d, write_c3d\n"
        "take = read_c3d(sys.argv[1])\n"
        "p = take.positions.copy()\n"
        "p[100:160, take.indices(['LELB', 'LWRA', 'LWRB'])] = np.nan\n"
        "write_c3d(take.with_positions(p), sys.argv[2])\n"
    )
    shutil.copy2(SAMPLE, tmp_path / "take.c3d")
    in_venv(venv, "python", "-c", punch, "take.c3d", "gapped.c3d", cwd=tmp_path)
    done = in_venv(venv, "mocap-gapfill", "fill", "gapped.c3d", "-o", "filled.c3d", "--method", "auto",
                   "--report", "report.json", cwd=tmp_path)
    assert "Traceback" not in done.stderr
    gaps = json.loads((tmp_path / "report.json").read_text())["gaps"]
    assert [(g["marker"], g["start"], g["stop"], g["filled"]) for g in gaps] == [
        (m, 100, 160, True) for m in ("LELB", "LWRA", "LWRB")], gaps
    check = (
        "import numpy as np\n"
        "from mocap_gapfill import read_c3d\n"
        "a, b = read_c3d('gapped.c3d').positions, read_c3d('filled.c3d').positions\n"
        "seen = ~np.isnan(a)\n"
        "print(int(np.isnan(b).sum()), bool(np.array_equal(a[seen], b[seen])))\n"
    )
    assert in_venv(venv, "python", "-c", check, cwd=tmp_path).stdout.split() == ["0", "True"]
