"""The "MoCap" tab of the 3D Viewport sidebar."""

import bpy

from .operators import (PROP_FLAGGED, PROP_SUIT, MOCAP_OT_export, MOCAP_OT_import_markers,
                        MOCAP_OT_solve_onto_armature, MOCAP_OT_solve_selected)


class MOCAP_PT_main(bpy.types.Panel):
    bl_idname = "MOCAP_PT_main"
    bl_label = "MoCap"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "MoCap"

    def draw(self, context):
        settings = context.scene.mocap_settings
        layout = self.layout
        col = layout.column(align=True)
        col.prop(settings, "units")
        col.prop(settings, "update_scene_fps")
        col.prop(settings, "keyframes")
        op = col.operator(MOCAP_OT_import_markers.bl_idname, icon="IMPORT")
        op.units = settings.units
        op.update_scene_fps = settings.update_scene_fps
        op.keyframes = settings.keyframes

        col = layout.column(align=True)
        col.prop(settings, "model_path")
        col.prop(settings, "clean_markers")
        op = col.operator(MOCAP_OT_solve_selected.bl_idname, icon="ARMATURE_DATA")
        col.prop(settings, "suit")
        op.model_path = settings.model_path
        op.clean_markers = settings.clean_markers
        op.suit = settings.suit

        col = layout.column(align=True)
        col.prop(settings, "target")
        col.prop(settings, "map_path")
        col.prop(settings, "pin_feet")
        op = col.operator(MOCAP_OT_solve_onto_armature.bl_idname, icon="OUTLINER_OB_ARMATURE")
        op.armature = settings.target.name if settings.target is not None else ""
        op.model_path = settings.model_path
        op.suit = settings.suit
        op.map_path = settings.map_path
        op.pin_feet = settings.pin_feet

        obj = context.active_object
        flagged = obj.get(PROP_FLAGGED) if obj is not None else None
        if flagged is not None:
            box = layout.box()
            suit = obj.get(PROP_SUIT)
            if suit:
                # The sentence is long: its suit and counts first, on lines of their own.
                head, _, rest = suit.partition(": ")
                box.label(text=head.capitalize(), icon="MOD_ARMATURE")
                for part in rest.split(", "):
                    box.label(text=part)
            if flagged:
                box.label(text="Frames over 30 mm residual:", icon="ERROR")
                box.label(text=flagged)
            else:
                box.label(text="Every frame within 30 mm", icon="CHECKMARK")

        layout.operator(MOCAP_OT_export.bl_idname, icon="EXPORT")


classes = (MOCAP_PT_main,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
