"""The Blender binary headless: the extension installer, the README's one-liner, batch_fill.py, bad input.

Everything runs as a user would type it: `blender --command extension install-file ...` into a
temporary user folder, then `blender -b ...` with that folder. The files Blender writes are read back
here with ezc3d, an independent reader.
"""
from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

from core.gaps import find_gaps

from .conftest import DATA, ROOT, output, real_take

pytestmark = [pytest.mark.blender, pytest.mark.slow]

ONE_LINER_TAKE = "Walking_Hybrid_1_1.c3d"   # 25 markers, 240 Hz, 49 gaps (23 % missing), real occlusions


def c3d_points(path: Path) -> tuple[list[str], np.ndarray]:
    """Labels and (frames, markers, 3) positions with NaN where missing, read by ezc3d."""
    import ezc3d
    c3d = ezc3d.c3d(str(path))
    points = np.asarray(c3d["data"]["points"][:3], float).transpose(2, 1, 0)
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"][0], float).T
    points[(residuals < 0) | np.all(points == 0, axis=2)] = np.nan
    return list(c3d["parameters"]["POINT"]["LABELS"]["value"]), points


def readme_one_liner() -> list[str]:
    """The arguments of the README's `blender -b ... --python-expr "..."` line, exactly."""
    m = re.search(r'^blender (-b .*--python-expr "[^"]+")$', (ROOT / "README.md").read_text(), re.M)
    assert m, "README.md has no `blender -b ... --python-expr \"...\"` line"
    return shlex.split(m.group(1))


def assert_clean_exit(proc, status=0):
    text = output(proc)
    assert proc.returncode == status, text[-4000:]
    assert "Traceback" not in text, text[-4000:]


def test_install_file_installs_the_zip_with_its_scipy_wheel(installed, app):
    user, proc = installed
    assert proc.returncode == 0, output(proc)
    assert 'Installed "mocap_gapfill"' in proc.stdout
    assert (user / "extensions" / "user_default" / "mocap_gapfill" / "__init__.py").is_file()
    site = user / "extensions" / ".local" / "lib" / f"python{app.python}" / "site-packages"
    assert (site / "scipy" / "__init__.py").is_file(), f"no scipy unpacked from the zip's wheel in {site}"


def test_the_add_on_loads_on_blenders_own_python_and_numpy(installed, app):
    """The numpy / Python check: the installed add-on imports and registers in this Blender."""
    user, _ = installed
    expr = ("import sys, bpy, numpy, scipy, addon_utils; m = 'bl_ext.user_default.mocap_gapfill'; "
            "print('ENV', sys.version.split()[0], numpy.__version__, numpy.__file__, scipy.__version__, "
            "scipy.__file__, bool(addon_utils.check(m)[1]), hasattr(bpy.ops.mocap_gapfill, 'fill_gaps'))")
    proc = app.run(["-b", "--python-expr", expr], user=user)
    assert_clean_exit(proc)
    line = next(line for line in proc.stdout.splitlines() if line.startswith("ENV "))
    python, numpy_version, numpy_file, scipy_version, scipy_file, loaded, registered = line.split()[1:]
    print(f"Blender {app.version}: Python {python}, numpy {numpy_version} ({numpy_file}), "
          f"scipy {scipy_version} ({scipy_file})")
    assert python.startswith(app.python + ".")
    assert Path(scipy_file).is_relative_to(user / "extensions" / ".local"), scipy_file
    assert loaded == registered == "True"


def test_readme_one_liner_fills_the_supported_gaps_of_a_real_take(installed, app, tmp_path):
    """Import -> Fill (Auto) -> Export: observed samples unchanged; what stays missing is what the
    fill could not support (edge gaps past the data, reported one by one); interior gaps up to 2 s
    filled at the trust target (95 % of their samples)."""
    user, _ = installed
    source = real_take(ONE_LINER_TAKE)
    shutil.copyfile(source, tmp_path / "take.c3d")
    proc = app.run(readme_one_liner(), user=user, cwd=tmp_path)
    assert_clean_exit(proc)
    summary = re.search(r"^(?:Info|Warning): Filled (\d+) of (\d+) gaps", proc.stdout, re.M)
    assert summary and int(summary.group(1)) > 0, proc.stdout[-3000:]
    if summary.group(1) != summary.group(2):
        # each gap left is a line of the Info log (the summary, a warning, says how many)
        assert re.search(r"^Info: .* frames \d+-\d+: ", proc.stdout, re.M), "no reason for an unfilled gap"

    labels, before = c3d_points(source)
    out_labels, after = c3d_points(tmp_path / "take_filled.c3d")
    assert out_labels == labels and after.shape == before.shape
    was_missing = np.isnan(before[..., 0])
    np.testing.assert_allclose(after[~was_missing], before[~was_missing], rtol=1e-6, atol=1e-3)
    rate = float(re.search(r"at (\d+) Hz", proc.stdout).group(1))
    interior = np.zeros_like(was_missing)
    for gap in find_gaps(was_missing):
        if gap.start > 0 and gap.stop < was_missing.shape[0] and gap.length <= 2 * rate:
            interior[gap.start:gap.stop, gap.marker] = True
    filled = interior & ~np.isnan(after[..., 0])
    assert interior.any() and filled.sum() >= 0.95 * interior.sum(), (filled.sum(), interior.sum())


