"""What `make release` writes (scripts/release.py): the artefact names and the checksum file.

The build and its checks themselves run in tests/test_packaging.py (source archive and wheel, a
fresh venv), tests/blender_install (the linux zip validated and installed into bpy) and
tests/blender_app (Debian's Blender application), and in `make release`.
"""
from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "scripts"))
import build_extension as bx  # noqa: E402
import release  # noqa: E402


def test_artefacts_are_the_four_zips_the_wheel_and_the_source_archive():
    version = release.manifest_version()
    assert version == "0.2.0"
    names = release.artefact_names(version)
    assert names[:4] == [f"mocap_gapfill-{version}-{p.replace('-', '_')}.zip" for p in bx.PLATFORMS]
    assert names[4:] == [f"mocap_gapfill-{version}-py3-none-any.whl", f"mocap_gapfill-{version}.tar.gz"]
    assert len(bx.PLATFORMS) == 4


def test_sha256sums_lists_every_file_as_sha256sum_reads_it(tmp_path):
    files = []
    for k, data in enumerate((b"", b"zip bytes", bytes(range(256)) * 5000)):
        path = tmp_path / f"file{k}.bin"
        path.write_bytes(data)
        files.append(path)
    release.sha256sums(files, tmp_path / "SHA256SUMS")
    lines = (tmp_path / "SHA256SUMS").read_text().splitlines()
    assert lines == [f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}" for p in files]
    if shutil.which("sha256sum") is None:
        pytest.skip("no sha256sum here to read the file back")
    done = subprocess.run(["sha256sum", "-c", "SHA256SUMS"], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.count(": OK") == 3, done.stdout + done.stderr
    files[1].write_bytes(b"changed")
    assert subprocess.run(["sha256sum", "-c", "SHA256SUMS"], cwd=tmp_path, capture_output=True).returncode != 0
