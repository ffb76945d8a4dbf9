"""The real window: Blender under Xvfb (Mesa software OpenGL) with the extension, the sidebar at its
default width, fills started as the Fill panel's button starts them, Esc, a second take and a Graph
Editor (gui_session.py drives it). Checks what the window drew: the panels' own text, logged with its
time from their draw calls into the real UILayout, the list rows' text against their columns, and
screenshots that are not blank.

The trajectory overlay (Show Fills) is on: its draw code runs on the real GPU (Mesa llvmpipe).
With MOCAP_GAPFILL_SCREENSHOTS=DIR the two pictures are also saved there, scaled for the README.
"""
from __future__ import annotations

import json
import os
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from .conftest import output, real_take

pytestmark = [pytest.mark.blender, pytest.mark.slow]

SESSION = Path(__file__).with_name("gui_session.py")
SCREEN = (1600, 900)
DOCS_SCALE = 0.75
# The sidebar's width less a list row's: a row highlight of 204 of the 291 px of Blender 4.3's
# default sidebar under Xvfb (pixel scale 1.04), measured in this window's screenshot.
LIST_MARGIN_PX = 87
LABEL_PAD_PX = 16     # Blender clips a label's text this much narrower than its column (0.4 units each side)
FRAMES = re.compile(r"^\d+\u2013\d+$")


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
    data = real_take("squat.c3d").parents[1]
    proc = app.run(["-a", "-s", f"-screen 0 {SCREEN[0]}x{SCREEN[1]}x24", app.blender, "--factory-startup",
                    "--enable-event-simulate", "--window-geometry", "0", "0", *map(str, SCREEN),
                    "--python", SESSION, "--", extension_zip, data, out], program=["xvfb-run"], user=user, timeout=600)
    log_path = out / "session.json"
    assert log_path.is_file(), output(proc)[-4000:]
    log = json.loads(log_path.read_text())
    assert proc.returncode == 0 and "error" not in log, log.get("error") or output(proc)[-4000:]
    assert "Traceback" not in output(proc), output(proc)[-4000:]
    return log


def step(session, name) -> float:
    return next(t for label, t in session["steps"] if label == name)


def draws(session, cls, after=0.0, before=float("inf"), area="VIEW_3D"):
    return [d for d in session["draws"] if d["class"] == cls and d["area"] == area and after < d["t"] <= before]


def test_the_window_ran_the_installed_extension(session, app):
    assert session["blender"] == app.version and session["background"] is False
    assert session["install"] == session["import_squat"]["result"] == ["FINISHED"]
    assert session["esc_fill_started"] == session["fill_started"] == ["RUNNING_MODAL"]
    assert "/extensions/user_default/mocap_gapfill/" in session["addon_file"]
    gap = session["selected_gap"]
    assert gap["status"] == "FILLED" and gap["selected"] == [gap["marker"]]
    assert session["ui_scale"] == 1.0


def test_the_trajectory_overlay_drew_on_the_gpu(session):
    overlay = session["overlay"]
    assert overlay["errors"] == [] and overlay["draws"] > 0, overlay
    assert overlay["points"] > 0 and overlay["lines"] > 0, overlay  # the selected marker's track


def test_after_import_the_sidebar_shows_the_mocap_tab(session):
    assert session["tab_before_import"] != "Mocap" and session["tab_after_import"] == "Mocap", session
    assert "Mocap tab" in session["import_squat"]["reports"][-1]
    take = draws(session, "MOCAP_GAPFILL_PT_take", after=step(session, "imported"))[0]["text"]
    assert take[:4] == ["squat.c3d", "Markers: 53", "Frames: 2539 (1-2539)", "Rate: 120 Hz"], take


