"""The constants the add-on shares with the pack and the shader.

No bpy here. They are read from ``ecoat_contract.h`` beside the OSL shader,
the one source the C++ library and the shader include too, so the three
cannot disagree. Each ``#define ECOAT_NAME value`` line becomes ``NAME``: an
int, or a tuple of ints for a brace list.
"""

from __future__ import annotations

import re
from functools import cache

from . import paths
from .errors import EcoatError

HEADER = "ecoat_contract.h"
_DEFINE = re.compile(r"^#define\s+ECOAT_(\w+)\s+(.+?)\s*$")


def parse(text: str, source: str = HEADER) -> dict[str, int | tuple[int, ...]]:
    """The constants of a contract header's text; raises EcoatError naming the line."""
    constants: dict[str, int | tuple[int, ...]] = {}
    for number, line in enumerate(text.splitlines(), 1):
        match = _DEFINE.match(line)
        if not match:
            continue
        name, value = match.groups()
        try:
            if value.startswith("{") and value.endswith("}"):
                constants[name] = tuple(int(v) for v in value[1:-1].split(","))
            else:
                constants[name] = int(value)
        except ValueError:
            raise EcoatError(f"'{source}' line {number}: ECOAT_{name} is not an integer or a list of them") from None
    return constants


@cache
def constants() -> dict[str, int | tuple[int, ...]]:
    path = paths.shader_path().parent / HEADER
    try:
        text = path.read_text()
    except OSError as e:
        raise EcoatError(f"the shader's contract '{path}' cannot be read: {e.strerror}") from None
    return parse(text, str(path))


def get(name: str):
    """One constant, e.g. get("MAX_LIGHTS"); raises EcoatError when the header lacks it."""
    try:
        return constants()[name]
    except KeyError:
        raise EcoatError(f"the shader's contract {HEADER} has no ECOAT_{name}") from None
