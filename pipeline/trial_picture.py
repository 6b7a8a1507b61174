"""Pictures of closed-loop runs: every method's costmap at a few moments with the path driven so far.

``SnapshotCostmap`` wraps a trial's costmap and keeps, after every update, its costs on one fixed window
(``picture_grid``: a square around start and goal) and the robot's position. ``write_trial_picture`` tiles
them: one row per method, one column per moment (``columns`` control steps evenly spaced from the first to the
longest run's last; a run that ended earlier shows its last map), each tile ``tile_px`` square, x (along the
corridor) up and y (left) to the left as in glaresim.costmap.costs_picture. Colours: lethal black, inscribed
dark red, inflated orange, free white, unknown grey; ground-truth obstacle cells that the map does not mark
lethal light blue; the scenario's obstacle outlined in blue; the driven path green, the robot's footprint red,
the goal a magenta cross (glaresim.costmap.output's COST_COLOURS_BGR and OVERLAY_COLOURS_BGR); a legend of all of
them with a 1 m scale bar fills a white margin to the right of the tiles (``TRIAL_LEGEND``). ``RunPicture`` is
what the picture needs of one run, saved beside its cached result (an .npz) so that a scenario's picture can be
recomposed when only some of its methods were driven again.
"""

from __future__ import annotations

import dataclasses
import io
import math
import zipfile
from pathlib import Path

import numpy as np

from glaresim.frame import Frame
from glaresim.grid import LETHAL, UNKNOWN, GridSpec, take_window

__all__ = ["PICTURE_VERSION", "TRIAL_LEGEND", "RunPicture", "SnapshotCostmap", "picture_grid", "write_trial_picture"]

PICTURE_VERSION = 2
"""Bumped when the drawing of a trial picture changes (2: the legend and the 1 m scale bar), so that the pipeline
redraws pictures stamped by an older drawing (pipeline.nav's picture stamp holds it)."""


def _trial_legend():
    from glaresim.costmap.output import COST_LEGEND, OVERLAY_COLOURS_BGR, LegendEntry

    c = OVERLAY_COLOURS_BGR
    return (*COST_LEGEND,
            LegendEntry("ground truth, not lethal", c["missed"]),
            LegendEntry("obstacle (ground truth)", c["obstacle"], "outline"),
            LegendEntry("path driven", c["path"], "line"),
            LegendEntry("robot footprint", c["robot"], "circle"),
            LegendEntry("goal", c["goal"], "cross"))


TRIAL_LEGEND = _trial_legend()
"""The legend of a trial picture: the costs, then what is drawn over them."""


def picture_grid(start_xy_m: tuple[float, float], goal_xy_m: tuple[float, float], width_m: float,
                 resolution_m: float = 0.05) -> GridSpec:
    """A square lattice-aligned window around start and goal: side max(distance + 1.5 m, width + 0.4 m)."""
    a, b = np.asarray(start_xy_m, float), np.asarray(goal_xy_m, float)
    side = max(float(np.linalg.norm(b - a)) + 1.5, width_m + 0.4)
    n = math.ceil(side / resolution_m)
    c = 0.5 * (a + b)
    ox = math.floor((c[0] - side / 2) / resolution_m) * resolution_m
    oy = math.floor((c[1] - side / 2) / resolution_m) * resolution_m
    return GridSpec((ox, oy), (n, n), resolution_m)


class SnapshotCostmap:
    """A CostmapLike that passes everything to ``inner`` and keeps its costs on ``grid`` after each update."""

    def __init__(self, inner, grid: GridSpec) -> None:
        self.inner = inner
        self.grid = grid
        self.costs_t: list[np.ndarray] = []
        """grid.shape uint8 costs after each update (unknown outside the map's window)."""
        self.xy_t: list[tuple[float, float]] = []
        """Camera (robot) position of each update, metres."""

    def update(self, frame: Frame) -> None:
        """Update ``inner``, then keep its costs and the frame's position."""
        self.inner.update(frame)
        costs, spec = self.inner.costs()
        di, dj = spec.offset_to(self.grid)
        self.costs_t.append(take_window(np.asarray(costs, np.uint8), di, dj, self.grid.shape, fill=UNKNOWN))
        T = frame.T_world_from_camera
        self.xy_t.append((float(T[0, 3]), float(T[1, 3])))

    def costs(self):
        """``inner``'s costs."""
        return self.inner.costs()