def test_the_panels_redraw_by_themselves_when_a_fill_ends(session):
    """Started as the panel's button starts it, then no input event: the Gaps and Take panels are
    drawn again within 1 s of the fill's end, with the new counts."""
    fill = session["fills"][1]   # the gaps an Esc left
    assert not fill["cancelled"] and 0 < fill["summary"]["gaps"] < 147, fill
    unfilled = fill["summary"]["not_filled"]
    gaps = draws(session, "MOCAP_GAPFILL_PT_gaps", after=fill["t"], before=fill["t"] + 1.0)
    assert gaps, f"no Gaps panel draw within 1 s of the fill's end ({fill['seconds']:.1f} s fill)"
    assert gaps[0]["text"][0].startswith(f"147 gaps, {unfilled} unfilled"), gaps[0]["text"]
    take = draws(session, "MOCAP_GAPFILL_PT_take", after=fill["t"], before=fill["t"] + 1.0)
    assert take and f"Gaps: 147, {unfilled} unfilled" in take[0]["text"], take[:1]
    print(f"fill {fill['seconds']:.2f} s, {fill['summary']['filled']} of {fill['summary']['gaps']} filled; "
          f"panel drawn {gaps[0]['t'] - fill['t']:.3f} s after its end")


def test_a_progress_bar_is_drawn_during_a_fill(session):
    fill = session["fills"][1]
    during = draws(session, "MOCAP_GAPFILL_PT_fill", after=step(session, "fill started"), before=fill["t"])
    bars = [line for d in during for line in d["text"] if line.startswith("[bar] ")]
    assert session["has_progress_bar"] and bars, [d["text"] for d in during][:3]
    counts = {line for line in bars if re.search(r"\d+ of \d+ gap events", line)}
    assert len(counts) >= 2, bars[:5]  # redrawn as the fill goes on, with no input event
    assert any("s left" in line for line in bars), bars[:5]
    assert any("Cancel (Esc)" in d["text"] for d in during)


def test_esc_stops_the_fill_within_half_a_second_and_keeps_what_is_done(session):
    """From the Esc press to the fill's end (keys written, list refreshed): 0.5 s, on a machine
    whose cores are not shared by more runnable processes than they can run (the allowance grows
    with the load per core: Esc waits for the main thread's turn, the gap event in progress and
    the fill's closing work all slow down with it)."""
    esc = session["esc"]
    fill = session["fills"][0]
    stop = esc["ended"] - esc["t"]
    assert fill["cancelled"] and 0 < esc["done"] < esc["total"], (esc, fill)
    summary = fill["summary"]
    assert 0 < summary["filled"] < summary["gaps"] and summary["cancelled"], summary
    assert fill["done"] < fill["total"]
    load = max(1.0, session["load"] / session["cores"])
    print(f"Esc at {esc['done']} of {esc['total']} gap events: stopped in {stop:.3f} s (seen after "
          f"{fill['esc_seen'] - esc['t']:.3f} s, work ended after {fill['work_ended'] - esc['t']:.3f} s) at "
          f"{fill['done']} events; {summary['filled']} of {summary['gaps']} gaps kept; load {load:.1f} per core")
    assert stop <= 0.5 * load, f"{stop:.3f} s from Esc to the end of the fill (load {load:.1f} per core)"


def test_the_summary_and_a_rows_reason_are_drawn(session):
    fill = session["fills"][1]["summary"]
    after = draws(session, "MOCAP_GAPFILL_PT_fill", after=session["fills"][1]["t"], before=step(session, "fill seen"))
    text = " ".join(after[-1]["text"])   # the box's lines are wrapped to the sidebar
    assert f"Filled {fill['filled']} of {fill['gaps']} gaps in {fill['seconds']:.1f} s" in text, text
    assert "Methods: pca " in text, text
    if fill["not_filled"]:
        assert f"{fill['not_filled']} not filled" in text, text
        for reason, count in json.loads(fill["reasons"]):
            assert " ".join(f"{count}: {reason}".split()) in text, (reason, text)
    chosen = session["selected_unfilled"]
    gaps = draws(session, "MOCAP_GAPFILL_PT_gaps", after=step(session, "selected unfilled"),
                 before=step(session, "screenshot"))
    drawn = " ".join(gaps[-1]["text"])
    assert "Why: " in drawn and " ".join(chosen["reason"].split()) in drawn, (chosen, gaps[-1]["text"])


