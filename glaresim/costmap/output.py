"""Files ``glaresim fuse`` writes: the final costmap as PNG and map_server YAML + PGM, a per-frame CSV,
and a tiled picture of the map over time."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from glaresim.costmap.fusion import FuseResult
from glaresim.grid import GridSpec
from glaresim.mapio import occupancy_from_costs, write_map

__all__ = ["costs_picture", "write_fuse_outputs"]


def costs_picture(costs: np.ndarray, scale: int = 2) -> np.ndarray:
    """(rows, cols, 3) uint8 BGR top view of Nav2 costs: world x up the image, world y to the left.

    Lethal black, inscribed dark red, inflated shades of orange, free white, unknown grey.
    """
    costs = np.asarray(costs)
    top = costs[::-1, ::-1]
    img = np.full((*top.shape, 3), 255, dtype=np.uint8)
    inflated = (top >= 1) & (top <= 252)
    shade = (255 - top.astype(np.int32) * 200 // 252).astype(np.uint8)
    img[inflated] = np.stack([shade[inflated] // 3, shade[inflated] // 2 + 60, np.full(inflated.sum(), 255)], -1)
    img[top == 253] = (40, 40, 160)
    img[top == 254] = (0, 0, 0)
    img[top == 255] = (160, 160, 160)
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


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
    """Write ``costmap.png``, ``costmap.yaml``/``.pgm`` (trinary, as map_saver would save the published
    costmap), ``costmap_raw.yaml``/``.pgm`` (raw mode: every OccupancyGrid value exact), ``frames.csv``
    and ``timeline.png``; returns the paths written."""
    import cv2

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    png = out / "costmap.png"
    cv2.imwrite(str(png), costs_picture(result.costs))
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
    cv2.imwrite(str(timeline), _tile(result.snapshots))
    written.append(timeline)
    return written
