"""scripts/blender_app_leg.py: which Blender it picks, the one-line skip, and reuse of the cached chroot."""
from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import blender_app_leg as leg  # noqa: E402


def fake_blender(folder: Path, version: str) -> str:
    path = folder / f"blender-{version}"
    path.write_text(f"#!/bin/sh\necho 'Blender {version}'\necho '\tbuild date: x'\n")
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path)


@pytest.fixture
def machine(monkeypatch, tmp_path):
    """A machine without blender on PATH; set its OS and user with the returned function."""
    monkeypatch.delenv("BLENDER", raising=False)
    monkeypatch.setattr(leg.shutil, "which", lambda name: None if name == "blender" else f"/usr/bin/{name}")
    monkeypatch.setattr(leg, "CACHE", tmp_path / "cache")
    installs = []
    monkeypatch.setattr(leg, "apt_install", lambda packages, prefix=(): installs.append((tuple(packages), tuple(prefix))))

    def set_machine(system="Linux", release=None, uid=0, arch="x86_64"):
        monkeypatch.setattr(leg.platform, "system", lambda: system)
        monkeypatch.setattr(leg.platform, "machine", lambda: arch)
        monkeypatch.setattr(leg, "os_release", lambda: release or {})
        monkeypatch.setattr(leg.os, "geteuid", lambda: uid)
        return installs
    return set_machine


def test_blender_version_reads_the_first_line(tmp_path):
    assert leg.blender_version([fake_blender(tmp_path, "4.3.2")]) == (4, 3, 2)
    assert leg.blender_version([str(tmp_path / "missing")]) is None


def test_a_recent_blender_from_the_environment_is_used_as_it_is(machine, monkeypatch, tmp_path):
    machine(system="Darwin")
    monkeypatch.setenv("BLENDER", fake_blender(tmp_path, "4.2.0"))
    assert leg.find_blender() == ([], os.environ["BLENDER"], f"$BLENDER={os.environ['BLENDER']}")


def test_other_systems_skip_saying_why(machine, monkeypatch, tmp_path, capsys):
    machine(release={"ID": "ubuntu", "PRETTY_NAME": "Ubuntu 24.04 LTS"})
    monkeypatch.setenv("BLENDER", fake_blender(tmp_path, "3.4.1"))
    assert leg.main([]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "== Blender application leg =="
    assert lines[1].startswith(f"SKIPPED Blender application leg: Blender 3.4.1 at {os.environ['BLENDER']}, "
                               "and this is Ubuntu 24.04 LTS: the leg installs Blender >= 4.2 only on Debian")
    assert len(lines) == 2


def test_not_root_skips_saying_why(machine):
    machine(release={"ID": "debian", "VERSION_ID": "13"}, uid=1000)
    with pytest.raises(leg.Skip, match="no blender on PATH, and installing Debian's Blender needs root"):
        leg.find_blender()


def test_debian_13_installs_the_missing_packages(machine, monkeypatch):
    installs = machine(release={"ID": "debian", "VERSION_ID": "13"})
    assert "python3-numpy" in leg.PACKAGES      # Debian's blender does not depend on it
    monkeypatch.setattr(leg, "missing_packages", lambda packages: [p for p in packages if p != "blender"])
    assert leg.find_blender() == ([], "blender", "Debian's blender package")
    assert installs == [(tuple(p for p in leg.PACKAGES if p != "blender"), ())]
    monkeypatch.setattr(leg, "missing_packages", lambda packages: [])
    leg.find_blender()
    assert len(installs) == 1                    # nothing missing: no apt-get


def test_missing_packages_asks_dpkg():
    if leg.shutil.which("dpkg-query") is None:
        pytest.skip("no dpkg-query on this machine")
    assert leg.missing_packages(["dpkg", "no-such-package-mocap-gapfill"]) == ["no-such-package-mocap-gapfill"]


def test_older_debian_reuses_a_ready_chroot(machine):
    installs = machine(release={"ID": "debian", "VERSION_ID": "12"})
    rootfs = leg.CACHE / "trixie"
    rootfs.mkdir(parents=True)
    (rootfs / ".mocap-gapfill-packages").write_text("\n".join(leg.PACKAGES) + "\n")
    prefix, blender, _ = leg.find_blender()
    assert prefix == leg.chroot_prefix(rootfs) and blender == "blender"
    assert prefix[:4] == ["unshare", "--mount", "--propagation", "private"]
    assert installs == []                        # nothing set up again


def test_older_debian_on_another_architecture_skips(machine):
    machine(release={"ID": "debian", "VERSION_ID": "12"}, arch="aarch64")
    with pytest.raises(leg.Skip, match="the trixie chroot needs x86-64"):
        leg.find_blender()
