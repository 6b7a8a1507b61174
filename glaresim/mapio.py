"""Costmaps out as ROS messages and files: nav_msgs/OccupancyGrid values and map_server YAML + PGM.

- ``occupancy_from_costs``: Nav2's costmap publisher translation (costmap_2d -> OccupancyGrid):
  0 -> 0, 1..252 -> 1 + 97 (c - 1) / 251 (integer division, as Nav2's cost translation table),
  253 -> 99, 254 -> 100, 255 -> -1.
- OccupancyGrid layout: ``data`` is row-major with x along columns (index x + y * width). Our grids have
  rows along world x (cell (i, j) = (x, y)), so ``OccupancyGrid.data[y, x] = grid[x, y]`` (a transpose);
  ``origin`` is the world position of the lower-left corner of cell (0, 0).
- map_server files follow nav2_map_server's map_io: the image's row 0 is the top of the map (largest
  y), column 0 the smallest x; ``origin`` [x, y, yaw] is the lower-left pixel's corner. Reading: shade =
  pixel / 255, occ = 1 - shade (negate 0) or shade (negate 1); trinary: occ > occupied_thresh -> 100,
  occ < free_thresh -> 0, else -1; scale: like trinary but values in between map to
  rint(100 (occ - free) / (occupied - free)); raw: value = pixel if 0..100 else -1. Writing follows
  map_saver (trinary: -1 -> 205, v <= rint(100 free_thresh) -> 254, v >= rint(100 occupied_thresh) -> 0,
  else 205; raw: v -> v, -1 -> 255).
- Note: with Nav2's map_saver default free_thresh 0.25, map_server reads the unknown grey 205
  (occ = 50/255 = 0.196) back as *free* (a known trap, e.g. slam_toolbox issue #587). ``write_map``
  therefore defaults to ROS 1's free_thresh 0.196, which keeps unknown cells unknown on reload.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from glaresim.errors import ConfigError, ReaderError
from glaresim.grid import GridSpec

__all__ = [
    "OccupancyGrid",
    "costs_translation_table",
    "occupancy_from_costs",
    "occupancy_from_state",
    "read_map",
    "read_pgm",
    "write_map",
    "write_pgm",
]

MODES = ("trinary", "scale", "raw")


@dataclass(frozen=True)
class OccupancyGrid:
    """A nav_msgs/OccupancyGrid's content.

    Attributes:
        data: (height, width) int8, row y (world y index), column x; -1 unknown, 0..100 occupancy.
        resolution_m: cell size, metres.
        origin: (x_m, y_m, yaw_rad) of the lower-left corner of cell (0, 0) in the map frame.
    """

    data: np.ndarray
    resolution_m: float
    origin: tuple[float, float, float]

    @property
    def width(self) -> int:
        """Cells along x."""
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        """Cells along y."""
        return int(self.data.shape[0])

    def flat(self) -> np.ndarray:
        """(width * height,) int8 in message order (index x + y * width)."""
        return np.ascontiguousarray(self.data).reshape(-1)

    def to_grid(self) -> np.ndarray:
        """(width, height) int8 in our grid layout (rows along x)."""
        return np.ascontiguousarray(self.data.T)


def costs_translation_table() -> np.ndarray:
    """(256,) int8: Nav2's costmap_2d cost -> OccupancyGrid value table."""
    c = np.arange(256)
    table = 1 + (97 * (c - 1)) // 251
    table[0] = 0
    table[253] = 99
    table[254] = 100
    table[255] = -1
    return table.astype(np.int8)


def occupancy_from_costs(costs: np.ndarray, spec: GridSpec) -> OccupancyGrid:
    """The OccupancyGrid Nav2's costmap publisher sends for a costmap_2d cost grid.

    Args:
        costs: (X, Y) uint8 Nav2 costs on ``spec`` (rows along x).
    """
    costs = np.asarray(costs)
    if costs.dtype != np.uint8 or costs.shape != tuple(spec.shape):
        msg = f"costs must be uint8 of shape {tuple(spec.shape)}, got {costs.dtype} {costs.shape}"
        raise ValueError(msg)
    data = costs_translation_table()[costs].T
    return OccupancyGrid(np.ascontiguousarray(data), spec.resolution_m, (*spec.origin_xy_m, 0.0))


