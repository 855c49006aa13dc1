"""The assignment: which material slots of which meshes get a coating, and the
material they get. The Assign operator and the batch's coating override both
call `assign_coating`.

It touches only what it names: the chosen slots of the given meshes (never
the selection, the active object, the engine or the device), a material of
its own unless it shares one, and the lights' drivers; a failure at any step
puts the slots, the meshes' material lists and the materials back as they were.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import bpy

from . import lights, material, packing
from .errors import EcoatError


def target_slots(obj: bpy.types.Object, which: str, indices: list[int] | None = None) -> list[int]:
    """The material slots of `obj` an assignment coats: the active one
    (`which` "ACTIVE"), all ("ALL"), or the listed indices; a mesh without
    slots gets one."""
    if indices:
        bad = [i for i in indices if not 0 <= i < len(obj.material_slots)]
        if bad:
            raise EcoatError(f"mesh '{obj.name}' has {len(obj.material_slots)} material slot(s), no slot {bad[0]}")
        return sorted(set(indices))
    if not obj.material_slots:
        return [0]
    return list(range(len(obj.material_slots))) if which == "ALL" else [obj.active_material_index]


def _put(objects, mat: bpy.types.Material, which: str, indices: list[int] | None) -> None:
    """Puts `mat` into the chosen slots of each object, and nowhere else."""
    for obj in objects:
        slots = target_slots(obj, which, indices)
        if not obj.material_slots:
            obj.data.materials.append(mat)
            continue
        for index in slots:
            obj.material_slots[index].material = mat


class _SceneState:
    """What an assignment may change, recorded before it and put back if it
    fails: the meshes' material slots and lists. (It changes no engine, no
    device, no light linking and no material it did not make.)"""

    def __init__(self, objects):
        self.slots = {o: [s.material for s in o.material_slots] for o in objects}
        self.mesh_materials = {o.data: list(o.data.materials) for o in objects}
        self.materials = set(bpy.data.materials)

    def restore(self) -> None:
        for mesh, mats in self.mesh_materials.items():
            while len(mesh.materials) > len(mats):
                mesh.materials.pop()
        for obj, mats in self.slots.items():
            for slot, mat in zip(obj.material_slots, mats, strict=False):
                slot.material = mat
        for mat in set(bpy.data.materials) - self.materials:
            bpy.data.materials.remove(mat)


@dataclass
class Assignment:
    """What an assignment made: the material, whether it was shared (its
    settings then stay as they were), and what the user should hear."""

    material: bpy.types.Material
    shared: bool
    warnings: list[str] = field(default_factory=list)


def assign_coating(
    scene: bpy.types.Scene,
    objects: list[bpy.types.Object],
    dataset: Path,
    pack: packing.Pack,
    *,
    which: str = "ACTIVE",
    indices: list[int] | None = None,
    mapping: str = "UV",
    quality: str = "MEASURED",
    tiles_per_uv: float = 0.0,
    share: bool = False,
    settings: dict | None = None,
) -> Assignment:
    """Coats the chosen slots of `objects` with `dataset` (packed as `pack`).

    A new material gets `mapping` and `quality`, and `tiles_per_uv` tiles per
    UV unit (0: from the meshes' UV density and the tile's size in mm, so the
    flakes have their measured size), then `settings` (material settings by
    name: what a batch override keeps of the slot's old coating). `share`
    reuses the material another object already shows the dataset with, its
    settings as they are. Raises EcoatError for a slot that is not there,
    before anything changes."""
    if not objects:
        raise EcoatError("select at least one mesh to assign the coating to")
    for obj in objects:
        target_slots(obj, which, indices)  # refuses a slot that is not there
    tiles = tiles_per_uv
    if tiles <= 0 and mapping == "UV":
        tiles = material.physical_tiles_per_uv(objects, pack.manifest["tile_size_mm"])
    state = _SceneState(objects)
    try:
        mat = material.build_material(f"ecoat: {dataset.stem}", pack, str(dataset), share=share)
        shared = mat in state.materials
        if not shared:
            mat.ecoat.mapping = mapping
            mat.ecoat.quality = quality
            if tiles > 0:
                mat.ecoat.tiles_per_uv = tiles
            for key, value in (settings or {}).items():
                setattr(mat.ecoat, key, value)
        _put(objects, mat, which, indices)
        lights.sync(scene)  # the lights and the world's table, for every coating
    except BaseException:
        state.restore()
        raise
    stretched = [material.uv_stretch_warning(o) for o in objects] if mat.ecoat.mapping == "UV" else []
    warnings = [*lights.warnings(scene), *material.osl_problems(scene), *filter(None, stretched)]
    return Assignment(mat, shared, warnings)
