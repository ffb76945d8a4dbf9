"""Add-on preferences: the prior library folders, building the prior, where its cache lives, and how
many gap events a fill runs at once."""
from __future__ import annotations

import os

import bpy
from bpy.props import CollectionProperty, IntProperty, StringProperty

from ..scene import library


class MOCAP_GAPFILL_PG_folder(bpy.types.PropertyGroup):
    path: StringProperty(name="Folder", subtype='DIR_PATH', description="A folder of C3D takes (searched recursively)")


class MOCAP_GAPFILL_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = library.ADDON

    library_folders: CollectionProperty(type=MOCAP_GAPFILL_PG_folder)
    # Blender keeps a changed value in the user preferences; the default follows the machine.
    workers: IntProperty(name="Workers", default=max(1, (os.cpu_count() or 2) - 1), min=1, soft_max=64,
                         description="Gap events a fill works on at once (threads); the result is the same "
                                     "for any number. Default: all cores but one")

    def draw(self, context):
        layout = self.layout
        box = layout.box()
        box.label(text="Prior Library", icon='ASSET_MANAGER')
        for index, item in enumerate(self.library_folders):
            row = box.row(align=True)
            row.prop(item, "path", text="")
            row.operator("mocap_gapfill.library_folder_remove", text="", icon='X').index = index
        box.operator("mocap_gapfill.library_folder_add", icon='ADD')
        row = box.row()
        row.enabled = len(self.library_folders) > 0
        row.operator("mocap_gapfill.build_prior", icon='FILE_REFRESH')
        box.label(text=library.summary())
        col = box.column(align=True)
        col.enabled = False
        col.label(text=f"Cache: {library.cache_path(create=False)}")
        box = layout.box()
        box.label(text="Fill", icon='MOD_SMOOTH')
        box.prop(self, "workers")


classes = (MOCAP_GAPFILL_PG_folder, MOCAP_GAPFILL_AP_preferences)

register, unregister = bpy.utils.register_classes_factory(classes)
