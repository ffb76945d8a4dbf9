"""Build and check a release into dist/ (`make release`).

    python scripts/release.py [--dist dist] [--no-install-checks]

1. The four Blender extension zips (scripts/build_extension.py: Blender's own `blender_ext.py build
   --split-platforms`, scipy wheels for Python 3.11 and 3.13 in each).
2. The Python wheel and source archive of the command line and library (`python -m build`, pinned,
   in a tool venv under out/; the wheel is built from the source archive, so the archive is complete).
3. SHA256SUMS over those six files.
4. Checks: every zip passes Blender's validator (`blender_ext.py validate`) and holds only its
   platform's wheels; the wheel installs into a fresh venv and its `mocap-gapfill --version` is the
   manifest's; the linux zip installs into a clean Blender user folder of the bpy module and into
   Debian's Blender application (scripts/blender_app_leg.py: Debian's package or its trixie chroot;
   skipped with the reason where neither can be had), and fills and exports a take there.

The version is the one of blender_manifest.toml. Artefacts of other versions in dist/ are left alone;
this version's are rebuilt. Exit status 0 when every check passed, 1 otherwise.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import build_extension as bx  # noqa: E402

BUILD_TOOL = "build==1.2.2.post1"  # PEP 517 front end; the backend is pinned in pyproject.toml
SAMPLE = ROOT / "samples" / "cmu_dribble_shoot_basketball.c3d"
FLOW = ROOT / "tests" / "blender_install" / "extension_flow.py"


class ReleaseError(Exception):
    """A build step or a check failed; the message says which and why."""


def manifest_version(root: Path = ROOT) -> str:
    return tomllib.loads((root / "blender_manifest.toml").read_text())["version"]


def artefact_names(version: str) -> list[str]:
    """The files of a release, in the order they are listed."""
    zips = [f"mocap_gapfill-{version}-{p.replace('-', '_')}.zip" for p in bx.PLATFORMS]
    return zips + [f"mocap_gapfill-{version}-py3-none-any.whl", f"mocap_gapfill-{version}.tar.gz"]


def run(cmd, *, timeout=1800, **kwargs) -> subprocess.CompletedProcess:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kwargs)
    if done.returncode != 0:
        tail = (done.stdout + done.stderr).strip().splitlines()[-15:]
        raise ReleaseError(f"{' '.join(map(str, cmd[:4]))} ... failed:\n" + "\n".join(tail))
    return done


def fresh_venv(path: Path) -> Path:
    """A venv without pip (pip runs from outside it: `pip --python`); returns its python."""
    if path.exists():
        shutil.rmtree(path)
    run([sys.executable, "-m", "venv", "--without-pip", path])
    return path / "bin" / "python"


def pip_into(python: Path, *args) -> None:
    run([sys.executable, "-m", "pip", "--python", python, "install", "--quiet", "--no-compile", *args])


def build_python(source: Path, dist: Path, tools: Path) -> tuple[Path, Path]:
    """(source archive, wheel) of `source` into `dist`, with the pinned `build` in the venv `tools`."""
    python = fresh_venv(tools)
    pip_into(python, BUILD_TOOL)
    run([python, "-m", "build", "--outdir", dist, source])
    version = manifest_version(source)
    sdist, wheel = dist / f"mocap_gapfill-{version}.tar.gz", dist / f"mocap_gapfill-{version}-py3-none-any.whl"
    for path in (sdist, wheel):
        if not path.is_file():
            raise ReleaseError(f"python -m build did not write {path.name}")
    return sdist, wheel


def sha256sums(paths: list[Path], target: Path) -> None:
    """`target` listing `<sha256>  <name>` per file, the format `sha256sum -c` reads."""
    lines = []
    for path in paths:
        digest = hashlib.sha256()
        with path.open("rb") as stream:
            for block in iter(lambda: stream.read(1 << 20), b""):
                digest.update(block)
        lines.append(f"{digest.hexdigest()}  {path.name}\n")
    target.write_text("".join(lines))


def check_zip(path: Path, platform: str, tool: Path, tags: Path | None) -> None:
    """Blender's validator, and only this platform's wheels (plus the pure-Python one) in the zip."""
    args = [sys.executable, tool, "validate", path] + ([f"--valid-tags={tags}"] if tags else [])
    if "Success" not in run(args, timeout=300).stdout:
        raise ReleaseError(f"{path.name}: Blender's validator did not report success")
    names = zipfile.ZipFile(path).namelist()
    manifest = tomllib.loads(zipfile.ZipFile(path).read("blender_manifest.toml").decode())
    # A split build keeps the source manifest and adds its platform in [build.generated].
    platforms = manifest.get("build", {}).get("generated", {}).get("platforms", manifest["platforms"])
    if platforms != [platform]:
        raise ReleaseError(f"{path.name}: its manifest gives the platforms {platforms}")
    wheels = [n for n in names if n.startswith("wheels/")]
    foreign = [w for w in wheels if not w.endswith("-none-any.whl") and bx.wheel_platform(w) != platform]
    if foreign or len(wheels) != len(bx.PYTHONS) * len(bx.PACKAGES) + len(bx.PURE_PACKAGES):
        raise ReleaseError(f"{path.name}: wheels {wheels}")
    left_in = [n for n in names if n.startswith(("core/cli/", "core/benchmarks/", "tests/", "scripts/"))]
    if left_in:
        raise ReleaseError(f"{path.name}: holds {left_in[:3]}: only what runs in Blender belongs in the zip")


def check_wheel(wheel: Path, version: str, work: Path) -> None:
    """The wheel installs into a fresh venv; the installed command prints the manifest's version."""
    python = fresh_venv(work / "wheel-venv")
    pins = [line for line in (ROOT / "requirements.txt").read_text().splitlines()
            if line.split("==")[0].strip().lower() in ("numpy", "scipy", "threadpoolctl")]
    (work / "constraints.txt").write_text("\n".join(pins) + "\n")
    pip_into(python, "--constraint", work / "constraints.txt", wheel)
    shown = run([python.parent / "mocap-gapfill", "--version"], cwd=work).stdout.strip()
    if shown != f"mocap-gapfill {version}":
        raise ReleaseError(f"{wheel.name}: mocap-gapfill --version printed {shown!r}")


