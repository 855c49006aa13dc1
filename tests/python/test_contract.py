"""One contract from pack to shader: the pack's manifest, the compiled OSL
shader's sockets and the add-on agree, and the shared constants come from
osl/ecoat_contract.h alone."""

from __future__ import annotations

import itertools
import json
import re
import sys

import bpy
import pytest

from ecoat import contract, lights, material, packing, paths, render
from ecoat.errors import EcoatError

from conftest import ROOT, run_ecoat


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
    # The compiled shader's sockets, the pack's manifest and the add-on's
    # owner lists all agree with osl/ecoat_inputs.h: an input added to one of
    # them only (a parameter written into the shader by hand, a manifest key
    # the list lacks, an artist's input without a setting) fails here.
    script = _script_node()
    sockets = {s.name for s in script.inputs}
    listed = {i.name for i in contract.shader_inputs()}
    light_inputs = {f"light{i}_{name}" for i in range(lights.max_lights()) for name in lights.LIGHT_INPUTS}
    assert sockets == listed | light_inputs, (
        f"sockets not in ecoat_inputs.h: {sorted(sockets - listed - light_inputs)}; "
        f"listed without a socket: {sorted((listed | light_inputs) - sockets)}"
    )
    pack = packing.ensure_pack(metallic_dataset, tmp_path)
    by_owner = {owner: {i.name for i in contract.shader_inputs(owner)} for owner in contract.OWNERS}
    assert set(pack.manifest["shader_inputs"]) == by_owner["PACK"] | by_owner["PACK_FILE"]
    assert set(pack.manifest["shader_file_inputs"]) == by_owner["PACK_FILE"]
    assert set(material.LINKED_INPUTS) == by_owner["LINKED"] and set(material.SCENE_INPUTS) == by_owner["SCENE"]
    assert set(material.ARTISTIC_INPUTS) == by_owner["ARTIST"]
    settings = bpy.data.materials.new("settings").ecoat
    missing = [name for name in material.ARTISTIC_INPUTS if not hasattr(settings, name)]
    assert not missing, f"artist's inputs without a material setting: {missing}"
    for name, components in material.DRIVEN_SETTINGS:
        assert max(1, getattr(settings.bl_rna.properties[name], "array_length", 0)) == components, name


def test_a_bad_line_of_the_input_list_is_named():
    good = '#define ECOAT_SHADER_INPUTS(X) \\\n    X(int, a, 1, PACK, none, none, "A", ())\n'
    lights_list = '#define ECOAT_LIGHT_INPUTS(X, i) \\\n    X(i, float, power, 0.0, "power", ())\n'
    inputs, light = contract.parse_inputs(good + lights_list)
    assert [(i.type, i.name, i.owner) for i in inputs] == [("int", "a", "PACK")]
    assert [i.name for i in light] == ["power"]
    bad = good.replace("PACK", "NOBODY")
    with pytest.raises(EcoatError, match="line 2: not an input"):
        contract.parse_inputs(bad + lights_list)


def test_the_shaders_unrolled_inputs_match_the_contract(scene):
    sockets = {s.name for s in _script_node().inputs}
    pages = {name for name in sockets if re.fullmatch(r"atlas\d+", name)}
    assert pages == {f"atlas{i}" for i in range(contract.get("MAX_ATLAS_PAGES"))}
    types = {name for name in sockets if re.fullmatch(r"light\d+_type", name)}
    assert types == {f"light{i}_type" for i in range(contract.get("MAX_LIGHTS"))}


def test_pack_and_add_on_read_one_format_version(tmp_path, metallic_dataset):
    pack = packing.ensure_pack(metallic_dataset, tmp_path)
    assert pack.manifest["format_version"] == contract.get("PACK_FORMAT_VERSION")


def test_the_btf_plan_lists_its_directions_ring_by_ring_as_the_shader_addresses_them():
    """The shader finds a BTF image at slot light x BTF_DIRECTIONS + camera,
    each direction counted ring by ring from the pole with BTF_RING_AZIMUTHS
    evenly spaced azimuths (ecoat_lookup.h): the plan the C++ side captures
    and packs by lists them in that order. (Before: the header's ring sizes
    summed, which the C++ side's static_assert already guarantees.)"""
    r = run_ecoat("plan", "--representation", "btf")
    assert r.returncode == 0, r.stderr
    samples = json.loads(r.stdout)["samples"]
    directions, rings = contract.get("BTF_DIRECTIONS"), list(contract.get("BTF_RING_AZIMUTHS"))
    assert len(samples) == directions * directions
    for theta, phi in (("theta_v", "phi_v"), ("theta_i", "phi_i")):
        step = 1 if theta == "theta_v" else directions  # the camera varies fastest
        listed = [(s[theta], s[phi]) for s in samples[: directions * step : step]]
        counts = [len(list(group)) for _, group in itertools.groupby(round(t, 6) for t, _ in listed)]
        assert counts == rings, (theta, counts)
        start = 0
        for count in rings:
            azimuths = [p for _, p in listed[start : start + count]]
            assert azimuths == pytest.approx([360.0 * k / count for k in range(count)], abs=1e-6), (theta, count)
            start += count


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
