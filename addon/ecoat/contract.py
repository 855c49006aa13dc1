"""The constants and the shader inputs the add-on shares with the pack and the shader.

No bpy here. They are read from ``ecoat_contract.h`` and ``ecoat_inputs.h``
beside the OSL shader, the one source the C++ library and the shader include
too, so the three cannot disagree. Each ``#define ECOAT_NAME value`` line
becomes ``NAME``: an int, or a tuple of ints for a brace list. Each
``X(type, name, default, owner, ...)`` line of the inputs' list becomes a
``ShaderInput``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

from . import paths
from .errors import EcoatError

HEADER = "ecoat_contract.h"
INPUTS_HEADER = "ecoat_inputs.h"
OWNERS = ("PACK", "PACK_FILE", "LINKED", "ARTIST", "SCENE")
_INPUT = re.compile(r"^\s*X\((\w+), (\w+), (.+?), (" + "|".join(OWNERS) + r'), \w+, [^,]+, "(.*)", \(.*\)\)\s*\\?$')
_LIGHT_INPUT = re.compile(r'^\s*X\(i, (\w+), (\w+), (.+?), "(.*)", \(.*\)\)\s*\\?$')
# OSL types -> components of a socket's value
_COMPONENTS = {"int": 1, "float": 1, "string": 1, "color": 3, "point": 3, "vector": 3, "normal": 3}


@dataclass(frozen=True)
class ShaderInput:
    """One input of the Measured shader, as ``ecoat_inputs.h`` lists it."""

    type: str
    name: str
    owner: str  # one of OWNERS; "LIGHT" for light<i>_<name>'s suffix
    help: str

    @property
    def components(self) -> int:
        return _COMPONENTS[self.type]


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


def _read_header(name: str) -> tuple[str, str]:
    """(text, path) of one of the shader's headers; raises EcoatError naming it."""
    path = paths.shader_path().parent / name
    try:
        return path.read_text(), str(path)
    except OSError as e:
        raise EcoatError(f"the shader's header '{path}' cannot be read: {e.strerror}") from None


@cache
def constants() -> dict[str, int | tuple[int, ...]]:
    return parse(*_read_header(HEADER))


def get(name: str):
    """One constant, e.g. get("MAX_LIGHTS"); raises EcoatError when the header lacks it."""
    try:
        return constants()[name]
    except KeyError:
        raise EcoatError(f"the shader's contract {HEADER} has no ECOAT_{name}") from None


def parse_inputs(text: str, source: str = INPUTS_HEADER) -> tuple[tuple[ShaderInput, ...], tuple[ShaderInput, ...]]:
    """(the shader's inputs, light i's inputs by suffix) of an inputs header's
    text; raises EcoatError naming a line of the lists that cannot be read."""
    inputs: list[ShaderInput] = []
    light: list[ShaderInput] = []
    target = None
    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if stripped.startswith("#define ECOAT_SHADER_INPUTS("):
            target = inputs
        elif stripped.startswith("#define ECOAT_LIGHT_INPUTS("):
            target = light
        elif target is not None:
            match = (_INPUT if target is inputs else _LIGHT_INPUT).match(line)
            if not match:
                raise EcoatError(f"'{source}' line {number}: not an input of the list: {stripped}")
            if target is inputs:
                kind, name, _, owner, doc = match.groups()
                inputs.append(ShaderInput(kind, name, owner, doc))
            else:
                kind, suffix, _, doc = match.groups()
                light.append(ShaderInput(kind, suffix, "LIGHT", doc))
            if not stripped.endswith("\\"):
                target = None
    if not inputs or not light:
        raise EcoatError(f"'{source}': the shader's or the lights' input list is missing")
    return tuple(inputs), tuple(light)


@cache
def _inputs() -> tuple[tuple[ShaderInput, ...], tuple[ShaderInput, ...]]:
    return parse_inputs(*_read_header(INPUTS_HEADER))


def shader_inputs(owner: str | None = None) -> tuple[ShaderInput, ...]:
    """The shader's inputs but the lights', in its order; only OWNER's when given."""
    return tuple(i for i in _inputs()[0] if owner is None or i.owner == owner)


def light_inputs() -> tuple[ShaderInput, ...]:
    """Light i's inputs, light<i>_<name> for each name."""
    return _inputs()[1]