def row_fits(row, width) -> list[str]:
    """What of a drawn row would be cut: each of marker and frames against its split column."""
    list_px = width - LIST_MARGIN_PX
    left, problems = 1.0, []
    for text, px, factor in zip(row["text"][:2], row["text_px"][:2], row["splits"][:2]):
        column = list_px * left * factor
        if px + LABEL_PAD_PX > column:
            problems.append(f"{text!r}: {px:.0f} px in a {column:.0f} px column")
        left *= 1.0 - factor
    return problems


@pytest.mark.parametrize("take, after, before, area", [("squat", "import squat", "fill started", "VIEW_3D"),
                                                       ("squat", "graph", "rolling", "GRAPH_EDITOR"),
                                                       ("03_rolling", "rolling", "end", "VIEW_3D")])
def test_the_gap_list_reads_at_the_default_sidebar_width(session, take, after, before, area):
    rows = draws(session, "MOCAP_GAPFILL_UL_gaps", after=step(session, after), before=step(session, before), area=area)
    assert rows, "no gap list row drawn"
    width = session["sidebar"]["width"] if area == "VIEW_3D" else session["graph_sidebar"]["width"]
    assert all(r["width"] == width for r in rows)
    for row in rows:
        assert len(row["text"]) >= 2 and FRAMES.match(row["text"][1]), row["text"]
        assert not row_fits(row, width), (row_fits(row, width), width)
    print(f"{take} ({area}): {len({tuple(r['text'][:2]) for r in rows})} rows drawn at {width} px, "
          f"longest marker {max(r['text_px'][0] for r in rows):.0f} px, frames {max(r['text_px'][1] for r in rows):.0f} px")


def test_import_report_panels_and_list_give_one_gap_count(session):
    report = session["import_rolling"]["reports"][-1]
    n = int(re.search(r", (\d+) gaps", report).group(1))
    assert session["rolling_rows"] == n, (report, session["rolling_rows"])
    later = step(session, "rolling")
    take = draws(session, "MOCAP_GAPFILL_PT_take", after=later)[-1]["text"]
    gaps = draws(session, "MOCAP_GAPFILL_PT_gaps", after=later)[-1]["text"]
    assert any(line.startswith(f"Gaps: {n}, ") for line in take), take
    assert gaps[0].startswith(f"{n} gaps, "), gaps
    unfilled = int(re.search(r"(\d+) unfilled", gaps[0]).group(1))
    assert f"Gaps: {n}, {unfilled} unfilled" in take
    assert session["rolling_gap_index"] == -1  # the previous take's selected row is not carried over
    print(f"03_rolling: {n} gaps in the report, the Take panel and the list; {unfilled} unfilled")


def test_each_jump_moves_the_playhead_on_and_shows_its_row(session):
    """Ctrl+Alt+Right (the keymap's operator in the viewport) eight times on 03_rolling, from its
    first frame: each jump makes another gap's row active (many gaps start on the first frame: each
    is reached in turn), the playhead never moves back, and the row made active is among the rows
    the list draws next."""
    jumps, steps = session["jumps"], [t for name, t in session["steps"] if name == "jump"]
    assert session["jump_results"] == [["FINISHED"]] * len(jumps) and len(jumps) == 8
    frames = [jump["frame"] for jump in jumps]
    rows = [jump["gap_index"] for jump in jumps]
    assert frames == sorted(frames) and len(set(rows)) == len(rows) and min(rows) >= 0, (frames, rows)
    for k, jump in enumerate(jumps):
        rows = draws(session, "MOCAP_GAPFILL_UL_gaps", after=steps[k], before=jump["t"])
        assert rows and jump["gap_index"] in {row["index"] for row in rows}, (k, jump)


def test_a_c3d_file_handler_accepts_the_3d_viewport(session):
    handler = session["file_handler"]
    assert handler["registered"] and ".c3d" in handler["extensions"].split(";"), handler
    assert handler["import"] == "mocap_gapfill.import_c3d"
    assert handler["poll_view3d"] and not handler["poll_properties"], handler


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

