"""What ``build`` returns: a ``Scene`` of ``SceneMesh`` geometry with materials, ``Light`` sources and a trajectory."""

from __future__ import annotations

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

    def metadata(self) -> dict[str, Any]:
        """JSON-serialisable provenance: name, seed, glare level and drawn parameters."""
        return {"scene": self.name, "seed": self.seed, "glare_level": self.glare_level, "params": dict(self.params)}
