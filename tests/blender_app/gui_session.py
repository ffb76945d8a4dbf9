"""A windowed Blender session (under Xvfb), driven by timers once the window is up.

    blender --factory-startup --enable-event-simulate --window-geometry 0 0 1600 900 \
        --python gui_session.py -- ZIP DATA_DIR OUT_DIR

What an animator does in the first hour, with the sidebar at Blender's default width: installs the
extension zip into the user folder (BLENDER_USER_RESOURCES), opens the sidebar, imports
real_gaps/squat.c3d from File > Import's operator, starts Fill Gaps the way the Fill panel's
button does (invoked in the sidebar) and then sends no input event while it runs; fills it again and
presses Esc part-way; selects a gap that was not filled; imports real_gaps/03_rolling.c3d; checks
the .c3d FileHandler; saves screenshots of the 3D Viewport and of a Graph Editor.

While the window draws, every call of the add-on's panels' and gap list's draw functions is logged
with the time and the text they put into the real ``UILayout`` (a progress bar as "[bar] <text>"),
the split factors of a list row, the region's width and each label's width in the UI font.
Writes OUT_DIR/session.json and quits; on an error it writes the error into session.json and quits
with status 1.
"""
import json
import os
import subprocess
import sys
import time
import traceback

import blf
import bpy

MODULE = "bl_ext.user_default.mocap_gapfill"
ZIP, DATA, OUT = sys.argv[sys.argv.index("--") + 1:][:3]
SQUAT = os.path.join(DATA, "real_gaps", "squat.c3d")
ROLLING = os.path.join(DATA, "real_gaps", "03_rolling.c3d")
LOG = {"blender": bpy.app.version_string, "background": bpy.app.background, "draws": [], "steps": [],
       "captures": {}, "fills": []}


def font_px(text):
    """Width of ``text`` in the UI's widget font at the current UI scale, in pixels."""
    style = bpy.context.preferences.ui_styles[0]
    blf.size(0, style.widget.points * bpy.context.preferences.system.ui_scale)
    return blf.dimensions(0, text)[0]


class LoggingLayout:
    """Forwards everything to the real UILayout; records the text of labels, buttons, props and
    progress bars, and the factors of splits."""

    def __init__(self, layout, record):
        self._layout, self._record = layout, record

    def __getattr__(self, name):
        attr = getattr(self._layout, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            text = self._record["text"]
            if name == "label":
                text.append(kwargs.get("text", args[0] if args else ""))
            elif name == "progress":
                text.append("[bar] " + kwargs.get("text", ""))
            elif name in ("operator", "prop", "menu", "popover") and kwargs.get("text"):
                text.append(kwargs["text"])
            elif name == "split":
                self._record["splits"].append(kwargs.get("factor", 0.0))
            result = attr(*args, **kwargs)
            return LoggingLayout(result, self._record) if isinstance(result, bpy.types.UILayout) else result
        return call

    def __setattr__(self, name, value):
        if name.startswith("_"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._layout, name, value)


class PanelProxy:
    """`self` for a panel's draw: the real panel, with `layout` replaced by the logging one."""

    def __init__(self, panel, layout):
        object.__setattr__(self, "_panel", panel)
        object.__setattr__(self, "layout", layout)

    def __getattr__(self, name):
        return getattr(self._panel, name)


def new_record(cls, context):
    return {"class": cls.__name__, "region": context.region.type, "area": context.area.type,
            "t": time.monotonic(), "width": context.region.width, "text": [], "splits": []}


def log_draws(cls, method):
    original = getattr(cls, method)

    def panel_draw(self, context):
        record = new_record(cls, context)
        original(PanelProxy(self, LoggingLayout(self.layout, record)), context)
        LOG["draws"].append(record)

    # Blender passes a UIList's draw_item as many arguments as the function declares.
    n_args = original.__code__.co_argcount

    def list_draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0, flt_flag=0):
        record = new_record(cls, context)
        args = (self, context, LoggingLayout(layout, record), data, item, icon, active_data, active_propname,
                index, flt_flag)
        original(*args[:n_args])
        record["text_px"] = [font_px(text) for text in record["text"]]
        LOG["draws"].append(record)

    setattr(cls, method, panel_draw if method == "draw" else list_draw_item)


