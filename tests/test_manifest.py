"""blender_manifest.toml passes Blender's own validator and lists the wheels `make extension` packs."""
from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import build_extension as bx  # noqa: E402

MANIFEST = ROOT / "blender_manifest.toml"


def blender_ext() -> tuple[Path, Path | None]:
    try:
        tool = bx.blender_ext_script()
    except bx.BuildError as exc:
        pytest.skip(str(exc))
    return tool, bx.blender_tags_file(tool)


def validate(source: Path) -> subprocess.CompletedProcess:
    tool, tags = blender_ext()
    assert tags is not None, "Blender's tags list not found beside blender_ext.py"
    return subprocess.run([sys.executable, str(tool), "validate", str(source), f"--valid-tags={tags}"],
                          capture_output=True, text=True, timeout=60)


def test_blender_validator_accepts_the_checkout():
    # Blender's validator does not open the wheel files, so this passes in a clean clone (wheels/ empty).
    proc = validate(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success" in proc.stdout


@pytest.mark.parametrize("line, bad", [
    ('tags = ["Animation", "Import-Export"]', 'tags = ["Animation", "Gap Filling"]'),
    ('id = "mocap_gapfill"', 'id = "mocap-gapfill"'),
    ('blender_version_min = "4.2.0"', 'blender_version_min = "4.2"'),
])
def test_blender_validator_rejects_a_broken_copy(tmp_path, line, bad):
    # The same run on a copy with one bad field must fail: the check above can fail.
    text = MANIFEST.read_text()
    assert line in text
    (tmp_path / "blender_manifest.toml").write_text(text.replace(line, bad))
    (tmp_path / "__init__.py").write_text("def register():\n    pass\n\n\ndef unregister():\n    pass\n")
    assert validate(tmp_path).returncode != 0


def test_manifest_fields():
    m = tomllib.loads(MANIFEST.read_text())
    assert (m["id"], m["name"], m["type"], m["version"]) == ("mocap_gapfill", "Mocap Gap Fill", "add-on", "0.2.0")
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert m["permissions"]["files"]
    assert set(m["platforms"]) == set(bx.PLATFORMS)
    for pattern in ("/tests/", "/scripts/", ".*", "__pycache__/", "/wheels/", "/dist/", "/out/"):
        assert pattern in m["build"]["paths_exclude_pattern"]


def test_only_scipy_and_threadpoolctl_are_packed():
    # core does its own C3D I/O: ezc3d stays pinned in requirements.txt (the tests' reference reader)
    # but its native wheel must not go into the extension.
    assert bx.PACKAGES == ("scipy",) and bx.PURE_PACKAGES == ("threadpoolctl",)
    assert bx.pinned_versions(ROOT / "requirements.txt", ("scipy", "ezc3d"))["ezc3d"], "ezc3d pin for the tests"
    assert list(bx.pinned_versions(ROOT / "requirements.txt")) == ["scipy"]
    names = {Path(w).name.split("-")[0] for w in tomllib.loads(MANIFEST.read_text())["wheels"]}
    assert names == {"scipy", "threadpoolctl"}, f"other packed wheels: {sorted(names - {'scipy', 'threadpoolctl'})}"


def test_manifest_lists_one_wheel_per_package_python_and_platform():
    # What `make extension` downloads: the scipy pinned in requirements.txt, for every Python and
    # platform, and one pure-Python threadpoolctl wheel for all of them.
    wheels = tomllib.loads(MANIFEST.read_text())["wheels"]
    pure = [w for w in wheels if w.endswith("-py3-none-any.whl")]
    pure_pins = bx.pinned_versions(ROOT / "requirements.txt", bx.PURE_PACKAGES)
    assert pure == [f"./wheels/{n}-{v}-py3-none-any.whl" for n, v in pure_pins.items()]
    wheels = [w for w in wheels if w not in pure]
    pins = bx.pinned_versions(ROOT / "requirements.txt")
    assert not any(name.startswith("numpy") for name in wheels), "numpy ships with Blender"
    assert len(wheels) == len(bx.PYTHONS) * len(bx.PLATFORMS) == 8
    seen = {}
    for path in wheels:
        assert path.startswith("./wheels/") and path.endswith(".whl")
        name, version, python, abi, _ = Path(path).name[:-4].split("-", 4)
        assert name in pins, f"{path}: {name} is not a packed package ({', '.join(bx.PACKAGES)})"
        assert pins[name] == version, f"{path} does not match requirements.txt ({name}=={pins[name]}): run `make extension`"
        assert python == abi
        key = (name, python, bx.wheel_platform(Path(path).name))
        assert key not in seen, f"{path} and {seen[key]} are for the same platform"
        seen[key] = path
    expected = {(n, "cp" + py.replace(".", ""), p) for n in bx.PACKAGES for py in bx.PYTHONS for p in bx.PLATFORMS}
    assert set(seen) == expected


@pytest.mark.parametrize("filename, platform", [
    ("scipy-1.15.3-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl", "linux-x64"),
    ("ezc3d-1.7.2-cp313-cp313-manylinux_2_24_x86_64.manylinux_2_28_x86_64.whl", "linux-x64"),
    ("scipy-1.15.3-cp311-cp311-win_amd64.whl", "windows-x64"),
    ("scipy-1.15.3-cp311-cp311-macosx_12_0_arm64.whl", "macos-arm64"),
    ("ezc3d-1.7.2-cp311-cp311-macosx_10_9_x86_64.whl", "macos-x64"),
    ("scipy-1.15.3-cp311-cp311-manylinux_2_17_aarch64.manylinux2014_aarch64.whl", None),
    ("scipy-1.15.3-cp311-cp311-win32.whl", None),
])
def test_wheel_platform(filename, platform):
    assert bx.wheel_platform(filename) == platform


def test_with_wheels_rewrites_only_the_lists():
    text = MANIFEST.read_text()
    new = bx.with_wheels(text, ["./wheels/a-1-cp311-cp311-win_amd64.whl"], ["windows-x64"])
    assert bx.manifest_wheels(new) == ["./wheels/a-1-cp311-cp311-win_amd64.whl"]
    parsed, old = tomllib.loads(new), tomllib.loads(text)
    assert parsed["platforms"] == ["windows-x64"]
    assert {k: v for k, v in parsed.items() if k not in ("wheels", "platforms")} == \
           {k: v for k, v in old.items() if k not in ("wheels", "platforms")}
    assert bx.with_wheels(new, bx.manifest_wheels(text), old["platforms"]) == text


def test_pinned_versions_requires_pins(tmp_path):
    req = tmp_path / "requirements.txt"
    # The reader stays general: any package list, not just the packed scipy.
    both = ("scipy", "ezc3d")
    req.write_text("# comment\nscipy==1.15.3\nezc3d>=1.7\n")
    with pytest.raises(bx.BuildError, match="ezc3d"):
        bx.pinned_versions(req, both)
    assert bx.pinned_versions(req) == {"scipy": "1.15.3"}
    req.write_text("scipy==1.15.3  # pinned\nezc3d == 1.7.2\nnumpy==1.26.4\n")
    assert bx.pinned_versions(req, both) == {"scipy": "1.15.3", "ezc3d": "1.7.2"}
    req.write_text("ezc3d==1.7.2\n")
    with pytest.raises(bx.BuildError, match="scipy"):
        bx.pinned_versions(req)


# What the Blender extensions platform asks of an add-on (docs/design.md#release): the manifest's
# required fields, a short tagline and permission reason, no network use, dependencies only as the
# bundled wheels (nothing installed or put on sys.path at run time), imports relative to the add-on.
REQUIRED = ("schema_version", "id", "version", "name", "tagline", "maintainer", "type",
            "blender_version_min", "license")
NETWORK_OR_INSTALL = re.compile(
    r"^\s*(?:import|from)\s+(socket|ssl|urllib|http|requests|ftplib|smtplib|xmlrpc|subprocess|pip|ensurepip|"
    r"dask|distributed)\b|\bsys\.path\b|\bsite\.addsitedir\b", re.M)


def zipped_python_files() -> list[Path]:
    """The .py files `make extension` packs, by Blender's own matcher and the manifest's patterns."""
    tool, _ = blender_ext()
    sys.path.insert(0, str(tool.parent))
    try:
        import blender_ext as ext
    finally:
        sys.path.remove(str(tool.parent))
    patterns = ext.PathPatternMatch(tomllib.loads(MANIFEST.read_text())["build"]["paths_exclude_pattern"])
    files = []
    for path in ROOT.rglob("*.py"):
        relative = path.relative_to(ROOT)
        parents = [Path(*relative.parts[:i]).as_posix() + "/" for i in range(1, len(relative.parts))]
        if any(p.startswith(".venv") for p in relative.parts):
            continue
        if not any(patterns.test_path(p) for p in parents) and not patterns.test_path(relative.as_posix()):
            files.append(path)
    return files


def test_manifest_has_what_the_extensions_platform_requires():
    m = tomllib.loads(MANIFEST.read_text())
    assert all(m.get(field) for field in REQUIRED)
    assert len(m["tagline"]) <= 64 and not m["tagline"].endswith((".", "!", "?"))
    assert set(m["permissions"]) == {"files"}, "the add-on only reads and writes files: no network permission"
    reason = m["permissions"]["files"]
    assert len(reason) <= 64 and not reason.endswith(".")


def test_the_zipped_add_on_uses_no_network_installs_nothing_and_imports_relatively():
    files = zipped_python_files()
    names = {f.relative_to(ROOT).as_posix() for f in files}
    assert {"__init__.py", "core/fill.py", "operators/fill.py", "ui/panels.py"} <= names
    assert not names & {"core/batch.py", "core/__main__.py", "core/evaluate.py", "core/oracle.py"}
    assert not [n for n in names
                if n.startswith(("core/cli/", "core/benchmarks/", "core/evaluation/", "tests/", "scripts/"))]
    bad = [f"{f.relative_to(ROOT)}: {m.group(0).strip()}" for f in files
           for m in [NETWORK_OR_INSTALL.search(f.read_text())] if m]
    assert not bad, bad
    absolute = [f"{f.relative_to(ROOT)}" for f in files
                if re.search(r"^\s*(?:from|import)\s+(core|operators|ui|scene)\b", f.read_text(), re.M)]
    assert not absolute, f"absolute imports of the add-on's own packages: {absolute}"


def test_zipped_modules_do_not_import_what_the_zip_leaves_out():
    # A module left out of the zip (command line, batch, evaluation) must not be imported at the top of
    # one inside it (importing it would fail in Blender); inside a function only the command line calls
    # (core.shoot's batch tasks), it may.
    left_out = ("cli", "benchmarks", "batch", "evaluate", "oracle", "__main__", "_version")
    files = zipped_python_files()
    pattern = re.compile(rf"^from\s+\.+(?:core\.)?({'|'.join(left_out)})\b|^from\s+\.+(?:core)?\s+import\s+"
                         rf"({'|'.join(left_out)})\b", re.M)
    bad = [f"{f.relative_to(ROOT)}: {m.group(0).strip()}" for f in files for m in pattern.finditer(f.read_text())]
    assert not bad, bad
