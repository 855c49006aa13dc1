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


# Why the native part cannot run (another platform's extension, a missing
# binary or shader), found on register; None when it is all there. The
# operators that need it report the same message when they run.
native_problem: str | None = None


def _check_native() -> None:
    """Says on register, in Blender's console, what to install when the native
    part is missing; never raises, so the add-on still registers and its
    operators report the problem instead of a traceback."""
    global native_problem
    from . import paths
    from .errors import EcoatError

    try:
        paths.ecoat_binary()
        paths.shader_path()
        native_problem = None
    except EcoatError as e:
        native_problem = str(e)
        print(f"ecoat: {native_problem}", file=sys.stderr)


def register() -> None:
    import bpy

    from . import farm_ui, handlers, library_ui, operators, props, ui

    _check_native()
    _cycles_oslquery_on_path()
    props.register()
    for cls in (*operators.classes, *library_ui.classes, *ui.classes):
        bpy.utils.register_class(cls)
    farm_ui.register()
    handlers.register()
    library_ui.restore_library()  # the last session's library, until the next refresh


def unregister() -> None:
    import bpy

    from . import farm_ui, handlers, library_ui, operators, props, ui

    handlers.unregister()
    farm_ui.unregister()
    for cls in reversed((*operators.classes, *library_ui.classes, *ui.classes)):
        bpy.utils.unregister_class(cls)
    library_ui.unregister_previews()
    props.unregister()
