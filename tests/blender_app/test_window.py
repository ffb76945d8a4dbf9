"""The real window: Blender under Xvfb (Mesa software OpenGL) with the extension, a filled take, the
Mocap sidebar and a Graph Editor (gui_session.py drives it). Checks what the window drew: the panels'
own text, logged from their draw calls into the real UILayout, and screenshots that are not blank.

The trajectory overlay (Show Fills) is on: its draw code runs on the real GPU (Mesa llvmpipe).
With MOCAP_GAPFILL_SCREENSHOTS=DIR the two pictures are also saved there, scaled for the README.
"""
from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from .conftest import output, real_take

pytestmark = [pytest.mark.blender, pytest.mark.slow]

SESSION = Path(__file__).with_name("gui_session.py")
TAKE = "nick_freeform_001.c3d"     # 53 markers, 120 Hz, 511 gaps
SCREEN = (1600, 900)
DOCS_SCALE = 0.75


def read_xwd(path: Path) -> np.ndarray:
    """(height, width, 3) uint8 RGB of an `xwd` dump (ZPixmap, 24/32 bits per pixel, as Xvfb writes)."""
    data = path.read_bytes()
    header = struct.unpack(">25I", data[:100])
    header_size, pixmap_format, depth, width, height = header[0], header[2], header[3], header[4], header[5]
    byte_order, bits_per_pixel, bytes_per_line, n_colors = header[7], header[11], header[12], header[19]
    assert pixmap_format == 2 and bits_per_pixel == 32 and depth == 24, f"{path}: unexpected XWD format {header[:13]}"
    rows = np.frombuffer(data, np.uint8, bytes_per_line * height, header_size + 12 * n_colors)
    pixels = rows.reshape(height, bytes_per_line)[:, :4 * width].reshape(height, width, 4)
    return pixels[..., [2, 1, 0]] if byte_order == 0 else pixels[..., [1, 2, 3]]


def crop(image: np.ndarray, left: int, top: int, width: int, height: int) -> np.ndarray:
    return image[top:top + height, left:left + width]


def light_pixels(image: np.ndarray) -> float:
    """Share of pixels much lighter than Blender's dark theme: text, icons, curves."""
    return float((image.min(axis=2) > 170).mean())


@pytest.fixture(scope="module")
def session(app, extension_zip, tmp_path_factory) -> dict:
    probe = app.run(["-c", "command -v xvfb-run && command -v xwd"], program=["sh"])
    if probe.returncode != 0:
        pytest.skip("xvfb-run or xwd is not installed where Blender is (Debian: xvfb, x11-apps)")
    out = tmp_path_factory.mktemp("window")
    user = tmp_path_factory.mktemp("window_user")
    take = real_take(TAKE)
    proc = app.run(["-a", "-s", f"-screen 0 {SCREEN[0]}x{SCREEN[1]}x24", app.blender, "--factory-startup",
                    "--enable-event-simulate", "--window-geometry", "0", "0", *map(str, SCREEN),
                    "--python", SESSION, "--", extension_zip, take, out], program=["xvfb-run"], user=user, timeout=600)
    log_path = out / "session.json"
    assert log_path.is_file(), output(proc)[-4000:]
    log = json.loads(log_path.read_text())
    assert proc.returncode == 0 and "error" not in log, log.get("error") or output(proc)[-4000:]
    assert "Traceback" not in output(proc), output(proc)[-4000:]
    return log


def test_the_window_ran_the_installed_extension(session, app):
    assert session["blender"] == app.version and session["background"] is False
    assert session["install"] == session["import"] == session["fill"] == ["FINISHED"]
    assert "/extensions/user_default/mocap_gapfill/" in session["addon_file"]
    gap = session["selected_gap"]
    assert gap["status"] == "FILLED" and gap["selected"] == [gap["marker"]]


def test_the_trajectory_overlay_drew_on_the_gpu(session):
    overlay = session["overlay"]
    assert overlay["errors"] == [] and overlay["draws"] > 0, overlay
    assert overlay["points"] > 0 and overlay["lines"] > 0, overlay  # the selected marker's track


def test_the_mocap_panels_drew_their_text_in_the_sidebar(session):
    assert session["sidebar"]["category"] == "Mocap"
    drawn = {}
    for draw in session["draws"]:
        assert (draw["area"], draw["region"]) == ("VIEW_3D", "UI"), draw
        drawn.setdefault(draw["class"], draw["text"])     # the first draw after the fill
    assert {"MOCAP_GAPFILL_PT_take", "MOCAP_GAPFILL_PT_gaps", "MOCAP_GAPFILL_PT_fill", "MOCAP_GAPFILL_UL_gaps"} <= set(drawn)
    take = drawn["MOCAP_GAPFILL_PT_take"]
    assert take[:4] == [TAKE, "Markers: 53", "Frames: 1101 (1-1101)", "Rate: 120 Hz"], take
    gaps = drawn["MOCAP_GAPFILL_PT_gaps"]
    assert gaps[0].startswith("511 gaps, ") and gaps[0].endswith(" unfilled"), gaps
    gap = session["selected_gap"]
    assert any(line.startswith(f"{gap['marker']} (") and f"frames {gap['frame_start']}-{gap['frame_end']}" in line
               for line in gaps), gaps
    assert f"Status: {gap['method']}" in " ".join(gaps)
    rows = [d["text"] for d in session["draws"] if d["class"] == "MOCAP_GAPFILL_UL_gaps"]
    assert any(row[0] == gap["marker"] and row[1] == f"{gap['frame_start']}\u2013{gap['frame_end']}" for row in rows)


@pytest.mark.parametrize("name", ["viewport", "graph"])
def test_screenshot_is_not_blank(session, name):
    capture = session["captures"][name]
    screen = read_xwd(Path(capture["xwd"]))
    assert screen.shape == (SCREEN[1], SCREEN[0], 3)
    area = crop(screen, capture["left"], capture["top"], capture["width"], capture["height"])
    assert area.shape[:2] == (capture["height"], capture["width"])
    colours = len(np.unique(area.reshape(-1, 3), axis=0))
    assert colours > 200 and area.std() > 10, f"{name}: {colours} colours, std {area.std():.1f}"
    assert light_pixels(area) > 0.002, f"{name}: nothing light drawn"
    if name == "viewport":
        sidebar = capture["sidebar"]
        panel = crop(screen, sidebar["x"], SCREEN[1] - sidebar["y"] - sidebar["height"], sidebar["width"],
                     sidebar["height"])
        assert light_pixels(panel) > 0.01, "the sidebar shows no text"
    else:   # the filled gap's generated keys, selected: drawn in Blender's selection orange
        assert session["graph_selected_keys"] > 0
        orange = (area[..., 0] > 200) & (area[..., 1] > 90) & (area[..., 1] < 190) & (area[..., 2] < 80)
        assert orange.sum() > 200, "the selected keys of the filled gap are not drawn"
    target = os.environ.get("MOCAP_GAPFILL_SCREENSHOTS")
    if target:
        from PIL import Image

        picture = Image.fromarray(np.ascontiguousarray(area))
        size = (round(area.shape[1] * DOCS_SCALE), round(area.shape[0] * DOCS_SCALE))
        picture = picture.resize(size, Image.LANCZOS).quantize(256, Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        picture.save(Path(target) / f"blender_{name}.png", optimize=True)     # a 256-colour PNG: ~35 kB