@dataclasses.dataclass(frozen=True)
class RunPicture:
    """What ``write_trial_picture`` needs of one run: its snapshots (``grid``, ``costs_t``, ``xy_t``, as a
    SnapshotCostmap's), the driven path and the ground truth on the window."""

    grid: GridSpec
    costs_t: np.ndarray
    """(steps, *grid.shape) uint8 costs after each update."""
    xy_t: np.ndarray
    """(steps, 2) robot position of each update, metres."""
    path_xy_m: np.ndarray
    """(n, 2) driven path, metres."""
    occupied: np.ndarray
    """grid.shape bool ground-truth occupancy."""
    obstacle: np.ndarray
    """grid.shape bool occupancy of the scenario's obstacle only."""

    @classmethod
    def from_snapshots(cls, snaps: SnapshotCostmap, path_xy_m: np.ndarray, occupied: np.ndarray,
                       obstacle: np.ndarray) -> RunPicture:
        """The picture input of a finished run."""
        costs = np.stack(snaps.costs_t) if snaps.costs_t else np.zeros((0, *snaps.grid.shape), np.uint8)
        return cls(snaps.grid, costs.astype(np.uint8), np.asarray(snaps.xy_t, float).reshape(-1, 2),
                   np.asarray(path_xy_m, float).reshape(-1, 2), np.asarray(occupied, bool),
                   np.asarray(obstacle, bool))

    def save(self, path: str | Path, key: str) -> Path:
        """Write it as a compressed .npz tagged with ``key`` (the cache key of its run), atomically."""
        from glaresim.dataset.format import atomic_write_bytes

        buf = io.BytesIO()
        g = self.grid
        np.savez_compressed(buf, key=np.asarray(key), origin_xy_m=np.asarray(g.origin_xy_m, float),
                            shape=np.asarray(g.shape, np.int64), resolution_m=np.asarray(g.resolution_m, float),
                            costs_t=self.costs_t, xy_t=self.xy_t, path_xy_m=self.path_xy_m, occupied=self.occupied,
                            obstacle=self.obstacle)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | Path, key: str) -> RunPicture | None:
        """The picture input saved at ``path`` with ``key``; None when missing, unreadable or of another key."""
        try:
            with np.load(Path(path), allow_pickle=False) as z:
                if str(z["key"]) != key:
                    return None
                grid = GridSpec(tuple(float(v) for v in z["origin_xy_m"]), tuple(int(v) for v in z["shape"]),
                                float(z["resolution_m"]))
                return cls(grid, z["costs_t"], z["xy_t"], z["path_xy_m"], z["occupied"], z["obstacle"])
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            return None


def _pixel(grid: GridSpec, scale: float, xy: np.ndarray) -> np.ndarray:
    """(n, 2) int32 (column, row) pixels of world points in a tile (x up, y left)."""
    xy = np.atleast_2d(np.asarray(xy, float))
    fi = (xy[:, 0] - grid.origin_xy_m[0]) / grid.resolution_m
    fj = (xy[:, 1] - grid.origin_xy_m[1]) / grid.resolution_m
    return np.round(np.stack([(grid.shape[1] - fj) * scale, (grid.shape[0] - fi) * scale], axis=1)).astype(np.int32)