def log_fills(fill_module):
    """Log when each fill's end (keys written, list refreshed, summary kept) has run, and its counts."""
    original = fill_module.finish

    def finish(context, plan, job, report=fill_module.print_report):
        result = original(context, plan, job, report)
        summary = plan.root.get("mocap_last_fill")
        LOG["fills"].append({"t": time.monotonic(), "seconds": job.seconds, "done": job.done, "total": job.total,
                             "work_ended": job.began + job.seconds - time.perf_counter() + time.monotonic(),
                             "esc_seen": None if job.cancelled_at is None else
                             job.cancelled_at - time.perf_counter() + time.monotonic(),
                             "cancelled": job.cancelled, "result": sorted(result),
                             "summary": summary.to_dict() if summary is not None else None})
        return result

    fill_module.finish = finish


def area(kind):
    window = bpy.context.window_manager.windows[0]
    return window, next(a for a in window.screen.areas if a.type == kind)


def region(area_, kind="WINDOW"):
    return next(r for r in area_.regions if r.type == kind)


def addon():
    return sys.modules[MODULE]


def install():
    result = bpy.ops.extensions.package_install_files(filepath=ZIP, repo="user_default", enable_on_install=True)
    LOG["install"] = sorted(result)
    LOG["addon_file"] = addon().__file__
    panels = addon().ui.panels
    for name in dir(panels):
        cls = getattr(panels, name)
        if isinstance(cls, type) and issubclass(cls, bpy.types.Panel) and cls.__name__.startswith("MOCAP_GAPFILL_PT_"):
            log_draws(cls, "draw")
        elif isinstance(cls, type) and issubclass(cls, bpy.types.UIList):
            log_draws(cls, "draw_item")
    log_fills(addon().operators.fill)
    LOG["has_progress_bar"] = "progress" in bpy.types.UILayout.bl_rna.functions
    for obj in list(bpy.data.objects):       # the startup cube, camera and light
        bpy.data.objects.remove(obj)


def import_take(path):
    """File > Import > C3D with the file chosen, in the 3D Viewport's window; returns the report."""
    window, view3d = area('VIEW_3D')
    reports = []
    with bpy.context.temp_override(window=window, area=view3d, region=region(view3d)):
        result = addon().operators.import_c3d.load(bpy.context, [path], report=lambda kind, text: reports.append(text))
    return {"result": sorted(result), "reports": reports}


def start_fill():
    """What the Fill panel's button does: Fill Gaps invoked in the sidebar (a modal job)."""
    window, view3d = area('VIEW_3D')
    with bpy.context.temp_override(window=window, area=view3d, region=region(view3d, 'UI')):
        return sorted(bpy.ops.mocap_gapfill.fill_gaps('INVOKE_DEFAULT'))


def running():
    return addon().scene.running.job()


def file_handler():
    handler = getattr(bpy.types, "MOCAP_GAPFILL_FH_c3d", None)
    if handler is None:
        return {"registered": False}
    window, view3d = area('VIEW_3D')
    out = {"registered": True, "extensions": handler.bl_file_extensions, "import": handler.bl_import_operator}
    with bpy.context.temp_override(window=window, area=view3d):
        out["poll_view3d"] = bool(handler.poll_drop(bpy.context))
    props = next(a for a in window.screen.areas if a.type == 'PROPERTIES')
    with bpy.context.temp_override(window=window, area=props):
        out["poll_properties"] = bool(handler.poll_drop(bpy.context))
    return out


