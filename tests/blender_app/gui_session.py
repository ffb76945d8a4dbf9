"""A windowed Blender session (under Xvfb), driven by timers once the window is up.

    blender --factory-startup --window-geometry 0 0 1600 900 --python gui_session.py -- ZIP TAKE OUT_DIR

Installs the extension zip into the user folder (BLENDER_USER_RESOURCES), imports TAKE, fills it with
AUTO, selects a marker with a filled gap (through the gap list, like a click on its row), opens the
3D Viewport's sidebar on the Mocap tab and saves screenshots of that area and of a Graph Editor.
While the window draws, every call of the add-on's panels' and gap list's draw functions is logged
with the text they put into the real ``UILayout``. Writes OUT_DIR/session.json and quits; on an
error it writes the error into session.json and quits with status 1.
"""
import json
import os
import subprocess
import sys
import traceback

import bpy

MODULE = "bl_ext.user_default.mocap_gapfill"
ZIP, TAKE, OUT = sys.argv[sys.argv.index("--") + 1:][:3]
LOG = {"blender": bpy.app.version_string, "background": bpy.app.background, "draws": [], "steps": [], "captures": {}}
TEXT_ARGS = ("text", "heading")


class LoggingLayout:
    """Forwards everything to the real UILayout; records the text of labels, buttons and props."""

    def __init__(self, layout, record):
        self._layout, self._record = layout, record

    def __getattr__(self, name):
        attr = getattr(self._layout, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            if name == "label":
                self._record.append(kwargs.get("text", args[0] if args else ""))
            elif name in ("operator", "prop", "menu", "popover") and kwargs.get("text"):
                self._record.append(kwargs["text"])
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


def log_draws(cls, method):
    original = getattr(cls, method)

    def panel_draw(self, context):
        record = []
        original(PanelProxy(self, LoggingLayout(self.layout, record)), context)
        LOG["draws"].append({"class": cls.__name__, "region": context.region.type,
                             "area": context.area.type, "text": record})

    # Blender passes a UIList's draw_item as many arguments as the function declares.
    n_args = original.__code__.co_argcount

    def list_draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0, flt_flag=0):
        record = []
        args = (self, context, LoggingLayout(layout, record), data, item, icon, active_data, active_propname,
                index, flt_flag)
        original(*args[:n_args])
        LOG["draws"].append({"class": cls.__name__, "region": context.region.type,
                             "area": context.area.type, "text": record})

    setattr(cls, method, panel_draw if method == "draw" else list_draw_item)


def area(kind):
    window = bpy.context.window_manager.windows[0]
    return window, next(a for a in window.screen.areas if a.type == kind)


def region(area_, kind="WINDOW"):
    return next(r for r in area_.regions if r.type == kind)


