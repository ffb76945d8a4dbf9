"""Run tests/blender_app against a real Blender application (Debian's Blender 4.3 binary), not the bpy module.

    python scripts/blender_app_leg.py [-- PYTEST_ARGS]     # `make test-blender-app`

Which Blender, in this order:
1. `$BLENDER`, when it is Blender >= 4.2.
2. Debian >= 13 as root: Debian's, after `apt-get install -y` of whichever of blender python3-numpy
   xvfb xauth x11-apps is missing (Debian's Blender runs on the system Python 3.13 but does not
   depend on python3-numpy, which the add-on needs).
3. `blender` on PATH, when it is Blender >= 4.2.
4. Debian < 13 as root on x86-64: the same packages in a Debian 13 (trixie) chroot made with debootstrap
   and kept in /var/cache/mocap-gapfill/trixie (`$MOCAP_GAPFILL_CACHE`), reused when present. Each
   Blender command runs in a private mount namespace that binds /tmp, the checkout and ../shared into
   the chroot at the same paths, so nothing stays mounted on the host.
Anywhere else the leg prints one line saying why it is skipped and exits 0. The tests get the command
prefix that runs a program in that environment as $MOCAP_GAPFILL_APP_RUN (JSON list; [] = directly)
and the Blender command as $MOCAP_GAPFILL_BLENDER.
"""
from __future__ import annotations

import argparse
import fcntl
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared"
TITLE = "Blender application leg"
MIN_VERSION = (4, 2)
PACKAGES = ("blender", "python3-numpy", "xvfb", "xauth", "x11-apps")
MIRROR = "http://deb.debian.org/debian"
CACHE = Path(os.environ.get("MOCAP_GAPFILL_CACHE", "/var/cache/mocap-gapfill"))
TESTS = "tests/blender_app"


class Skip(Exception):
    """This machine cannot give a Blender >= 4.2; the message says why."""


def blender_version(cmd: list[str]) -> tuple[int, ...] | None:
    """(major, minor, patch) of `cmd --version`, or None when it does not run."""
    try:
        out = subprocess.run([*cmd, "--version"], capture_output=True, text=True, timeout=120).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    m = re.search(r"^Blender (\d+)\.(\d+)\.?(\d*)", out, re.M)
    return tuple(int(g or 0) for g in m.groups()) if m else None


def os_release() -> dict[str, str]:
    try:
        text = Path("/etc/os-release").read_text()
    except OSError:
        return {}
    return dict((k, v.strip('"')) for k, _, v in (line.partition("=") for line in text.splitlines()) if k)


def run(cmd: list[str], **kwargs) -> None:
    """Run a set-up step; its output goes to CACHE/setup.log and is shown only when it fails."""
    print("+ " + " ".join(cmd[cmd.index("--") + 1:] if "--inside" in cmd else cmd), flush=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / "setup.log", "a") as log:
        log.write("+ " + " ".join(cmd) + "\n")
        log.flush()
        proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, **kwargs)
    if proc.returncode != 0:
        tail = (CACHE / "setup.log").read_text().splitlines()[-20:]
        print("\n".join(tail), file=sys.stderr)
        raise subprocess.CalledProcessError(proc.returncode, cmd)


def apt_install(packages, prefix=()) -> None:
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    run([*prefix, "apt-get", "update", "-q"], env=env)
    run([*prefix, "apt-get", "install", "-y", "-q", "--no-install-recommends", *packages], env=env)


# -- the chroot ---------------------------------------------------------------------------------------

def chroot_prefix(rootfs: Path) -> list[str]:
    """Command prefix that runs a program inside `rootfs` (see `inside`)."""
    return ["unshare", "--mount", "--propagation", "private", sys.executable, str(Path(__file__).resolve()),
            "--inside", str(rootfs), "--"]


def inside(rootfs: Path, command: list[str]) -> int:
    """In a private mount namespace: mount /proc, /dev, /sys and the shared folders, chroot, exec."""
    # ../shared may be a symlink: bound at its own path and at the path it points to.
    binds = [Path("/tmp"), ROOT, DATA, DATA.resolve()]
    subprocess.run(["mount", "-t", "proc", "proc", str(rootfs / "proc")], check=True)
    for system in ("/dev", "/sys"):
        subprocess.run(["mount", "--rbind", system, str(rootfs) + system], check=True)
    for folder in binds:
        if folder.is_dir():
            target = Path(str(rootfs) + str(folder))
            target.mkdir(parents=True, exist_ok=True)
            subprocess.run(["mount", "--bind", str(folder), str(target)], check=True)
    cwd = os.getcwd()
    os.chroot(rootfs)
    os.chdir(cwd if os.path.isdir(cwd) else "/")
    os.execvp(command[0], command)