def occupancy_from_state(occupied: np.ndarray, known: np.ndarray, spec: GridSpec) -> OccupancyGrid:
    """Trinary OccupancyGrid of a binary map: 100 occupied, 0 known free, -1 unknown.

    Args:
        occupied, known: (X, Y) bool on ``spec``.
    """
    occupied = np.asarray(occupied, dtype=bool)
    known = np.asarray(known, dtype=bool)
    if occupied.shape != tuple(spec.shape) or known.shape != tuple(spec.shape):
        msg = f"occupied and known must have shape {tuple(spec.shape)}, got {occupied.shape}, {known.shape}"
        raise ValueError(msg)
    grid = np.where(occupied, 100, np.where(known, 0, -1)).astype(np.int8)
    return OccupancyGrid(np.ascontiguousarray(grid.T), spec.resolution_m, (*spec.origin_xy_m, 0.0))


def write_pgm(path: str | Path, image: np.ndarray) -> None:
    """Write a binary 8-bit PGM (P5).

    Args:
        image: (rows, cols) uint8, row 0 at the top.
    """
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        msg = f"image must be (rows, cols) uint8, got {image.dtype} {image.shape}"
        raise ValueError(msg)
    header = f"P5\n{image.shape[1]} {image.shape[0]}\n255\n".encode("ascii")
    Path(path).write_bytes(header + np.ascontiguousarray(image).tobytes())


_PGM_TOKEN = re.compile(rb"(?:\s|#[^\n]*\n)*(\S+)")


