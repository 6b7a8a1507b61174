"""Spec + seed -> a :class:`Scene`: trimesh geometry with material tags, lights and a camera trajectory.

World frame: x along the corridor (forward), y left, z up, floor at z = 0. The corridor's inner faces are
x in [0, length], y in [-width / 2, width / 2], z in [0, height]. The trajectory holds
``T_world_from_camera`` of the left-IR optical frame (x right, y down, z forward).

Every random draw comes from ``numpy.random.default_rng([seed, stream])`` with one stream per concern
(dimensions, materials, path, glass, obstacles, lamps, sun, jitter; the randomised specs' glare level,
palettes, wall decor and clutter), so the same spec and seed give the same bytes and a change in one
section does not reshuffle the others. A spec that has none of the randomised sections makes none of
their draws: its scenes are what they were before those sections existed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from glaresim.errors import SceneError
from glaresim.frame import MATERIAL_CLASSES, robot_camera_pose
from glaresim.scene.layout import build_corridor, build_test_layout
from glaresim.scene.materials import MIRROR_ROUGHNESS_MAX, TEXTURE_DEFAULTS, Material
from glaresim.scene.model import Light, Scene, SceneMesh
from glaresim.scene.spec import SceneSpec, load_spec, spec_at_level
from glaresim.scene.streams import stream_rng
from glaresim.scene.tabletop import build_tabletop

__all__ = [
    "MATERIAL_CLASSES",
    "MIRROR_ROUGHNESS_MAX",
    "TEXTURE_DEFAULTS",
    "Light",
    "Material",
    "Scene",
    "SceneMesh",
    "build",
    "robot_camera_pose",
]


def build(spec: SceneSpec | str, seed: int = 0, overrides: dict[str, Any] | None = None) -> Scene:
    """Build a scene from a spec (or a shipped name / spec path) and a seed.

    Args:
        spec: a SceneSpec, a shipped name or a path to a spec file.
        seed: non-negative integer; the same spec and seed give byte-identical meshes and trajectory.
        overrides: spec keys to replace before building, e.g. ``{"wall_distance_m": 2.5}`` or
            ``{"floor.roughness": 0.01}`` (see SceneSpec.with_overrides).
    Raises:
        SceneError: a spec value that cannot be built (an opening off its wall, ...).
    """
    if not isinstance(spec, SceneSpec):
        spec = load_spec(spec)
    if overrides:
        spec = spec.with_overrides(overrides)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SceneError(f"seed must be a non-negative integer, got {seed!r}", path=spec.path)
    if spec.glare_levels:  # a randomised spec: the seed draws the glare level, whose defaults fill the rest
        rng = stream_rng(int(seed), "level")
        spec = spec_at_level(spec, spec.glare_levels[int(rng.integers(len(spec.glare_levels)))])
    try:
        if spec.layout == "corridor":
            return build_corridor(spec, int(seed))
        if spec.layout == "tabletop":
            return build_tabletop(spec, int(seed))
        return build_test_layout(spec, int(seed))
    except SceneError as err:
        if err.path is None and spec.path is not None:
            raise SceneError(err.msg, path=spec.path, key=err.key) from err
        raise
