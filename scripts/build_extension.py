"""Build the Blender extension zips: download the scipy and threadpoolctl wheels, list them, pack per platform.

    python scripts/build_extension.py                    # all platforms, Python 3.11 and 3.13 (make extension)
    python scripts/build_extension.py --platform linux-x64 --python 3.11 --dist out/ext

Wheels go to wheels/ (git-ignored; files already there are reused, nothing is downloaded twice). A full
build (every platform and Python) rewrites the `wheels = [...]` list of blender_manifest.toml when the
downloaded files differ from it. The zips are built by Blender's own `blender_ext.py build
--split-platforms` (shipped in the bpy wheel) from a staging copy of the add-on in out/, so a partial
build never needs the wheels of the platforms it leaves out.
"""
from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = "blender_manifest.toml"
# Wheels packed into the zip. numpy is bundled with Blender: never packed. ezc3d is not packed either:
# core reads/writes C3D itself (core/c3d_format.py); ezc3d is only the tests' independent reader.
PACKAGES = ("scipy",)
# Pure-Python wheels (py3-none-any): one file packed into every platform's zip. threadpoolctl limits
# BLAS threads inside fills (core/threads.py).
PURE_PACKAGES = ("threadpoolctl",)
PYTHONS = ("3.11", "3.13")             # Blender 4.2-5.0 use 3.11, Blender 5.1+ 3.13
# Blender platform -> pip platform tags. pip expands a macOS tag to every older macOS version, but not
# manylinux tags, so those are listed. Blender 4.2 itself needs glibc 2.28 and macOS 11.2.
PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_12_0_arm64",),
    "macos-x64": ("macosx_11_0_x86_64",),
}
# Source-tree entries that never belong to a staging copy (large, or build products).
STAGE_SKIP = {".git", "wheels", "dist", "out", "__pycache__", ".pytest_cache", ".hypothesis"}


class BuildError(Exception):
    """A step failed; the message says which and why."""


def pinned_versions(requirements: Path, packages=PACKAGES) -> dict[str, str]:
    """`name==version` pins of `packages` in a requirements file (the same versions as the dev venv)."""
    pins = {}
    for line in requirements.read_text().splitlines():
        m = re.match(r"\s*([A-Za-z0-9_.-]+)\s*==\s*([^\s;#]+)", line)
        if m and m.group(1).lower() in packages:
            pins[m.group(1).lower()] = m.group(2)
    missing = [p for p in packages if p not in pins]
    if missing:
        raise BuildError(f"{requirements}: no '==' pin for {', '.join(missing)}")
    return pins


def wheel_platform(filename: str) -> str | None:
    """The Blender platform of a wheel file name (None for platforms we do not build)."""
    tag = filename[:-len(".whl")].split("-")[-1]
    if "x86_64" in tag and "linux" in tag:
        return "linux-x64"
    if tag == "win_amd64":
        return "windows-x64"
    if tag.startswith("macosx_") and tag.endswith(("_arm64", "_universal2")):
        return "macos-arm64"
    if tag.startswith("macosx_") and tag.endswith("_x86_64"):
        return "macos-x64"
    return None


def find_wheel(wheels_dir: Path, package: str, version: str, python: str, platform: str) -> Path | None:
    """An already downloaded wheel for this package, version, CPython version and Blender platform."""
    cp = "cp" + python.replace(".", "")
    for path in sorted(wheels_dir.glob(f"{package}-{version}-{cp}-{cp}-*.whl")):
        if wheel_platform(path.name) == platform:
            return path
    return None


def download_wheel(wheels_dir: Path, package: str, version: str, python: str, platform: str) -> Path:
    """The wheel from wheels/ if present, else `pip download` it (binary only, no dependencies)."""
    if (found := find_wheel(wheels_dir, package, version, python, platform)) is not None:
        return found
    cp = "cp" + python.replace(".", "")
    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
           "--only-binary=:all:", "--no-deps", "--implementation", "cp", "--python-version", python,
           "--abi", cp, "--dest", str(wheels_dir)]
    for tag in PLATFORMS[platform]:
        cmd += ["--platform", tag]
    cmd.append(f"{package}=={version}")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    found = find_wheel(wheels_dir, package, version, python, platform)
    if proc.returncode != 0 or found is None:
        reason = (proc.stderr.strip().splitlines() or ["no matching file was downloaded"])[-1]
        raise BuildError(f"no {package}=={version} wheel for {platform}, Python {python}: {reason}")
    return found