def install_and_setup():
    result = bpy.ops.extensions.package_install_files(filepath=ZIP, repo="user_default", enable_on_install=True)
    LOG["install"] = sorted(result)
    addon = sys.modules[MODULE]
    LOG["addon_file"] = addon.__file__
    panels = addon.ui.panels
    for name in dir(panels):
        cls = getattr(panels, name)
        if isinstance(cls, type) and issubclass(cls, bpy.types.Panel) and cls.__name__.startswith("MOCAP_GAPFILL_PT_"):
            log_draws(cls, "draw")
        elif isinstance(cls, type) and issubclass(cls, bpy.types.UIList):
            log_draws(cls, "draw_item")
    for obj in list(bpy.data.objects):       # the startup cube, camera and light
        bpy.data.objects.remove(obj)
    LOG["import"] = sorted(bpy.ops.mocap_gapfill.import_c3d(filepath=TAKE))
    LOG["fill"] = sorted(bpy.ops.mocap_gapfill.fill_gaps(method='AUTO'))
    settings = bpy.context.scene.mocap_gapfill
    scene = bpy.context.scene
    # The longest filled gap with data on both sides (an edge gap is an extrapolation).
    inner = [k for k, g in enumerate(settings.gaps) if g.status == 'FILLED'
             and scene.frame_start < g.frame_start and g.frame_end < scene.frame_end]
    index = max(inner, key=lambda k: settings.gaps[k].frame_end - settings.gaps[k].frame_start)
    window, view3d = area('VIEW_3D')
    for obj in settings.take.children:        # frame the whole body, then select like a user
        obj.select_set(True)
    with bpy.context.temp_override(window=window, area=view3d, region=region(view3d)):
        bpy.ops.view3d.view_selected()
    settings.gap_index = index                # what a click on the row does: select marker, move playhead
    gap = settings.gaps[index]
    bpy.context.scene.frame_set((gap.frame_start + gap.frame_end) // 2)
    LOG["selected_gap"] = {"marker": gap.marker, "frame_start": gap.frame_start, "frame_end": gap.frame_end,
                           "status": gap.status, "method": gap.method,
                           "selected": [o.name for o in bpy.context.selected_objects]}
    view3d.spaces.active.show_region_ui = True
    view3d.spaces.active.overlay.show_relationship_lines = False   # marker -> root lines hide the body
    settings.show_overlay = True              # the Show Fills toggle of the Take panel
    bpy.types.SpaceView3D.draw_handler_add(probe_overlay, (addon.ui.overlay,), 'WINDOW', 'POST_VIEW')
    LOG["steps"].append("setup")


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
    path = os.path.join(OUT, f"{name}_blender.png")   # kept to compare
    with bpy.context.temp_override(window=window, area=area_):
        bpy.ops.screen.screenshot_area(filepath=path)
    LOG["captures"][name]["blender_png"] = path


def session():
    """The user's steps; each `yield` gives the window time to redraw (0.5 s)."""
    window = bpy.context.window_manager.windows[0]
    window.event_simulate(type='ESC', value='PRESS')   # close the splash
    yield
    install_and_setup()
    yield
    window, view3d = area('VIEW_3D')
    sidebar = region(view3d, 'UI')
    # Ctrl+Wheel over the sidebar's tab strip (its right edge) cycles the tabs, as a user would.
    x, y = sidebar.x + sidebar.width - 8, sidebar.y + sidebar.height // 2
    window.event_simulate(type='MOUSEMOVE', value='NOTHING', x=x, y=y)
    for _ in range(8):
        yield
        if sidebar.active_panel_category == "Mocap":
            break
        window.event_simulate(type='WHEELDOWNMOUSE', value='PRESS', x=x, y=y, ctrl=True)
    window.event_simulate(type='MOUSEMOVE', value='NOTHING', x=view3d.x + 20, y=view3d.y + 20)
    LOG["sidebar"] = {"category": sidebar.active_panel_category,
                      **{k: getattr(sidebar, k) for k in ("x", "y", "width", "height")}}
    LOG["window"] = {k: getattr(window, k) for k in ("x", "y", "width", "height")}
    yield
    yield
    capture("viewport", view3d)
    LOG["captures"]["viewport"]["sidebar"] = dict(LOG["sidebar"])
    view3d.type = 'GRAPH_EDITOR'          # the same area shows the selected marker's curves
    yield
    window, graph = area('GRAPH_EDITOR')
    # Select the generated keys of the selected gap and frame them with a second of data each side.
    gap = LOG["selected_gap"]
    marker = bpy.context.view_layer.objects.active
    selected = 0
    for curve in sys.modules[MODULE + ".scene.anim_compat"].fcurves(marker):
        for key in curve.keyframe_points:
            key.select_control_point = key.select_left_handle = key.select_right_handle = (
                key.type == 'GENERATED' and gap["frame_start"] <= key.co.x <= gap["frame_end"])
            selected += key.select_control_point
    LOG["graph_selected_keys"] = selected
    curves = region(graph)
    window.event_simulate(type='MOUSEMOVE', value='NOTHING', x=curves.x + curves.width // 2,
                          y=curves.y + curves.height // 2)     # zoom about the middle of the view
    yield
    with bpy.context.temp_override(window=window, area=graph, region=curves):
        bpy.ops.graph.view_selected()
        bpy.ops.view2d.zoom_out(zoomfacx=0.35, zoomfacy=0.25)
    yield
    yield
    capture("graph", graph)


def finish(status):
    with open(os.path.join(OUT, "session.json"), "w") as f:
        json.dump(LOG, f, indent=1)
    sys.stdout.flush()
    os._exit(status)


STEPS = session()


def tick():
    try:
        next(STEPS)
    except StopIteration:
        finish(0)
    except Exception:
        LOG["error"] = traceback.format_exc()
        finish(1)
    return 0.5


bpy.app.timers.register(tick, first_interval=1.0)