def _tile(costs: np.ndarray, grid: GridSpec, occupied: np.ndarray, obstacle: np.ndarray, path_xy: np.ndarray,
          goal_xy: tuple[float, float], radius_m: float, tile_px: int, label: str) -> np.ndarray:
    import cv2

    from glaresim.costmap.output import OVERLAY_COLOURS_BGR as C
    from glaresim.costmap.output import costs_picture

    img = costs_picture(costs, 1)
    missed = (occupied & (costs != LETHAL))[::-1, ::-1]
    img[missed] = C["missed"]
    img = cv2.resize(img, (tile_px, tile_px), interpolation=cv2.INTER_NEAREST)
    scale = tile_px / grid.shape[0]
    mask = cv2.resize(obstacle[::-1, ::-1].astype(np.uint8), (tile_px, tile_px), interpolation=cv2.INTER_NEAREST)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(img, contours, -1, C["obstacle"], 1)
    if len(path_xy):
        pts = _pixel(grid, scale, path_xy)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, C["path"], 1, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[-1]), max(round(radius_m / grid.resolution_m * scale), 2),
                   C["robot"], 1, cv2.LINE_AA)
    g = _pixel(grid, scale, np.asarray(goal_xy))[0]
    cv2.drawMarker(img, (int(g[0]), int(g[1])), C["goal"], cv2.MARKER_CROSS, 9, 1)
    cv2.rectangle(img, (0, 0), (tile_px - 1, 13), (255, 255, 255), -1)
    cv2.putText(img, label, (2, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.32, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (0, 0), (tile_px - 1, tile_px - 1), (120, 120, 120), 1)
    return img


def write_trial_picture(path: str | Path, runs: list[tuple[str, SnapshotCostmap | RunPicture, np.ndarray, str]],
                        occupied: np.ndarray, obstacle: np.ndarray, goal_xy_m: tuple[float, float],
                        control_dt_s: float, radius_m: float, columns: int = 5, tile_px: int = 200) -> Path:
    """Write the tiled PNG of one scenario's runs; returns its path.

    Args:
        runs: (label, snapshots, driven path (n, 2) metres, outcome) per method, one row each.
        occupied: snapshots.grid.shape bool ground-truth occupancy on the picture window.
        obstacle: the same of the scenario's obstacle only (outlined).
    Returns:
        the path; the image is (max(len(runs) * tile_px, legend height), columns * tile_px + legend width)
        pixels: the tiles at the top left, ``TRIAL_LEGEND`` (glaresim.costmap.output.legend_panel, its 1 m bar
        round(tile_px / grid.shape[0] / resolution_m) pixels long) to their right.
    """
    import cv2

    if not runs:
        msg = "write_trial_picture needs at least one run"
        raise ValueError(msg)
    steps = max(max(len(r[1].costs_t) for r in runs), 1)
    moments = [round(k * (steps - 1) / max(columns - 1, 1)) for k in range(columns)]
    rows = []
    for label, snaps, driven, outcome in runs:
        grid = snaps.grid
        tiles = []
        for s in moments:
            n = len(snaps.costs_t)
            if n == 0:
                costs, trace = np.full(grid.shape, UNKNOWN, np.uint8), np.zeros((0, 2))
            else:
                k = min(s, n - 1)
                costs, trace = snaps.costs_t[k], np.asarray(snaps.xy_t[:k + 1])
                if k == n - 1 and len(driven):
                    trace = np.vstack([trace, np.asarray(driven)[-1:]])  # where the run ended
            text = f"{label} t={min(s, max(n - 1, 0)) * control_dt_s:.1f}s" + (f" {outcome}" if s >= n - 1 else "")
            tiles.append(_tile(costs, grid, occupied, obstacle, trace, goal_xy_m, radius_m, tile_px, text))
        rows.append(np.concatenate(tiles, axis=1))
    from glaresim.costmap.output import with_legend

    grid = runs[0][1].grid
    image = with_legend(np.concatenate(rows, axis=0), grid.resolution_m, tile_px / grid.shape[0], TRIAL_LEGEND)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        msg = f"could not encode the trial picture {path}"
        raise ValueError(msg)
    from glaresim.dataset.format import atomic_write_bytes

    atomic_write_bytes(path, data.tobytes())
    return path