def download_pure_wheel(wheels_dir: Path, package: str, version: str) -> Path:
    """A pure-Python wheel (``py3-none-any``) from wheels/ if present, else `pip download` it."""
    pattern = f"{package}-{version}-py3-none-any.whl"
    if (wheels_dir / pattern).is_file():
        return wheels_dir / pattern
    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
           "--only-binary=:all:", "--no-deps", "--dest", str(wheels_dir), f"{package}=={version}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not (wheels_dir / pattern).is_file():
        reason = (proc.stderr.strip().splitlines() or ["no matching file was downloaded"])[-1]
        raise BuildError(f"no {package}=={version} pure-Python wheel: {reason}")
    return wheels_dir / pattern


def manifest_wheels(manifest_text: str) -> list[str]:
    """The `wheels = [...]` entries of a manifest's text."""
    m = re.search(r"^wheels\s*=\s*\[(.*?)\]", manifest_text, re.S | re.M)
    return re.findall(r'"([^"]+)"', m.group(1)) if m else []


def with_wheels(manifest_text: str, wheels: list[str], platforms: list[str] | None = None) -> str:
    """The manifest text with its `wheels` (and optionally `platforms`) list replaced."""
    block = "wheels = [\n" + "".join(f'  "{w}",\n' for w in wheels) + "]"
    text, n = re.subn(r"^wheels\s*=\s*\[.*?\]", lambda _: block, manifest_text, count=1, flags=re.S | re.M)
    if n == 0:
        raise BuildError(f"{MANIFEST}: no 'wheels = [...]' list to fill in")
    if platforms is not None:
        line = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]"
        text, n = re.subn(r"^platforms\s*=\s*\[.*?\]", lambda _: line, text, count=1, flags=re.S | re.M)
        if n == 0:
            raise BuildError(f"{MANIFEST}: no 'platforms = [...]' list to fill in")
    return text


