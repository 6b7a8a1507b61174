"""What ``build`` returns: a ``Scene`` of ``SceneMesh`` geometry with materials, ``Light`` sources and a trajectory."""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from glaresim.errors import SceneError
from glaresim.scene.materials import Material
from glaresim.scene.spec import SceneSpec

__all__ = ["Light", "Scene", "SceneMesh"]


@dataclass(frozen=True, eq=False)
class SceneMesh:
    """One shape: a triangle mesh in the world frame (metres) and its material."""

    name: str
    mesh: trimesh.Trimesh
    material: Material
    obstacle: bool = True
    """Counts for the ground-truth occupancy (False for e.g. the sky panels outside windows)."""
    cube_to_world: np.ndarray | None = None
    """(4, 4) transform of Mitsuba's cube [-1, 1]^3 onto this mesh when it is exactly a box (glass slabs:
    exported as a ``cube`` dict so that the emulator can treat thin glass), else None."""


@dataclass(frozen=True)
class Light:
    """A light source.

    ``kind`` 'area' names the emitting mesh in ``mesh``; 'directional' has ``direction`` (world, the way
    the light travels) and irradiance.
    """

    name: str
    kind: str
    rgb: tuple[float, float, float]
    """Visible radiance ('area', 'environment') or irradiance ('directional')."""
    ir: float
    """850 nm radiance or irradiance."""
    direction: tuple[float, float, float] | None = None
    mesh: str | None = None


@dataclass(eq=False)
class Scene:
    """A built scene: geometry, lights, trajectory and provenance. Render it via ``glaresim.render.mitsuba_dict``."""

    name: str
    glare_level: str | None
    meshes: list[SceneMesh]
    lights: list[Light]
    trajectory: list[np.ndarray]
    """(4, 4) float64 T_world_from_camera of the left-IR optical frame, one per frame."""
    timestamps_s: list[float]
    """Time of each pose in seconds (k / fps)."""
    seed: int | None = None
    spec: SceneSpec | None = None
    params: dict[str, Any] = field(default_factory=dict)
    """The values drawn from the spec's ranges (JSON-serialisable), for provenance."""
    bounds_xy_m: tuple[tuple[float, float], tuple[float, float]] | None = None
    """((x_min, y_min), (x_max, y_max)) of the region the ground-truth grid covers; None = the meshes'."""
    _mitsuba_cache: dict[Any, dict] = field(default_factory=dict, repr=False)

    @property
    def material_classes(self) -> dict[str, int]:
        """{shape id: material-class id} (ids in MATERIAL_CLASSES)."""
        return {m.name: m.material.class_id for m in self.meshes}

    def mesh(self, name: str) -> SceneMesh:
        """The mesh called ``name``."""
        for m in self.meshes:
            if m.name == name:
                return m
        raise SceneError(f"no mesh named {name!r} (meshes: {', '.join(m.name for m in self.meshes)})", key=name)

    def with_meshes(self, add: Iterable[SceneMesh] = (), remove: Iterable[str] = (),
                    params: dict[str, Any] | None = None) -> Scene:
        """A new Scene with meshes ``add`` appended and the meshes named in ``remove`` left out; this one is
        unchanged. Ground truth computed from the new scene (``glaresim.scene.ground_truth``) sees the edit,
        and so does a renderer (the new scene starts with an empty Mitsuba cache).

        Args:
            add: meshes to append; their names must be new (they are the renderer's shape ids).
            remove: names of meshes to drop (lamp panels and other emitters cannot be removed: their
                lights refer to them).
            params: entries merged into a deep copy of ``params`` (provenance of the edit).
        Raises:
            SceneError: an unknown name in ``remove``, an emitter in ``remove`` or a duplicate name in ``add``.
        """
        add, remove = list(add), set(remove)
        names = {m.name for m in self.meshes}
        unknown = sorted(remove - names)
        if unknown:
            raise SceneError(f"cannot remove unknown mesh(es) {unknown}", key=unknown[0])
        lit = sorted(remove & {light.mesh for light in self.lights if light.mesh is not None})
        if lit:
            raise SceneError(f"cannot remove mesh(es) {lit}: lights are attached to them", key=lit[0])
        kept = [m for m in self.meshes if m.name not in remove]
        taken = {m.name for m in kept}
        for m in add:
            if m.name in taken:
                raise SceneError(f"a mesh named {m.name!r} is already in the scene", key=m.name)
            taken.add(m.name)
        new_params = copy.deepcopy(self.params)
        new_params.update(copy.deepcopy(params or {}))
        return Scene(self.name, self.glare_level, kept + add, list(self.lights), list(self.trajectory),
                     list(self.timestamps_s), self.seed, self.spec, new_params, self.bounds_xy_m)

    def metadata(self) -> dict[str, Any]:
        """JSON-serialisable provenance: name, seed, glare level and drawn parameters."""
        return {"scene": self.name, "seed": self.seed, "glare_level": self.glare_level, "params": dict(self.params)}