def test_readme_one_liner_exits_non_zero_on_a_broken_file(installed, app, tmp_path):
    user, _ = installed
    (tmp_path / "take.c3d").write_bytes(real_take("squat.c3d").read_bytes()[:3000])
    proc = app.run(readme_one_liner(), user=user, cwd=tmp_path)
    assert proc.returncode == 1, output(proc)[-3000:]
    assert re.search(r"^Error: take\.c3d: parameter 'LABELS' .* runs past the end of the file$", proc.stdout, re.M), \
        output(proc)[-3000:]
    assert not (tmp_path / "take_filled.c3d").exists()


def test_readme_one_liner_fills_stay_near_the_take(installed, app, tmp_path):
    user, _ = installed
    source = real_take(ONE_LINER_TAKE)
    shutil.copyfile(source, tmp_path / "take.c3d")
    assert_clean_exit(app.run(readme_one_liner(), user=user, cwd=tmp_path))
    _, before = c3d_points(source)
    _, after = c3d_points(tmp_path / "take_filled.c3d")
    low, high = np.nanmin(before, axis=(0, 1)) - 1000, np.nanmax(before, axis=(0, 1)) + 1000
    filled = after[np.isnan(before[..., 0]) & ~np.isnan(after[..., 0])]
    assert filled.size and ((filled >= low) & (filled <= high)).all(), \
        f"filled samples reach {np.abs(filled).max():.3g} mm"


def test_batch_fill_writes_one_filled_file_per_real_take(installed, app, tmp_path):
    user, _ = installed
    inputs = DATA / "real_gaps"
    files = sorted(inputs.glob("*.c3d"))
    if not files:
        pytest.skip(f"real data not found: {inputs}")
    out = tmp_path / "filled"
    proc = app.run(["-b", "--python", ROOT / "scripts" / "batch_fill.py", "--", inputs, out, "--method", "auto"],
                   user=user, timeout=1200)
    print("\n".join(line for line in proc.stdout.splitlines() if re.match(r"\[\d+/\d+\]|\d+ files:", line)))
    assert_clean_exit(proc)
    n = len(files)
    for k, path in enumerate(files, 1):
        assert re.search(rf"^\[{k}/{n}\] {re.escape(path.name)}: \d+ gaps, \d+ filled \(\d+ samples\), "
                         rf"\d+ low confidence, \d+ not filled, [\d.]+ s -> {re.escape(str(out / path.name))}$", proc.stdout, re.M), \
            f"no progress line for {path.name}"
    assert re.search(rf"^{n} files: {n} written, 0 failed;", proc.stdout, re.M)
    assert sorted(p.name for p in out.iterdir()) == [p.name for p in files]
    for path in files:
        labels, before = c3d_points(path)
        out_labels, after = c3d_points(out / path.name)
        observed = ~np.isnan(before[..., 0])
        assert out_labels == labels and after.shape == before.shape, path.name
        np.testing.assert_allclose(after[observed], before[observed], rtol=1e-6, atol=1e-3, err_msg=path.name)


def test_batch_fill_reports_a_broken_file_in_one_line(installed, app, tmp_path):
    user, _ = installed
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "broken.c3d").write_bytes(real_take("squat.c3d").read_bytes()[:3000])
    proc = app.run(["-b", "--python", ROOT / "scripts" / "batch_fill.py", "--", folder, tmp_path / "out"],
                   user=user)
    assert_clean_exit(proc, status=1)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("[1/1] broken.c3d: error: ")]
    assert len(lines) == 1 and str(folder / "broken.c3d") in lines[0] and "end of the file" in lines[0], proc.stdout
    assert re.search(r"^1 files: 0 written, 1 failed;", proc.stdout, re.M)
    assert not (tmp_path / "out" / "broken.c3d").exists()


@pytest.mark.parametrize("args, message", [
    (["--method", "bogus"], "error: --method bogus: unknown fill method (choose from auto, "),
    (["--frobnicate"], "batch_fill.py: error: unrecognized arguments: --frobnicate"),
])
def test_batch_fill_rejects_a_bad_argument_in_one_line(installed, app, tmp_path, args, message):
    user, _ = installed
    proc = app.run(["-b", "--python", ROOT / "scripts" / "batch_fill.py", "--", DATA / "real_gaps",
                    tmp_path / "out", *args], user=user)
    assert_clean_exit(proc, status=2)
    errors = [line for line in output(proc).splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and errors[0].startswith(message), output(proc)
    assert "Imported" not in proc.stdout, "files were read before the argument was checked"
    assert not (tmp_path / "out").exists()


def test_bench_blender_runs_in_the_binary(installed, app):
    """scripts/bench_blender.py in the application, on the installed extension (one run per figure)."""
    user, _ = installed
    source = DATA / "c3d41" / "85_12.c3d"
    if not source.is_file():
        pytest.skip(f"real data not found: {source}")
    proc = app.run(["-b", "--python", ROOT / "scripts" / "use_installed_extension.py",
                    "--python", ROOT / "scripts" / "bench_blender.py", "--", "--repeats", "1"], user=user, timeout=1200)
    assert_clean_exit(proc)
    assert f"bpy {app.version}; source 85_12.c3d" in proc.stdout
    for figure in (r"import 72000 frames x 41 markers \(8,856,000 location keys\): operator work",
                   r"write back a fill of 1000 gaps \([\d,]+ samples, left arm, 6 markers\)",
                   r"write back a fill of 1000 gaps \([\d,]+ samples, all 41 markers\)",
                   r"gap list of 1000 gaps \(72000 frames x 41 markers\)",
                   r"gap list of 1000 gaps \(7200 frames x 41 markers\)"):
        assert re.search(figure, proc.stdout), f"{figure!r} missing:\n{proc.stdout[-3000:]}"