def gapped_sample(target: Path) -> None:
    """The sample take with its left elbow and wrist markers missing for 0.5 s (a gap to fill)."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from core import read_c3d, write_c3d

    take = read_c3d(SAMPLE)
    positions = take.positions.copy()
    positions[100:160, take.indices(["LELB", "LWRA", "LWRB"])] = np.nan
    write_c3d(take.with_positions(positions), target, overwrite=True)


def missing_samples(path: Path) -> int:
    from core import read_c3d

    return int(read_c3d(path).missing.sum())


def check_in_bpy(zip_path: Path, take: Path, work: Path) -> str:
    """Install into a clean user folder of the bpy module (tests/blender_install's flow), fill, export."""
    out, user = work / "bpy_filled.c3d", work / "bpy_user"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    done = run([sys.executable, FLOW, zip_path, take, out, "AUTO"], env=env, cwd=work, timeout=900)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    result = json.loads(lines[-1][len("RESULT "):]) if lines else {}
    steps = [result.get(k) for k in ("install", "import", "fill", "export")]
    if steps != [["FINISHED"]] * 4 or not result.get("enabled"):
        raise ReleaseError(f"bpy: install / import / fill / export gave {steps}: {done.stdout[-2000:]}")
    if not Path(result["scipy"]).is_relative_to(user):
        raise ReleaseError(f"bpy: scipy came from {result['scipy']}, not from the zip's wheel")
    if missing_samples(out) != 0:
        raise ReleaseError(f"bpy: {missing_samples(out)} samples still missing after the fill")
    return f"bpy {result['blender']}"


def check_in_application(zip_path: Path, take: Path, work: Path) -> str:
    """Install with the application's own `--command extension install-file`, then the README's
    headless one-liner on the take. Returns what was checked, or raises Skip / ReleaseError."""
    import blender_app_leg as leg

    prefix, blender, where = leg.find_blender()
    user, out = work / "app_user", work / "app_filled.c3d"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["BLENDER_USER_RESOURCES"] = str(user)
    installed = run([*prefix, blender, "--command", "extension", "install-file", "-r", "user_default", "-e",
                     zip_path], env=env, cwd=ROOT, timeout=900)
    if 'Installed "mocap_gapfill"' not in installed.stdout:
        raise ReleaseError(f"{where}: install-file said {installed.stdout[-1500:]}")
    expr = (f"import bpy; bpy.ops.mocap_gapfill.import_c3d(filepath={str(take)!r}); "
            "bpy.ops.mocap_gapfill.fill_gaps(method='AUTO'); "
            f"bpy.ops.mocap_gapfill.export_c3d(filepath={str(out)!r})")
    run([*prefix, blender, "-b", "--python-exit-code", "1", "--python-expr", expr], env=env, cwd=ROOT,
        timeout=900)
    if not out.is_file() or missing_samples(out) != 0:
        raise ReleaseError(f"{where}: the exported take is missing or still has gaps")
    version = leg.blender_version([*prefix, blender])
    return f"Blender {'.'.join(map(str, version or ()))} ({where})"


def install_checks(zips: dict[str, Path], log) -> bool:
    """The linux zip in the bpy module and in the Blender application; False when one failed."""
    import blender_app_leg as leg

    ok = True
    with tempfile.TemporaryDirectory(prefix="mocap-gapfill-release-") as tmp:  # under /tmp: bound into the chroot
        work = Path(tmp)
        take = work / "gapped.c3d"
        gapped_sample(take)
        for name, check in (("bpy module", check_in_bpy), ("Blender application", check_in_application)):
            try:
                log(f"installed, filled and exported in {check(zips['linux-x64'], take, work)}")
            except leg.Skip as reason:
                log(f"SKIPPED the {name} install check: {reason}")
            except (ReleaseError, OSError, subprocess.TimeoutExpired) as error:
                log(f"FAILED the {name} install check: {error}")
                ok = False
    return ok


def release(dist: Path, *, install: bool = True, log=print) -> list[Path]:
    version = manifest_version()
    dist.mkdir(parents=True, exist_ok=True)
    for name in artefact_names(version) + ["SHA256SUMS"]:
        (dist / name).unlink(missing_ok=True)
    built = bx.build(list(bx.PLATFORMS), list(bx.PYTHONS), paths=bx.BuildPaths(dist=dist), log=log)
    zips = dict(zip(bx.PLATFORMS, built))
    sdist, wheel = build_python(ROOT, dist, ROOT / "out" / "release-tools")
    files = [dist / name for name in artefact_names(version)]
    sha256sums(files, dist / "SHA256SUMS")
    tool = bx.blender_ext_script()
    for platform, path in zips.items():
        check_zip(path, platform, tool, bx.blender_tags_file(tool))
    log(f"Blender's validator: {len(zips)} zips pass")
    with tempfile.TemporaryDirectory(prefix="mocap-gapfill-wheel-") as tmp:
        check_wheel(wheel, version, Path(tmp))
    log(f"{wheel.name}: installs into a fresh venv, mocap-gapfill --version = {version}")
    if install and not install_checks(zips, log):
        raise ReleaseError("an install check failed (above)")
    return files + [dist / "SHA256SUMS"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dist", type=Path, default=ROOT / "dist", help="output folder (default: dist/)")
    parser.add_argument("--no-install-checks", action="store_true",
                        help="skip installing the linux zip into bpy and the Blender application")
    args = parser.parse_args(argv)
    try:
        files = release(args.dist, install=not args.no_install_checks)
    except (ReleaseError, bx.BuildError, OSError, subprocess.TimeoutExpired) as error:
        print(f"release: {error}", file=sys.stderr)
        return 1
    print(f"release {manifest_version()} in {args.dist}:")
    for path in files:
        print(f"  {path.name:<48} {path.stat().st_size:>12,} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
