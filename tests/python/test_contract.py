"""One contract from pack to shader: the pack's manifest, the compiled OSL
shader's sockets and the add-on agree, and the shared constants come from
osl/ecoat_contract.h alone."""

from __future__ import annotations

import re
import sys

import bpy
import pytest

from ecoat import contract, lights, material, packing, paths, render
from ecoat.errors import EcoatError

from conftest import ROOT


def _script_node():
    """A Script node with the ecoat shader (Cycles compiles it only when it
    is the scene's engine)."""
    bpy.context.scene.render.engine = "CYCLES"
    mat = bpy.data.materials.new("contract")
    tree = render.node_tree(mat)
    script = tree.nodes.new("ShaderNodeScript")
    script.mode = "EXTERNAL"
    script.filepath = str(paths.shader_path())
    assert "BSDF" in script.outputs, "the shader did not compile"
    return script


def test_every_manifest_input_is_a_socket_and_every_socket_has_an_owner(scene, tmp_path, metallic_dataset):
    script = _script_node()
    sockets = {s.name for s in script.inputs}
    pack = packing.ensure_pack(metallic_dataset, tmp_path)
    from_pack = set(pack.manifest["shader_inputs"])
    assert from_pack <= sockets, f"manifest keys the shader does not have: {sorted(from_pack - sockets)}"
    assert set(pack.manifest["shader_file_inputs"]) <= from_pack
    light_inputs = {f"light{i}_{name}" for i in range(lights.max_lights()) for name in lights.LIGHT_INPUTS}
    owned = from_pack | light_inputs | set(material.LINKED_INPUTS + material.ARTISTIC_INPUTS + material.SCENE_INPUTS)
    assert sockets == owned, f"sockets without an owner: {sorted(sockets - owned)}; owners without a socket: " + str(
        sorted(owned - sockets)
    )
    # Groups are disjoint: one owner per input.
    groups = [from_pack, light_inputs, set(material.LINKED_INPUTS), set(material.ARTISTIC_INPUTS)]
    assert sum(len(g) for g in groups) + len(material.SCENE_INPUTS) == len(owned)


def test_the_shaders_unrolled_inputs_match_the_contract(scene):
    sockets = {s.name for s in _script_node().inputs}
    pages = {name for name in sockets if re.fullmatch(r"atlas\d+", name)}
    assert pages == {f"atlas{i}" for i in range(contract.get("MAX_ATLAS_PAGES"))}
    types = {name for name in sockets if re.fullmatch(r"light\d+_type", name)}
    assert types == {f"light{i}_type" for i in range(contract.get("MAX_LIGHTS"))}


def test_pack_and_add_on_read_one_format_version(tmp_path, metallic_dataset):
    pack = packing.ensure_pack(metallic_dataset, tmp_path)
    assert pack.manifest["format_version"] == contract.get("PACK_FORMAT_VERSION")
    # The BTF rings add up to its directions, as the C++ side asserts at compile time.
    assert sum(contract.get("BTF_RING_AZIMUTHS")) == contract.get("BTF_DIRECTIONS") == 81


def test_the_contract_header_is_the_only_place_the_constants_are_written():
    header = (ROOT / "osl" / "ecoat_contract.h").read_text()
    names = re.findall(r"^#define ECOAT_(\w+) ", header, re.MULTILINE)
    assert set(names) == set(contract.constants())
    for folder in ("addon", "plugin", "osl"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix not in (".py", ".cpp", ".h", ".osl") or path.name == "ecoat_contract.h":
                continue
            text = path.read_text()
            redefined = re.findall(r"#define ECOAT_(\w+)", text)
            assert not set(redefined) & set(names), f"{path} defines {set(redefined) & set(names)} again"


def test_a_bad_contract_line_is_named():
    with pytest.raises(EcoatError, match="line 2: ECOAT_X"):
        contract.parse("// ok\n#define ECOAT_X forty\n", "c.h")
    assert contract.parse("#define ECOAT_A 3\n#define ECOAT_B {1, 2}\n") == {"A": 3, "B": (1, 2)}


def test_the_shader_compiles_without_a_warning():
    """Warnings are errors: Blender's own OSL compiler, as ./run lint runs it."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import osl_check
    finally:
        sys.path.remove(str(ROOT / "tools"))
    ok, messages, oso = osl_check.compile_shader(paths.shader_path())
    assert ok and oso, messages
    assert "warning" not in messages.lower() and "error" not in messages.lower(), messages
    # One light loop, not eight expansions of it: the .oso stays under 2 MB (it was 6.9 MB).
    assert len(oso) < 2_000_000, len(oso)
