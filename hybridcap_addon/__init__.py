# SPDX-License-Identifier: GPL-3.0-or-later
"""The bpy layer of HybridCap: operators and panels. They stay thin and call core.

Submodules are imported in register(), not here, so `python -m
hybridcap_addon.headless` (pip's bpy, outside Blender's extension loader) can
import this package before the extension is enabled.
"""


def _classes():
    from . import operators, panels, properties
    return properties.CLASSES + operators.CLASSES + panels.CLASSES


_cli_handle = None


def register():
    import bpy
    from . import properties
    for cls in _classes():
        bpy.utils.register_class(cls)
    properties.attach()
    global _cli_handle
    from .batch import main as batch_main
    _cli_handle = bpy.utils.register_cli_command("hybridcap", batch_main)


def unregister():
    import bpy
    from . import properties
    global _cli_handle
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    properties.detach()
    for cls in reversed(_classes()):
        bpy.utils.unregister_class(cls)