def ensure_chroot() -> list[str]:
    """The trixie chroot with PACKAGES, made on first use (lock: one set-up at a time)."""
    rootfs = CACHE / "trixie"
    stamp = rootfs / ".mocap-gapfill-packages"
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / "trixie.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if stamp.is_file() and stamp.read_text().split() == list(PACKAGES):
            return chroot_prefix(rootfs)
        began = time.perf_counter()
        print(f"setting up a Debian 13 (trixie) chroot with {' '.join(PACKAGES)} in {rootfs} "
              "(first use only: about 4 minutes and 1.4 GB on a 2-core machine) ...", flush=True)
        if not (rootfs / "usr" / "bin" / "apt-get").is_file():
            if shutil.which("debootstrap") is None:
                apt_install(["debootstrap"])
            partial = CACHE / "trixie.partial"
            shutil.rmtree(partial, ignore_errors=True)
            run(["debootstrap", "--variant=minbase", "trixie", str(partial), MIRROR])
            shutil.rmtree(rootfs, ignore_errors=True)
            partial.rename(rootfs)
        prefix = chroot_prefix(rootfs)
        apt_install(PACKAGES, prefix)
        run([*prefix, "apt-get", "clean"])
        mtab = rootfs / "etc" / "mtab"       # Blender lists mounts from it
        if not mtab.exists() and not mtab.is_symlink():
            mtab.symlink_to("../proc/self/mounts")
        stamp.write_text("\n".join(PACKAGES) + "\n")
        size = subprocess.run(["du", "-sh", "--one-file-system", str(rootfs)], capture_output=True,
                              text=True).stdout.split("\t")[0]
        print(f"chroot ready in {time.perf_counter() - began:.0f} s ({size})", flush=True)
        return prefix


# -- choosing the Blender -----------------------------------------------------------------------------

def missing_packages(packages) -> list[str]:
    """The Debian packages of `packages` that dpkg does not list as installed."""
    def installed(name):
        proc = subprocess.run(["dpkg-query", "-W", "-f=${Status}", name], capture_output=True, text=True)
        return proc.returncode == 0 and proc.stdout.endswith(" installed")
    return [name for name in packages if not installed(name)]


def find_blender() -> tuple[list[str], str, str]:
    """(prefix that runs programs where the Blender is, its blender command, description); raises Skip."""
    own = os.environ.get("BLENDER") or shutil.which("blender")
    own_version = blender_version([own]) if own else None
    recent = bool(own_version) and own_version[:2] >= MIN_VERSION
    if recent and os.environ.get("BLENDER"):
        return [], own, f"$BLENDER={own}"
    release = os_release()
    debian = platform.system() == "Linux" and release.get("ID") == "debian"
    major = int(release.get("VERSION_ID", "0").split(".")[0] or 0) if debian else 0
    if debian and major >= 13 and os.geteuid() == 0:
        missing = missing_packages(PACKAGES)     # Debian's blender alone has no numpy, and no Xvfb
        if missing:
            apt_install(missing)
        return [], "blender", "Debian's blender package"
    if recent:
        return [], own, own
    found = f"Blender {'.'.join(map(str, own_version))} at {own}" if own_version else "no blender on PATH"
    if not debian:
        raise Skip(f"{found}, and this is {release.get('PRETTY_NAME') or platform.system()}: the leg installs "
                   "Blender >= 4.2 only on Debian (set BLENDER=/path/to/blender to use another)")
    if os.geteuid() != 0:
        raise Skip(f"{found}, and installing Debian's Blender needs root (set BLENDER=/path/to/blender)")
    if platform.machine() != "x86_64" or shutil.which("unshare") is None:
        raise Skip(f"{found} on Debian {major} {platform.machine()}: the trixie chroot needs x86-64 and unshare")
    return ensure_chroot(), "blender", f"Debian 13 chroot in {CACHE / 'trixie'} (this is Debian {major})"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--inside"]:
        return inside(Path(argv[1]), argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pytest_args", nargs="*", help="passed to pytest (default: -q tests/blender_app)")
    args = parser.parse_args(argv)
    print(f"== {TITLE} ==", flush=True)
    try:
        prefix, blender, where = find_blender()
    except Skip as reason:
        print(f"SKIPPED {TITLE}: {reason}.")
        return 0
    except (subprocess.CalledProcessError, OSError) as error:
        print(f"FAILED {TITLE}: set-up failed: {error}", file=sys.stderr)
        return 1
    version = blender_version([*prefix, blender])
    if not version or version[:2] < MIN_VERSION:
        print(f"FAILED {TITLE}: {where} gave {version and '.'.join(map(str, version))}, not Blender >= 4.2",
              file=sys.stderr)
        return 1
    print(f"Blender {'.'.join(map(str, version))}: {where}", flush=True)
    env = dict(os.environ, MOCAP_GAPFILL_APP_RUN=json.dumps(prefix), MOCAP_GAPFILL_BLENDER=blender)
    cmd = [sys.executable, "-m", "pytest", *(args.pytest_args or ["-q", TESTS])]
    return subprocess.run(cmd, cwd=ROOT, env=env).returncode


if __name__ == "__main__":
    sys.exit(main())