def session():
    """The user's steps; each `yield` gives the window that many seconds to redraw."""
    window = bpy.context.window_manager.windows[0]
    window.event_simulate(type='ESC', value='PRESS')   # close the splash
    yield 0.5
    install()
    window, view3d = area('VIEW_3D')
    # No viewport anti-aliasing: under Xvfb's software GPU (llvmpipe) its accumulation re-renders the
    # viewport frame after frame for seconds after any change, 0.3-0.9 s a frame on a shared 2-core
    # machine, and every input (Esc too) waits for the frame in progress; a real GPU takes milliseconds.
    bpy.context.preferences.system.viewport_aa = 'OFF'
    view3d.spaces.active.show_region_ui = True      # N: the sidebar, at its default width, on its first tab
    view3d.spaces.active.overlay.show_relationship_lines = False   # marker -> root lines hide the body
    yield 0.5
    sidebar = region(view3d, 'UI')
    LOG["tab_before_import"] = sidebar.active_panel_category
    LOG["import_squat"] = import_take(SQUAT)
    LOG["steps"].append(("import squat", time.monotonic()))
    yield 1.0
    LOG["tab_after_import"] = sidebar.active_panel_category
    LOG["sidebar"] = {k: getattr(sidebar, k) for k in ("x", "y", "width", "height")}
    LOG["window"] = {k: getattr(window, k) for k in ("x", "y", "width", "height")}
    LOG["ui_scale"] = bpy.context.preferences.view.ui_scale             # the Resolution Scale preference
    LOG["pixel_scale"] = bpy.context.preferences.system.ui_scale        # with the display's DPI
    LOG["steps"].append(("imported", time.monotonic()))

    # Fill Gaps from the panel's button, with PCA chosen in the panel (seconds spent in ~120 gap
    # events: steps to see and an Esc to time); Esc part-way.
    bpy.context.scene.mocap_gapfill.method = 'PCA'
    yield 0.5
    LOG["esc_fill_started"] = start_fill()
    began = time.monotonic()
    while running() is not None and (running().total == 0 or running().done < 0.3 * running().total):
        if time.monotonic() - began > 120:
            break
        yield 0.02
    job = running()
    LOG["esc"] = {"t": time.monotonic(), "done": job.done if job else None, "total": job.total if job else None}
    window.event_simulate(type='ESC', value='PRESS')
    while running() is not None:
        yield 0.02
    LOG["esc"]["ended"] = time.monotonic()
    LOG["load"], LOG["cores"] = os.getloadavg()[0], os.cpu_count()
    yield 1.0

    # Again for the gaps left; no input event from the start until well after the fill has ended.
    LOG["fill_started"] = start_fill()
    LOG["steps"].append(("fill started", time.monotonic()))
    while running() is not None:
        yield 0.05
    yield 1.5
    LOG["steps"].append(("fill seen", time.monotonic()))

    # A gap that was not filled, as a click on its row selects it.
    settings = bpy.context.scene.mocap_gapfill
    reasons = [k for k, g in enumerate(settings.gaps) if g.reason]
    LOG["unfilled_rows"] = [{"marker": settings.gaps[k].marker, "status": settings.gaps[k].status,
                             "reason": settings.gaps[k].reason} for k in reasons]
    if reasons:
        settings.gap_index = reasons[0]        # what a click on the row does
        LOG["selected_unfilled"] = LOG["unfilled_rows"][0]
        LOG["steps"].append(("selected unfilled", time.monotonic()))
    yield 1.0
    LOG["file_handler"] = file_handler()

    # The screenshots: the longest filled inner gap selected, the trajectory overlay on.
    scene = bpy.context.scene
    inner = [k for k, g in enumerate(settings.gaps) if g.status == 'FILLED'
             and scene.frame_start < g.frame_start and g.frame_end < scene.frame_end]
    index = max(inner, key=lambda k: settings.gaps[k].frame_end - settings.gaps[k].frame_start)
    for obj in settings.take.children:        # frame the whole body, then select like a user
        obj.select_set(True)
    with bpy.context.temp_override(window=window, area=view3d, region=region(view3d)):
        bpy.ops.view3d.view_selected()
    settings.gap_index = index
    gap = settings.gaps[index]
    scene.frame_set((gap.frame_start + gap.frame_end) // 2)
    LOG["selected_gap"] = {"marker": gap.marker, "frame_start": gap.frame_start, "frame_end": gap.frame_end,
                           "status": gap.status, "method": gap.method,
                           "selected": [o.name for o in bpy.context.selected_objects]}
    settings.show_overlay = True              # the Show Fills toggle of the Take panel
    bpy.types.SpaceView3D.draw_handler_add(probe_overlay, (addon().ui.overlay,), 'WINDOW', 'POST_VIEW')
    LOG["steps"].append(("screenshot", time.monotonic()))
    yield 1.0
    capture("viewport", view3d)
    LOG["captures"]["viewport"]["sidebar"] = dict(LOG["sidebar"])
    view3d.type = 'GRAPH_EDITOR'          # the same area shows the selected marker's curves
    yield 0.5
    window, graph = area('GRAPH_EDITOR')
    graph_sidebar = region(graph, 'UI')
    graph.spaces.active.show_region_ui = True
    yield 0.5
    try:
        graph_sidebar.active_panel_category = "Mocap"
    except (AttributeError, TypeError, ValueError):
        pass
    # Select the generated keys of the selected gap and frame them with a second of data each side.
    marker = bpy.context.view_layer.objects.active
    selected = 0
    for curve in sys.modules[MODULE + ".scene.anim_compat"].fcurves(marker):
        for key in curve.keyframe_points:
            key.select_control_point = key.select_left_handle = key.select_right_handle = (
                key.type == 'GENERATED' and gap.frame_start <= key.co.x <= gap.frame_end)
            selected += key.select_control_point
    LOG["graph_selected_keys"] = selected
    curves = region(graph)
    with bpy.context.temp_override(window=window, area=graph, region=curves):
        bpy.ops.graph.view_selected()
        bpy.ops.view2d.zoom_out(zoomfacx=0.35, zoomfacy=0.25)
    LOG["steps"].append(("graph", time.monotonic()))
    yield 1.0
    LOG["graph_sidebar"] = {"category": graph_sidebar.active_panel_category, "width": graph_sidebar.width}
    capture("graph", graph)
    graph.type = 'VIEW_3D'
    yield 0.5

    # Another take: 03_rolling (its file fills some gaps itself).
    LOG["import_rolling"] = import_take(ROLLING)
    LOG["steps"].append(("rolling", time.monotonic()))
    yield 1.5
    LOG["rolling_rows"] = len(bpy.context.scene.mocap_gapfill.gaps)
    LOG["rolling_gap_index"] = bpy.context.scene.mocap_gapfill.gap_index
    LOG["steps"].append(("end", time.monotonic()))


def probe_overlay(overlay):
    """The add-on's overlay drawn once more from a draw handler of our own, on the real GPU
    (Mesa llvmpipe here): logs what it drew and any error (the add-on's handler only prints one)."""
    record = LOG.setdefault("overlay", {"draws": 0, "points": 0, "lines": 0, "errors": []})
    try:
        shape = overlay.geometry(bpy.context)
        overlay.draw()
    except Exception as error:  # logged for the test, which fails on it
        record["errors"].append(f"{type(error).__name__}: {error}")
        return
    record["draws"] += 1
    if shape is not None:
        record["points"], record["lines"] = len(shape.points), len(shape.lines)


def capture(name, area_):
    """The X server's copy of the window (xwd): Blender's own front-buffer screenshot reads black
    under Xvfb with Mesa llvmpipe. Records the area's rectangle, top-left origin, for cropping."""
    window = bpy.context.window_manager.windows[0]
    path = os.path.join(OUT, f"{name}.xwd")
    subprocess.run(["xwd", "-root", "-silent", "-out", path], check=True, timeout=60)
    LOG["captures"][name] = {"xwd": path, "left": window.x + area_.x,
                             "top": window.height - (area_.y + area_.height) + window.y,
                             "width": area_.width, "height": area_.height}


def finish(status):
    with open(os.path.join(OUT, "session.json"), "w") as f:
        json.dump(LOG, f, indent=1)
    sys.stdout.flush()
    os._exit(status)


STEPS = session()


def tick():
    try:
        return next(STEPS)
    except StopIteration:
        finish(0)
    except Exception:
        LOG["error"] = traceback.format_exc()
        finish(1)


bpy.app.timers.register(tick, first_interval=1.0)
