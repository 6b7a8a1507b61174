"""Top-down picture of a scene: in-band geometry by material class, lamps, windows, the trajectory and the GT maps.

Drawn in the world frame seen from above: world x to the right, world y up.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from glaresim.config import CostmapConfig
from glaresim.errors import SceneError
from glaresim.frame import MATERIAL_CLASSES
from glaresim.grid import INSCRIBED, LETHAL
from glaresim.scene.generator import build
from glaresim.scene.ground_truth import GroundTruthMap, ground_truth, gt_occupancy
from glaresim.scene.spec import list_specs, load_spec

__all__ = ["CLASS_COLOURS", "describe_specs", "parse_overrides", "render_topdown", "show_scene"]

CLASS_COLOURS = {
    "matte": (0.45, 0.45, 0.45),
    "glossy": (0.85, 0.5, 0.15),
    "mirror": (0.6, 0.2, 0.8),
    "glass": (0.0, 0.75, 0.95),
    "emitter": (1.0, 0.85, 0.0),
}
"""RGB of each material class in the picture."""


def render_topdown(scene, out_path: str | Path, gt: GroundTruthMap | None = None,
                   config: CostmapConfig = CostmapConfig(), dpi: int = 110) -> Path:
    """Write a PNG with two panels: the scene (top) and its ground-truth maps (bottom).

    Args:
        scene: a Scene (or UserScene) with meshes, lights and a trajectory.
        gt: its ground truth (computed when None).
    Returns:
        the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    gt = gt if gt is not None else ground_truth(scene, config=config)
    grid = gt.grid
    x0, y0 = grid.origin_xy_m
    x1, y1 = x0 + grid.shape[0] * grid.resolution_m, y0 + grid.shape[1] * grid.resolution_m
    extent = (x0, x1, y0, y1)
    span_x, span_y = x1 - x0, y1 - y0
    width_in = 13.0
    panel_h = max(1.6, width_in * span_y / span_x)
    if panel_h > 4.5:  # tall scenes: keep the figure small, narrow it instead
        panel_h = 4.5
        width_in = max(5.0, panel_h * span_x / span_y + 3.0)
    fig, axes = plt.subplots(2, 1, figsize=(width_in, 2 * panel_h + 1.6), dpi=dpi)

    # Panel 1: geometry in the height band, coloured by class, with lamps, windows and the trajectory.
    rgb = np.ones((*grid.shape, 3))
    inv = {v: k for k, v in MATERIAL_CLASSES.items()}
    floor = next((m for m in scene.meshes if m.name == "floor"), None)
    tint = np.ones(3)
    if floor is not None:  # tint the floor's extent with its class colour
        v = np.asarray(floor.mesh.vertices)
        xs, ys = grid.centres_xy_m()
        inside = ((xs[:, None] >= v[:, 0].min()) & (xs[:, None] <= v[:, 0].max())
                  & (ys[None, :] >= v[:, 1].min()) & (ys[None, :] <= v[:, 1].max()))
        tint = 1.0 - 0.22 * (1.0 - np.asarray(CLASS_COLOURS.get(floor.material.class_name, (1.0, 1.0, 1.0))))
        rgb[inside] = tint
    for m in scene.meshes:
        cls = inv[m.material.class_id]
        occ = gt_occupancy(SimpleNamespace(meshes=[m]), grid, config)
        rgb[occ] = CLASS_COLOURS.get(cls, (0.0, 0.0, 0.0))
    ax = axes[0]
    ax.imshow(np.transpose(rgb, (1, 0, 2)), origin="lower", extent=extent, interpolation="nearest")
    for m in scene.meshes:
        if m.material.class_name == "emitter" and getattr(m, "obstacle", True):
            v = np.asarray(m.mesh.vertices)
            lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
            ax.add_patch(Rectangle(lo, *(hi - lo), facecolor=(1.0, 0.9, 0.2, 0.5), edgecolor=(0.8, 0.6, 0.0), lw=0.8))
    for w in getattr(scene, "params", {}).get("windows", []):
        hw = scene.params["width_m"] / 2
        y = hw if w["side"] == "left" else -hw
        ax.plot([w["x_m"] - w["width_m"] / 2, w["x_m"] + w["width_m"] / 2], [y, y], color=(1.0, 0.55, 0.0), lw=5,
                solid_capstyle="butt")
    sun = next((li for li in getattr(scene, "lights", []) if li.kind == "directional"), None)
    if sun is not None and getattr(scene, "params", {}).get("windows"):
        w = scene.params["windows"][0]
        hw = scene.params["width_m"] / 2
        d = np.asarray(sun.direction[:2])
        if np.linalg.norm(d) > 1e-6:
            d = d / np.linalg.norm(d)
            y = hw if w["side"] == "left" else -hw
            start = np.array([w["x_m"], y]) - 1.2 * d
            ax.annotate("", xy=start + 1.1 * d, xytext=start,
                        arrowprops={"arrowstyle": "-|>", "color": (1.0, 0.55, 0.0), "lw": 2})
            ax.text(*(start - 0.15 * d), "sun", color=(0.8, 0.4, 0.0), fontsize=8, ha="center", va="center")
    for m in scene.meshes:
        prefix = m.name.rsplit("_", 1)[0]
        if prefix in ("box", "chair", "pillar", "glass") and getattr(m, "obstacle", True):
            v = np.asarray(m.mesh.vertices)
            cx, top = float(v[:, 0].mean()), float(v[:, 1].max())
            ax.text(cx, top + 0.08, prefix, fontsize=7, ha="center", va="bottom", color=(0.25, 0.25, 0.25))
    traj = np.array([T[:3, 3] for T in scene.trajectory]) if len(scene.trajectory) else np.zeros((0, 3))
    if len(traj):
        ax.plot(traj[:, 0], traj[:, 1], color=(0.85, 0.1, 0.1), lw=1.5, label="trajectory")
        ax.plot(*traj[0, :2], marker="o", color=(0.85, 0.1, 0.1), ms=6)
        ax.plot(*traj[-1, :2], marker=">", color=(0.85, 0.1, 0.1), ms=7)
        hfov = math.radians(87.0) / 2
        for k in np.linspace(0, len(traj) - 1, min(6, len(traj))).astype(int):
            T = scene.trajectory[k]
            yaw = math.atan2(T[1, 2], T[0, 2])
            for s in (-1, 1):
                tip = (T[0, 3] + math.cos(yaw + s * hfov), T[1, 3] + math.sin(yaw + s * hfov))
                ax.plot([T[0, 3], tip[0]], [T[1, 3], tip[1]], color=(0.85, 0.1, 0.1), lw=0.6, alpha=0.7)
    floor_text = (f"floor: {floor.material.class_name} (specular {floor.material.specular:.2f}, roughness "
                  f"{floor.material.roughness:.3f})") if floor is not None else "no floor"
    seed = getattr(scene, "seed", None)
    ax.set_title(f"{scene.name}  seed {seed}  glare {scene.glare_level or '-'}  |  {floor_text}  |  "
                 f"{len(scene.trajectory)} poses", fontsize=10 if width_in >= 10 else 7)
    handles = [Patch(color=CLASS_COLOURS[c], label=c) for c in ("matte", "glossy", "mirror", "glass")]
    handles.append(Patch(facecolor=(1.0, 0.9, 0.2, 0.5), edgecolor=(0.8, 0.6, 0.0), label="ceiling lamp"))
    handles.append(Patch(color=(1.0, 0.55, 0.0), label="window"))
    if floor is not None:
        handles.insert(0, Patch(facecolor=tuple(tint), edgecolor=(0.5, 0.5, 0.5),
                                label=f"floor ({floor.material.class_name})"))
    handles.append(Patch(color=(0.85, 0.1, 0.1), label="trajectory"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_ylabel("y [m]")

    # Panel 2: ground truth: lethal / inscribed / inflated costs, F_gt, unobserved.
    ax = axes[1]
    img = np.ones((*grid.shape, 3)) * 0.82  # unobserved free space: light grey
    img[gt.free] = (1.0, 1.0, 1.0)
    inflated = (gt.costs > 0) & (gt.costs < INSCRIBED)
    img[inflated] = (0.75, 0.85, 1.0)
    img[gt.costs == INSCRIBED] = (0.4, 0.55, 0.95)
    img[gt.costs == LETHAL] = (0.0, 0.0, 0.0)
    ax.imshow(np.transpose(img, (1, 0, 2)), origin="lower", extent=extent, interpolation="nearest")
    if len(traj):
        ax.plot(traj[:, 0], traj[:, 1], color=(0.85, 0.1, 0.1), lw=1.0)
    ax.set_title(f"ground truth: band [{config.z_min_m:g}, {config.z_max_m:g}] m, {grid.resolution_m:g} m cells, "
                 f"inflation {config.inflation_radius_m:g} m  |  occupied {int(gt.occupied.sum())} cells, "
                 f"F_gt {int(gt.free.sum())} cells", fontsize=10 if width_in >= 10 else 6)
    handles = [Patch(color=(0, 0, 0), label="occupied (254)"), Patch(color=(0.4, 0.55, 0.95), label="inscribed (253)"),
               Patch(color=(0.75, 0.85, 1.0), label="inflated (1-252)"),
               Patch(facecolor=(1, 1, 1), edgecolor=(0.5, 0.5, 0.5), label="F_gt (free, observed)"),
               Patch(color=(0.82, 0.82, 0.82), label="not observed")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (along the corridor)")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path)
    plt.close(fig)
    return out_path


def describe_specs(scenes_dir: str | Path | None = None) -> list[dict]:
    """One row per shipped spec: name, layout, glare_level, description."""
    rows = []
    for name in list_specs(scenes_dir):
        spec = load_spec(name, scenes_dir)
        rows.append({"name": name, "layout": spec.layout, "glare_level": spec.glare_level,
                     "description": spec.description})
    return rows


def parse_overrides(items: list[str]) -> dict:
    """``['floor.roughness=0.01', ...]`` -> {'floor.roughness': 0.01}; values are parsed as YAML."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SceneError(f"an override must look like KEY=VALUE, got {item!r}", key=item)
        out[key.strip()] = yaml.safe_load(value)
    return out


def show_scene(spec_or_name: str | Path, seed: int = 0, out_path: str | Path | None = None,
               overrides: dict | None = None, config: CostmapConfig = CostmapConfig()) -> dict:
    """Build a spec, draw it (:func:`render_topdown`) and return a summary of what was drawn."""
    scene = build(load_spec(spec_or_name), seed, overrides)
    gt = ground_truth(scene, config=config)
    out = Path(out_path) if out_path is not None else Path(f"{scene.name}_seed{seed}.png")
    render_topdown(scene, out, gt, config)
    return {
        "scene": scene.name,
        "seed": seed,
        "glare_level": scene.glare_level,
        "meshes": len(scene.meshes),
        "triangles": int(sum(len(m.mesh.faces) for m in scene.meshes)),
        "poses": len(scene.trajectory),
        "occupied_cells": int(gt.occupied.sum()),
        "free_observed_cells": int(gt.free.sum()),
        "grid_cells": list(gt.grid.shape),
        "wrote": str(out),
    }
