"""Scenes: the YAML spec, the procedural corridor generator, user scenes and ground truth (geometry only).

``load_spec(name_or_path)`` reads a spec (shipped names resolve to ``scenes/<name>.yaml``),
``build(spec, seed)`` turns it into a :class:`Scene` (trimesh meshes with materials, lights, a camera
trajectory) and ``ground_truth(scene)`` its exact occupancy, free space and inflated costs. Rendering is
not here: ``glaresim.render.mitsuba_dict(scene, mode)`` gives a Scene's Mitsuba dict and
``glaresim.render.load_user_xml`` reads a Mitsuba XML.
"""

from glaresim.scene.generator import (
    MATERIAL_CLASSES,
    MIRROR_ROUGHNESS_MAX,
    Light,
    Material,
    Scene,
    SceneMesh,
    build,
    robot_camera_pose,
)
from glaresim.scene.ground_truth import (
    GroundTruthMap,
    free_space,
    ground_truth,
    gt_occupancy,
    local_ground_truth,
    observed_cells,
    rasterize_triangles,
    scene_grid,
    visible_cells,
)
from glaresim.scene.spec import GLARE_LEVELS, SCENES_DIR, SceneSpec, list_specs, load_spec, spec_from_dict
from glaresim.scene.user import UserScene, load_user_mesh

__all__ = [
    "GLARE_LEVELS",
    "MATERIAL_CLASSES",
    "MIRROR_ROUGHNESS_MAX",
    "SCENES_DIR",
    "GroundTruthMap",
    "Light",
    "Material",
    "Scene",
    "SceneMesh",
    "SceneSpec",
    "UserScene",
    "build",
    "free_space",
    "ground_truth",
    "gt_occupancy",
    "list_specs",
    "load_spec",
    "load_user_mesh",
    "local_ground_truth",
    "observed_cells",
    "rasterize_triangles",
    "robot_camera_pose",
    "scene_grid",
    "spec_from_dict",
    "visible_cells",
]
