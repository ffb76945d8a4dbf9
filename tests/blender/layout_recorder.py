"""A recording stand-in for ``bpy.types.UILayout``: Blender cannot draw UI headless, so panels draw
into this and the tests read back what each panel would show."""
from __future__ import annotations


class OperatorProps:
    """What ``layout.operator`` returns: records the properties the panel sets on the button."""

    def __init__(self):
        object.__setattr__(self, "props", {})

    def __setattr__(self, name, value):
        self.props[name] = value

    def __getattr__(self, name):
        try:
            return self.props[name]
        except KeyError:
            raise AttributeError(name) from None


class Layout:
    """Records what is drawn, in order. ``share`` is the part of the root's width a layout gets: in a
    split the first item gets ``factor`` of it, the items after it the rest (as Blender lays it out;
    rows and columns are not divided further here)."""

    def __init__(self, records: list | None = None, kind: str = "layout", share: float = 1.0,
                 factor: float | None = None):
        self.records = records if records is not None else []
        self.kind = kind
        self.share = share
        self.factor = factor
        self.n_items = 0
        self.enabled = True
        self.active = True
        self.alert = False
        self.scale_x = self.scale_y = 1.0
        self.use_property_split = False
        self.use_property_decorate = True

    # containers
    def _item_share(self) -> float:
        """The width share of the next item placed directly in this layout."""
        self.n_items += 1
        if self.kind != "split":
            return self.share
        return self.share * (self.factor if self.n_items == 1 else 1.0 - self.factor)

    def _child(self, kind, factor=None):
        self.records.append(("container", kind))
        child = Layout(self.records, kind, self._item_share(), factor)
        child.alert = self.alert  # Blender's sub-layouts start with their parent's state
        return child

    def row(self, align=False, heading="", heading_ctxt="", translate=True):
        return self._child("row")

    def column(self, align=False, heading="", heading_ctxt="", translate=True):
        return self._child("column")

    def box(self):
        return self._child("box")

    def split(self, factor=0.0, align=False):
        return self._child("split", factor or 0.5)  # Blender: factor 0 means automatic (equal) columns

    def column_flow(self, columns=0, align=False):
        return self._child("column_flow")

    # items
    def label(self, text="", icon='NONE', **_):
        self.records.append(("label", text, icon, self._item_share(), self.alert))

    def operator(self, idname, text=None, icon='NONE', **_):
        props = OperatorProps()
        share = self._item_share()
        self.records.append(("operator", idname, text, props, icon, share, self.alert))
        return props

    def progress(self, text="", factor=0.0, type='BAR', **_):
        self._item_share()
        self.records.append(("progress", text, factor, type))

    def operator_menu_enum(self, idname, property, text=None, icon='NONE', **_):
        props = OperatorProps()
        self._item_share()
        self.records.append(("operator", idname, text, props))
        return props

    def prop(self, data, name, text=None, icon='NONE', expand=False, **_):
        self._item_share()
        self.records.append(("prop", name, text, data))

    def template_list(self, list_type, list_id, data, propname, active_data, active_propname, **_):
        self.records.append(("template_list", list_type, propname, active_propname))

    def separator(self, factor=1.0, **_):
        self.records.append(("separator",))

    # reading back
    def labels(self) -> list[str]:
        return [r[1] for r in self.records if r[0] == "label"]

    def label_records(self) -> list[tuple]:
        """(text, icon, share of the root's width, alert) of every label."""
        return [r[1:] for r in self.records if r[0] == "label"]

    def item_records(self) -> list[tuple]:
        """(text, icon, share, alert) of every label and operator button, in order."""
        return [r[1:] if r[0] == "label" else (r[2] or "", *r[4:]) for r in self.records
                if r[0] in ("label", "operator")]

    def text(self) -> str:
        return "\n".join(self.labels())

    def operators(self) -> dict:
        return {r[1]: r[3] for r in self.records if r[0] == "operator"}

    def props(self) -> list[str]:
        return [r[1] for r in self.records if r[0] == "prop"]

    def lists(self) -> list[tuple]:
        return [r[1:] for r in self.records if r[0] == "template_list"]
