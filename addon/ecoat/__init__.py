"""ecoat: measured effect coatings rendered in Cycles with OSL.

Import with ``addon/`` on ``sys.path`` and call ``ecoat.register()``; as an
extension, Blender does both.
"""

from __future__ import annotations

import sys
from pathlib import Path


def _cycles_oslquery_on_path() -> None:
    """In module mode (bpy from PyPI) Cycles needs its bundled oslquery module to
    read a Script node's parameters; without it the node gets no sockets."""
    try:
        import oslquery  # noqa: F401

        return
    except ImportError:
        pass
    import bpy

    for root in (bpy.utils.resource_path("LOCAL"), bpy.utils.resource_path("SYSTEM")):
        if not root:
            continue
        base = Path(root)
        for candidate in base.glob("python/lib/python3*/site-packages"):
            if (candidate / "oslquery").is_dir() and str(candidate) not in sys.path:
                sys.path.append(str(candidate))
                return


def register() -> None:
    import bpy

    from . import handlers, library_ui, operators, props, ui

    _cycles_oslquery_on_path()
    props.register()
    for cls in (*operators.classes, *library_ui.classes, *ui.classes):
        bpy.utils.register_class(cls)
    handlers.register()


def unregister() -> None:
    import bpy

    from . import handlers, library_ui, operators, props, ui

    handlers.unregister()
    for cls in reversed((*operators.classes, *library_ui.classes, *ui.classes)):
        bpy.utils.unregister_class(cls)
    library_ui.unregister_previews()
    props.unregister()