def read_pgm(path: str | Path) -> np.ndarray:
    """Read an 8-bit (maxval <= 255) or 16-bit binary PGM (P5) as (rows, cols) values scaled to 0..255.

    Raises:
        ReaderError: naming the file, when the header is not a P5 PGM or the pixel data is short.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        msg = f"cannot read the map image ({err.strerror})"
        raise ReaderError(msg, path=path) from err
    pos, tokens = 0, []
    for _ in range(4):
        m = _PGM_TOKEN.match(raw, pos)
        if m is None:
            msg = "truncated PGM header"
            raise ReaderError(msg, path=path)
        tokens.append(m.group(1))
        pos = m.end()
    if tokens[0] != b"P5":
        msg = f"not a binary PGM: magic {tokens[0][:8]!r}, expected b'P5'"
        raise ReaderError(msg, path=path)
    try:
        width, height, maxval = (int(t) for t in tokens[1:])
    except ValueError as err:
        msg = f"bad PGM header values {[t[:8] for t in tokens[1:]]}"
        raise ReaderError(msg, path=path) from err
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        msg = f"bad PGM size {width}x{height} or maxval {maxval}"
        raise ReaderError(msg, path=path)
    pos += 1  # the single whitespace byte after maxval
    dtype = np.dtype(np.uint8) if maxval < 256 else np.dtype(">u2")
    need = width * height * dtype.itemsize
    if len(raw) - pos < need:
        msg = f"PGM pixel data truncated: {len(raw) - pos} bytes, need {need} for {width}x{height}"
        raise ReaderError(msg, path=path)
    pixels = np.frombuffer(raw, dtype=dtype, count=width * height, offset=pos).reshape(height, width)
    if maxval == 255:
        return pixels.astype(np.uint8)
    return np.rint(pixels.astype(np.float64) * 255.0 / maxval).astype(np.uint8)


def write_map(yaml_path: str | Path, grid: OccupancyGrid, mode: str = "trinary", occupied_thresh: float = 0.65,
              free_thresh: float = 0.196) -> Path:
    """Write ``grid`` as a map_server YAML + PGM pair the way Nav2's map_saver does.

    Args:
        yaml_path: the YAML file; the image goes next to it with the same stem and ``.pgm``.
        mode: 'trinary' (thresholded: occupied / free / unknown) or 'raw' (exact 0..100 and -1).
        occupied_thresh, free_thresh: written to the YAML and used by trinary thresholding.
    Returns:
        The image path.
    """
    if mode not in ("trinary", "raw"):
        msg = f"write_map mode must be 'trinary' or 'raw' (scale needs an alpha channel), got {mode!r}"
        raise ConfigError(msg, path=yaml_path, key="mode")
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        msg = f"need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh}, {occupied_thresh}"
        raise ConfigError(msg, path=yaml_path, key="free_thresh")
    yaml_path = Path(yaml_path)
    image_path = yaml_path.with_suffix(".pgm")
    v = grid.data.astype(np.int16)[::-1, :]  # image row 0 = top = largest y
    unknown = (v < 0) | (v > 100)
    if mode == "trinary":
        free_int = round(free_thresh * 100.0)  # map_saver: std::rint
        occ_int = round(occupied_thresh * 100.0)
        pixels = np.full(v.shape, 205, dtype=np.uint8)
        pixels[~unknown & (v <= free_int)] = 254
        pixels[~unknown & (v > free_int) & (v >= occ_int)] = 0
    else:
        pixels = np.where(unknown, 255, v).astype(np.uint8)
    write_pgm(image_path, pixels)
    meta = {
        "image": image_path.name,
        "mode": mode,
        "resolution": float(grid.resolution_m),
        "origin": [float(grid.origin[0]), float(grid.origin[1]), float(grid.origin[2])],
        "negate": 0,
        "occupied_thresh": float(occupied_thresh),
        "free_thresh": float(free_thresh),
    }
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return image_path


def _yaml_value(doc: dict, key: str, kind: type, path: Path) -> object:
    if key not in doc:
        msg = f"map YAML has no {key!r}"
        raise ReaderError(msg, path=path, key=key)
    value = doc[key]
    try:
        if kind is list:
            out = [float(x) for x in value]
            if len(out) != 3:
                raise ValueError
            return out
        return kind(value)
    except (TypeError, ValueError) as err:
        msg = f"map YAML {key!r} has a bad value {value!r}"
        raise ReaderError(msg, path=path, key=key) from err


def read_map(yaml_path: str | Path) -> OccupancyGrid:
    """Load a map_server YAML + image pair with nav2_map_server's loadMapFromFile rules (PGM images).

    Raises:
        ReaderError: naming the file and key for a missing/bad YAML key or an unreadable image.
    """
    yaml_path = Path(yaml_path)
    try:
        doc = yaml.safe_load(yaml_path.read_text())
    except OSError as err:
        msg = f"cannot read the map YAML ({err.strerror})"
        raise ReaderError(msg, path=yaml_path) from err
    except yaml.YAMLError as err:
        msg = f"map YAML does not parse: {err}"
        raise ReaderError(msg, path=yaml_path) from err
    if not isinstance(doc, dict):
        msg = "map YAML is not a mapping"
        raise ReaderError(msg, path=yaml_path)
    image = str(_yaml_value(doc, "image", str, yaml_path))
    resolution = float(_yaml_value(doc, "resolution", float, yaml_path))
    origin = _yaml_value(doc, "origin", list, yaml_path)
    occ_th = float(_yaml_value(doc, "occupied_thresh", float, yaml_path))
    free_th = float(_yaml_value(doc, "free_thresh", float, yaml_path))
    mode = str(doc.get("mode", "trinary"))
    if mode not in MODES:
        msg = f"map YAML mode {mode!r} is not one of {', '.join(MODES)}"
        raise ReaderError(msg, path=yaml_path, key="mode")
    negate_raw = doc.get("negate", 0)
    if isinstance(negate_raw, bool) or negate_raw in (0, 1):
        negate = bool(negate_raw)
    else:
        msg = f"map YAML 'negate' must be 0/1 or a bool, got {negate_raw!r}"
        raise ReaderError(msg, path=yaml_path, key="negate")
    image_path = Path(image) if Path(image).is_absolute() else yaml_path.parent / image
    pixels = read_pgm(image_path).astype(np.float64)
    shade = pixels / 255.0
    occ = shade if negate else 1.0 - shade
    if mode == "trinary":
        value = np.where(occ_th < occ, 100, np.where(occ < free_th, 0, -1))
    elif mode == "scale":  # a PGM has no alpha, so every pixel is opaque
        between = np.rint((occ - free_th) / (occ_th - free_th) * 100.0)
        value = np.where(occ_th < occ, 100, np.where(occ < free_th, 0, between))
    else:
        pct = np.round(shade * 255.0)
        value = np.where((pct >= 0) & (pct <= 100), pct, -1)
    data = value.astype(np.int8)[::-1, :]  # image row y -> map row height - 1 - y
    if not math.isfinite(resolution) or resolution <= 0:
        msg = f"map YAML resolution must be positive, got {resolution}"
        raise ReaderError(msg, path=yaml_path, key="resolution")
    return OccupancyGrid(np.ascontiguousarray(data), resolution, (origin[0], origin[1], origin[2]))