def blender_ext_script(override: str | None = None) -> Path:
    """Blender's extension tool inside the installed bpy wheel (found without importing bpy)."""
    if override:
        return Path(override)
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("the bpy module is not installed (run `make venv`); it ships blender_ext.py")
    for location in spec.submodule_search_locations:
        hits = sorted(Path(location).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
        if hits:
            return hits[-1]
    raise BuildError("blender_ext.py not found inside the installed bpy module")


def blender_tags_file(blender_ext: Path) -> Path | None:
    """Blender's list of allowed extension tags, beside blender_ext.py in the same bpy."""
    scripts = blender_ext.parents[3]
    path = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    return path if path.is_file() else None


def stage_source(source: Path, stage: Path, wheels: list[Path], manifest_text: str) -> None:
    """Copy the add-on tree to `stage` with just `wheels` and the given manifest."""
    if stage.exists():
        shutil.rmtree(stage)
    ignore_top = STAGE_SKIP | {p.name for p in source.iterdir() if p.name.startswith(".venv")}

    def ignore(directory: str, names: list[str]) -> set[str]:
        skip = {n for n in names if n in ("__pycache__", ".pytest_cache", ".hypothesis")}
        if Path(directory) == source:
            skip |= {n for n in names if n in ignore_top}
        return skip

    shutil.copytree(source, stage, ignore=ignore)
    (stage / "wheels").mkdir()
    for wheel in wheels:
        target = stage / "wheels" / wheel.name
        try:
            target.hardlink_to(wheel)        # wheels are large: link, do not copy, when we can
        except OSError:
            shutil.copy2(wheel, target)
    (stage / MANIFEST).write_text(manifest_text)


def run_blender_ext(blender_ext: Path, *args: str) -> None:
    proc = subprocess.run([sys.executable, str(blender_ext), *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"blender_ext.py {args[0]} failed:\n{(proc.stdout + proc.stderr).strip()}")


@dataclass(frozen=True)
class BuildPaths:
    """Where a build reads and writes: the add-on `source`, downloaded `wheels`, the zips' `dist`
    and the `stage` copy (defaults under `source`: wheels/, dist/, out/extension-stage/)."""

    source: Path = ROOT
    wheels: Path | None = None
    dist: Path | None = None
    stage: Path | None = None


def build(platforms: list[str], pythons: list[str], *, paths: BuildPaths = BuildPaths(),
          update_manifest: bool | None = None, blender_ext: str | None = None, log=print) -> list[Path]:
    """Download the wheels, build one zip per platform into `paths.dist`; returns the zip paths."""
    source = paths.source
    wheels_dir = paths.wheels or source / "wheels"
    dist = paths.dist or source / "dist"
    stage = paths.stage or source / "out" / "extension-stage" / "mocap_gapfill"
    unknown = [p for p in platforms if p not in PLATFORMS]
    if unknown:
        raise BuildError(f"unknown platform {', '.join(unknown)} (choose from {', '.join(PLATFORMS)})")
    full = set(platforms) == set(PLATFORMS) and set(pythons) == set(PYTHONS)
    update_manifest = full if update_manifest is None else update_manifest

    wheels_dir.mkdir(parents=True, exist_ok=True)
    wheels = []
    for package, version in pinned_versions(source / "requirements.txt").items():
        for python in pythons:
            for platform in platforms:
                wheels.append(download_wheel(wheels_dir, package, version, python, platform))
    for package, version in pinned_versions(source / "requirements.txt", PURE_PACKAGES).items():
        wheels.append(download_pure_wheel(wheels_dir, package, version))
    listed = sorted(f"./wheels/{w.name}" for w in wheels)
    log(f"wheels: {len(wheels)} in {wheels_dir} ({sum(w.stat().st_size for w in wheels) / 1e6:.0f} MB)")

    manifest_path = source / MANIFEST
    manifest_text = manifest_path.read_text()
    if update_manifest and manifest_wheels(manifest_text) != listed:
        manifest_text = with_wheels(manifest_text, listed)
        manifest_path.write_text(manifest_text)
        log(f"updated the wheels list in {manifest_path}")

    tool = blender_ext_script(blender_ext)
    tags = blender_tags_file(tool)
    stage_source(source, stage, wheels, with_wheels(manifest_text, listed, platforms))
    dist.mkdir(parents=True, exist_ok=True)
    args = ["build", "--source-dir", str(stage), "--output-dir", str(dist), "--split-platforms"]
    if tags is not None:
        args.append(f"--valid-tags={tags}")
    run_blender_ext(tool, *args)
    version = re.search(r'^version\s*=\s*"([^"]+)"', manifest_text, re.M).group(1)
    zips = [dist / f"mocap_gapfill-{version}-{p.replace('-', '_')}.zip" for p in platforms]
    missing = [z.name for z in zips if not z.is_file()]
    if missing:
        raise BuildError(f"blender_ext.py did not write {', '.join(missing)}")
    for z in zips:
        log(f"built {z} ({z.stat().st_size / 1e6:.1f} MB)")
    return zips


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="Blender platform to build (repeatable; default: all)")
    parser.add_argument("--python", action="append", choices=PYTHONS,
                        help="CPython version of the wheels (repeatable; default: all)")
    parser.add_argument("--wheels", type=Path, help="wheel download folder (default: wheels/)")
    parser.add_argument("--dist", type=Path, help="output folder for the zips (default: dist/)")
    parser.add_argument("--blender-ext", help="path of blender_ext.py (default: the one in the bpy wheel)")
    args = parser.parse_args(argv)
    try:
        build(args.platform or list(PLATFORMS), args.python or list(PYTHONS),
              paths=BuildPaths(wheels=args.wheels, dist=args.dist), blender_ext=args.blender_ext)
    except (BuildError, OSError) as exc:
        print(f"build_extension: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
