"""Files ``glaresim fuse`` writes: the final costmap as PNG and map_server YAML + PGM, a per-frame CSV,
and a tiled picture of the map over time; and the pictures' shared colours, legend and 1 m scale bar.

Every costmap picture (``glaresim fuse``, the demo, ``glaresim validate``, the pipeline's closed-loop
trials) takes its colours from here and carries a legend in a white margin to the right of the map
(``with_legend``), so the map's own pixels are those of ``costs_picture`` and the swatches are the colours
the map uses.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from glaresim.costmap.fusion import FuseResult
from glaresim.errors import ConfigError
from glaresim.grid import FREE, INSCRIBED, LETHAL, MAX_NON_OBSTACLE, UNKNOWN, GridSpec
from glaresim.mapio import occupancy_from_costs, write_map

__all__ = [
    "COST_COLOURS_BGR",
    "COST_LEGEND",
    "OVERLAY_COLOURS_BGR",
    "RUN_LEGEND",
    "LegendEntry",
    "cost_colours",
    "costs_picture",
    "legend_panel",
    "map_pixels",
    "run_picture",
    "scale_bar_px",
    "with_legend",
    "write_fuse_outputs",
]

COST_COLOURS_BGR: dict[int, tuple[int, int, int]] = {
    LETHAL: (0, 0, 0),
    INSCRIBED: (40, 40, 160),
    FREE: (255, 255, 255),
    UNKNOWN: (160, 160, 160),
}
"""BGR colour of each single-valued Nav2 cost: lethal black, inscribed dark red, free white, unknown grey
(inflated costs 1-252 are shades of orange, ``cost_colours``)."""

OVERLAY_COLOURS_BGR: dict[str, tuple[int, int, int]] = {
    "missed": (235, 190, 120),
    "obstacle": (200, 60, 0),
    "path": (0, 150, 0),
    "robot": (0, 0, 220),
    "goal": (200, 0, 200),
}
"""BGR colours drawn over a map: ground-truth obstacle cells the map does not mark lethal (light blue), the
outline of a scenario's obstacle (blue), the driven path (green), the robot's footprint (red), the goal
(magenta cross)."""


def cost_colours(costs: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 BGR colour of each Nav2 cost in ``costs`` (any shape of uint8 values), no flip or scale."""
    costs = np.asarray(costs)
    img = np.full((*costs.shape, 3), 255, dtype=np.uint8)
    inflated = (costs >= 1) & (costs <= MAX_NON_OBSTACLE)
    shade = (255 - costs.astype(np.int32) * 200 // 252).astype(np.uint8)
    img[inflated] = np.stack([shade[inflated] // 3, shade[inflated] // 2 + 60, np.full(inflated.sum(), 255)], -1)
    for value in (INSCRIBED, LETHAL, UNKNOWN):
        img[costs == value] = COST_COLOURS_BGR[value]
    return img


def costs_picture(costs: np.ndarray, scale: int = 2) -> np.ndarray:
    """(rows, cols, 3) uint8 BGR top view of Nav2 costs: world x up the image, world y to the left.

    Lethal black, inscribed dark red, inflated shades of orange, free white, unknown grey
    (``cost_colours``); each cell is ``scale`` x ``scale`` pixels. No legend: ``with_legend`` adds one.
    """
    img = cost_colours(np.asarray(costs)[::-1, ::-1])
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


@dataclass(frozen=True)
class LegendEntry:
    """One row of a picture's legend: a mark and its label."""

    label: str
    """Text beside the mark."""
    colour_bgr: tuple[int, int, int] | None
    """The mark's colour as the map draws it; None for the 'ramp' of inflated costs."""
    mark: str = "swatch"
    """'swatch' (a filled box), 'ramp' (inflated costs 252 -> 1), 'outline' (a box's edge), 'line', 'circle'
    or 'cross'."""


COST_LEGEND: tuple[LegendEntry, ...] = (
    LegendEntry("lethal (254)", COST_COLOURS_BGR[LETHAL]),
    LegendEntry("inscribed (253)", COST_COLOURS_BGR[INSCRIBED]),
    LegendEntry("inflated (252-1)", None, "ramp"),
    LegendEntry("free (0)", COST_COLOURS_BGR[FREE]),
    LegendEntry("unknown (255)", COST_COLOURS_BGR[UNKNOWN]),
)
"""The legend of a bare ``costs_picture``."""

LEGEND_FONT_SCALE = 0.4
"""cv2.FONT_HERSHEY_SIMPLEX scale of the legend's text (about 9 px capitals, as the tiles' labels)."""
LEGEND_PAD_PX = 6
"""Margin around the legend's contents and between a mark and its label, pixels."""
LEGEND_ROW_PX = 16
"""Height of one legend row, pixels."""
SWATCH_W_PX, SWATCH_H_PX = 20, 10
"""Size of a legend mark (a swatch's filled inside; its 1 px frame lies around it), pixels."""
SCALE_BAR_H_PX = 3
"""Thickness of the 1 m scale bar, pixels."""
_FRAME_BGR = (90, 90, 90)
_SEPARATOR_BGR = (200, 200, 200)


def scale_bar_px(resolution_m: float, scale: float) -> int:
    """Length in pixels of 1 m on a picture of ``resolution_m`` cells drawn ``scale`` pixels per cell."""
    if not (resolution_m > 0 and scale > 0):
        msg = f"a scale bar needs resolution_m > 0 and scale > 0, got {resolution_m} and {scale}"
        raise ConfigError(msg, key="resolution_m" if not resolution_m > 0 else "scale")
    return round(1.0 / resolution_m * scale)


def _text_width(text: str) -> int:
    import cv2

    return cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, LEGEND_FONT_SCALE, 1)[0][0]


def _draw_mark(canvas: np.ndarray, entry: LegendEntry, x0: int, y0: int) -> None:
    """Draw ``entry``'s mark with its top-left inside corner at (x0, y0)."""
    import cv2

    if entry.mark != "ramp" and entry.colour_bgr is None:
        msg = f"legend entry {entry.label!r} ({entry.mark}) needs a colour"
        raise ConfigError(msg, key="colour_bgr")
    w, h = SWATCH_W_PX, SWATCH_H_PX
    colour = entry.colour_bgr
    if entry.mark in ("swatch", "ramp", "outline"):
        cv2.rectangle(canvas, (x0 - 1, y0 - 1), (x0 + w, y0 + h), colour if entry.mark == "outline" else _FRAME_BGR, 1)
        if entry.mark == "swatch":
            canvas[y0:y0 + h, x0:x0 + w] = colour
        elif entry.mark == "ramp":  # the inflated costs from next to the obstacle (252) to the far edge (1)
            costs = np.rint(np.linspace(MAX_NON_OBSTACLE, 1, w)).astype(np.uint8)
            canvas[y0:y0 + h, x0:x0 + w] = cost_colours(costs)[None]
    elif entry.mark == "line":
        cv2.line(canvas, (x0, y0 + h // 2), (x0 + w - 1, y0 + h // 2), colour, 2)
    elif entry.mark == "circle":
        cv2.circle(canvas, (x0 + w // 2, y0 + h // 2), h // 2 + 1, colour, 1)
    elif entry.mark == "cross":
        cv2.drawMarker(canvas, (x0 + w // 2, y0 + h // 2), colour, cv2.MARKER_CROSS, 9, 1)
    else:
        msg = f"legend entry {entry.label!r} has an unknown mark {entry.mark!r}"
        raise ConfigError(msg, key="mark")


def legend_panel(entries: Sequence[LegendEntry], resolution_m: float, scale: float) -> np.ndarray:
    """(h, w, 3) uint8 BGR legend: one row per entry (mark, label), then a 1 m scale bar with its label.

    Rows are ``LEGEND_ROW_PX`` high below a ``LEGEND_PAD_PX`` margin; the mark's inside is ``SWATCH_W_PX`` x
    ``SWATCH_H_PX`` at x = pad; the scale bar is ``scale_bar_px(resolution_m, scale)`` long and
    ``SCALE_BAR_H_PX`` thick, black, at x = pad, 4 px below the last row. The panel's first column is a light
    grey separator. w = pad + max(swatch + pad + widest label, bar, '1 m') + pad.
    """
    import cv2

    bar = scale_bar_px(resolution_m, scale)
    pad, row = LEGEND_PAD_PX, LEGEND_ROW_PX
    label_x = pad + SWATCH_W_PX + pad
    width = pad + max([SWATCH_W_PX + pad + _text_width(e.label) for e in entries] + [bar, _text_width("1 m")]) + pad
    bar_y = pad + len(entries) * row + 4
    height = bar_y + SCALE_BAR_H_PX + 14 + pad
    canvas = np.full((height, width, 3), 255, np.uint8)
    for k, entry in enumerate(entries):
        y = pad + k * row
        _draw_mark(canvas, entry, pad, y + (row - SWATCH_H_PX) // 2)
        cv2.putText(canvas, entry.label, (label_x, y + row - 4), cv2.FONT_HERSHEY_SIMPLEX, LEGEND_FONT_SCALE,
                    (0, 0, 0), 1, cv2.LINE_AA)
    canvas[bar_y:bar_y + SCALE_BAR_H_PX, pad:pad + bar] = 0
    cv2.putText(canvas, "1 m", (pad, bar_y + SCALE_BAR_H_PX + 12), cv2.FONT_HERSHEY_SIMPLEX, LEGEND_FONT_SCALE,
                (0, 0, 0), 1, cv2.LINE_AA)
    canvas[:, 0] = _SEPARATOR_BGR
    return canvas


def with_legend(picture: np.ndarray, resolution_m: float, scale: float,
                entries: Sequence[LegendEntry] = COST_LEGEND) -> np.ndarray:
    """``picture`` (H, W, 3) uint8 with ``legend_panel(entries, resolution_m, scale)`` in a white margin to its
    right, top-aligned: (max(H, h), W + w, 3); the picture's pixels are unchanged (white below it when the
    legend is taller). ``scale``: pixels per map cell in ``picture``."""
    picture = np.asarray(picture)
    if picture.ndim != 3 or picture.shape[2] != 3 or picture.dtype != np.uint8:
        msg = f"with_legend needs an (H, W, 3) uint8 picture, got {picture.shape} {picture.dtype}"
        raise ConfigError(msg, key="picture")
    panel = legend_panel(entries, resolution_m, scale)
    h, w = picture.shape[:2]
    out = np.full((max(h, panel.shape[0]), w + panel.shape[1], 3), 255, np.uint8)
    out[:h, :w] = picture
    out[:panel.shape[0], w:] = panel
    return out


RUN_LEGEND: tuple[LegendEntry, ...] = (
    *COST_LEGEND,
    LegendEntry("ground truth, not lethal", OVERLAY_COLOURS_BGR["missed"]),
    LegendEntry("path (camera)", OVERLAY_COLOURS_BGR["path"], "line"),
    LegendEntry("robot footprint", OVERLAY_COLOURS_BGR["robot"], "circle"),
)
"""The legend of ``run_picture``: the costs, then what is drawn over them."""


def map_pixels(spec: GridSpec, scale: float, xy_m: np.ndarray) -> np.ndarray:
    """(n, 2) int32 (column, row) pixels of world points (n, 2) metres on ``costs_picture(costs on spec, scale)``
    (x up the image, y to the left; a cell's corner at (x, y) = origin + (i, j) * resolution)."""
    xy = np.atleast_2d(np.asarray(xy_m, float))
    if xy.shape[-1] != 2:
        msg = f"world points must have shape (n, 2), got {xy.shape}"
        raise ConfigError(msg, key="xy_m")
    fi = (xy[:, 0] - spec.origin_xy_m[0]) / spec.resolution_m
    fj = (xy[:, 1] - spec.origin_xy_m[1]) / spec.resolution_m
    return np.round(np.stack([(spec.shape[1] - fj) * scale, (spec.shape[0] - fi) * scale], axis=1)).astype(np.int32)


def run_picture(costs: np.ndarray, spec: GridSpec, scale: int = 2, *, occupied: np.ndarray | None = None,
                path_xy_m: np.ndarray | None = None, robot_radius_m: float | None = None) -> np.ndarray:
    """``costs_picture(costs, scale)`` with a run drawn over it and ``RUN_LEGEND`` beside it.

    Args:
        costs: spec.shape uint8 Nav2 costs.
        occupied: spec.shape bool ground-truth occupancy; its cells the map does not mark lethal are painted
            light blue (OVERLAY_COLOURS_BGR['missed']).
        path_xy_m: (n, 2) camera positions, metres: a green polyline.
        robot_radius_m: a red footprint circle of this radius at the path's last point.
    Returns:
        (max(H, legend h), W + legend w, 3) uint8 BGR, H, W = spec.shape * scale.
    """
    import cv2

    costs = np.asarray(costs)
    if costs.shape != tuple(spec.shape):
        msg = f"costs must have the grid's shape {tuple(spec.shape)}, got {costs.shape}"
        raise ConfigError(msg, key="costs")
    img = cost_colours(costs[::-1, ::-1])
    if occupied is not None:
        if np.shape(occupied) != costs.shape:
            msg = f"occupied must have the grid's shape {costs.shape}, got {np.shape(occupied)}"
            raise ConfigError(msg, key="occupied")
        img[(np.asarray(occupied, bool) & (costs != LETHAL))[::-1, ::-1]] = OVERLAY_COLOURS_BGR["missed"]
    img = np.ascontiguousarray(np.repeat(np.repeat(img, scale, axis=0), scale, axis=1))
    entries = list(COST_LEGEND) + ([RUN_LEGEND[5]] if occupied is not None else [])
    if path_xy_m is not None and len(path_xy_m):
        pts = map_pixels(spec, scale, path_xy_m)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, OVERLAY_COLOURS_BGR["path"], 1, cv2.LINE_AA)
        entries.append(RUN_LEGEND[6])
        if robot_radius_m is not None:
            radius = max(round(robot_radius_m / spec.resolution_m * scale), 2)
            cv2.circle(img, tuple(int(v) for v in pts[-1]), radius, OVERLAY_COLOURS_BGR["robot"], 1, cv2.LINE_AA)
            entries.append(RUN_LEGEND[7])
    return with_legend(img, spec.resolution_m, scale, entries)


def _tile(snapshots: list[tuple[int, GridSpec, np.ndarray]], columns: int = 4) -> np.ndarray:
    import cv2

    pics = []
    for index, _, costs in snapshots:
        pic = costs_picture(costs, 1).copy()
        cv2.putText(pic, f"frame {index}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 0, 0), 1)
        pics.append(pic)
    h, w = pics[0].shape[:2]
    rows = -(-len(pics) // columns)
    canvas = np.full((rows * h, min(columns, len(pics)) * w, 3), 255, dtype=np.uint8)
    for k, pic in enumerate(pics):
        r, c = divmod(k, columns)
        canvas[r * h:(r + 1) * h, c * w:(c + 1) * w] = pic
    return canvas


def write_fuse_outputs(result: FuseResult, out_dir: str | Path) -> list[Path]:
    """Write ``costmap.png`` (2 px per cell, with the legend and a 1 m scale bar), ``costmap.yaml``/``.pgm``
    (trinary, as map_saver would save the published costmap), ``costmap_raw.yaml``/``.pgm`` (raw mode: every
    OccupancyGrid value exact), ``frames.csv`` and ``timeline.png`` (the snapshots tiled, 1 px per cell, with
    the legend); returns the paths written."""
    import cv2

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    png = out / "costmap.png"
    cv2.imwrite(str(png), with_legend(costs_picture(result.costs, 2), result.spec.resolution_m, 2))
    written.append(png)
    grid = occupancy_from_costs(result.costs, result.spec)
    for name, mode in (("costmap.yaml", "trinary"), ("costmap_raw.yaml", "raw")):
        image = write_map(out / name, grid, mode=mode)
        written += [out / name, image]
    csv_path = out / "frames.csv"
    keys = list(dict.fromkeys(k for row in result.rows for k in row))
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(result.rows)
    written.append(csv_path)
    timeline = out / "timeline.png"
    cv2.imwrite(str(timeline), with_legend(_tile(result.snapshots), result.spec.resolution_m, 1))
    written.append(timeline)
    return written
