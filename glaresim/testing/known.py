"""Known frames for other projects' tests: an emulated D435 frame of a small known scene, with its exact
ground truth, rendered once per parameter set and cached on disk.

    frame = known_frame("mirror_floor", wall_distance_m=2.5, width=424)
    frame.depth_m       # what the emulated D435 measures (holes, mirror spikes)
    frame.depth_gt_m    # the exact z-depth of the geometry

The cache lives in ``cache_dir``, else ``$GLARESIM_CACHE``, else ``~/.cache/glaresim`` (sub-folder
``known_frames``). An entry's key hashes every input: scene, spec file bytes, seed, overrides, image size,
frame index, the renderer's name and the source code of the glaresim modules that make a frame; so a
changed emulator never serves a stale frame. Entries are written atomically (temporary file + rename).
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import glaresim
from glaresim.config import CostmapConfig
from glaresim.errors import DatasetError, RenderError
from glaresim.frame import Frame, Intrinsics, Labels
from glaresim.jsonutil import json_ready

__all__ = [
    "CACHE_ENV",
    "FORMAT_VERSION",
    "RenderFn",
    "cache_key",
    "clear_cache",
    "default_cache_dir",
    "default_render",
    "known_frame",
    "known_ground_truth",
    "load_frame",
    "save_frame",
]

CACHE_ENV = "GLARESIM_CACHE"
"""Environment variable naming the cache root."""

FORMAT_VERSION = 1
"""Version of the cache file layout (part of every key)."""

RenderFn = Callable[[Any, np.ndarray, int, int, int], Frame]
"""A renderer: (scene, pose (4, 4), width, height, seed) -> Frame."""

_CODE_PARTS = ("render", "scene", "stereo", "labels.py", "frame.py", "config.py")
_code_digest: str | None = None


def default_cache_dir() -> Path:
    """``$GLARESIM_CACHE`` or ``~/.cache/glaresim``, plus ``known_frames``."""
    root = os.environ.get(CACHE_ENV)
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "glaresim"
    return base / "known_frames"


def _code_version() -> str:
    """Hash of the sources that shape a frame (so cache entries die with the code that made them)."""
    global _code_digest
    if _code_digest is None:
        h = hashlib.sha256(glaresim.__version__.encode())
        pkg = Path(glaresim.__file__).resolve().parent
        for part in _CODE_PARTS:
            p = pkg / part
            files = sorted(p.rglob("*.py")) if p.is_dir() else [p] if p.exists() else []
            for f in files:
                h.update(str(f.relative_to(pkg)).encode())
                h.update(f.read_bytes())
        _code_digest = h.hexdigest()[:16]
    return _code_digest


def default_render(scene: Any, pose: np.ndarray, width: int, height: int, seed: int) -> Frame:
    """Render with ``glaresim.emulate`` at width x height (default EmulatorConfig otherwise)."""
    try:
        from glaresim.render.emulator import EmulatorConfig, emulate, with_resolution
    except ImportError as err:
        msg = f"the emulator (glaresim.render.emulator) is not available: {err}"
        raise RenderError(msg) from err
    return emulate(scene, pose, with_resolution(EmulatorConfig(), width, height), seed=seed)


def cache_key(params: Mapping[str, Any]) -> str:
    """Hex digest naming the cache entry of a parameter set (JSON-serialisable values)."""
    text = json.dumps(params, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def save_frame(frame: Frame, path: str | Path) -> Path:
    """Write a Frame as one ``.npz`` (no pickles), atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {"depth_m": frame.depth_m, "T_world_from_camera": frame.T_world_from_camera}
    for name in ("rgb", "ir_left", "ir_right", "depth_gt_m"):
        value = getattr(frame, name)
        if value is not None:
            arrays[name] = value
    if frame.labels is not None:
        for name in ("hole", "spike", "reliability_binary", "reliability_soft"):
            arrays[f"labels.{name}"] = getattr(frame.labels, name)
    for name, value in frame.extras.items():
        arrays[f"extras.{name}"] = value
    i = frame.intrinsics
    header = {"format": FORMAT_VERSION, "timestamp_s": frame.timestamp_s, "meta": json_ready(dict(frame.meta)),
              "intrinsics": [i.fx_px, i.fy_px, i.cx_px, i.cy_px, i.width, i.height]}
    arrays["header.json"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)
    return path


def load_frame(path: str | Path) -> Frame:
    """Read a Frame written by :func:`save_frame`.

    Raises:
        DatasetError: missing, truncated or inconsistent file (naming it).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
        raise DatasetError(f"cannot read the cached frame ({type(err).__name__}: {err})", path=path) from err
    try:
        header = json.loads(arrays.pop("header.json").tobytes().decode())
        if header.get("format") != FORMAT_VERSION:
            raise DatasetError(f"cache format {header.get('format')!r}, expected {FORMAT_VERSION}", path=path)
        fx, fy, cx, cy, w, h = header["intrinsics"]
        labels = None
        if "labels.hole" in arrays:
            labels = Labels(*(arrays.pop(f"labels.{n}") for n in ("hole", "spike", "reliability_binary",
                                                                   "reliability_soft")))
        extras = {k[len("extras."):]: arrays.pop(k) for k in list(arrays) if k.startswith("extras.")}
        return Frame(depth_m=arrays["depth_m"], intrinsics=Intrinsics(fx, fy, cx, cy, int(w), int(h)),
                     T_world_from_camera=arrays["T_world_from_camera"], timestamp_s=float(header["timestamp_s"]),
                     rgb=arrays.get("rgb"), ir_left=arrays.get("ir_left"), ir_right=arrays.get("ir_right"),
                     depth_gt_m=arrays.get("depth_gt_m"), labels=labels, extras=extras, meta=header["meta"])
    except DatasetError:
        raise
    except (KeyError, ValueError, TypeError, UnicodeDecodeError) as err:
        raise DatasetError(f"the cached frame is inconsistent ({type(err).__name__}: {err})", path=path) from err


def _default_height(width: int) -> int:
    return max(1, round(width * 480 / 848))


def known_frame(scene: str = "mirror_floor", *, seed: int = 0, width: int = 424, height: int | None = None,
                frame_index: int = 0, cache_dir: str | Path | None = None, render: RenderFn | None = None,
                refresh: bool = False, **overrides: Any) -> Frame:
    """An emulated frame of a shipped (or spec-file) scene at one trajectory pose, cached on disk.

    Args:
        scene: shipped name ('plane', 'mirror_floor', 'glass_pane', 'corridor_L2'...) or a spec path.
        width, height: image size (height default: width * 480 / 848).
        frame_index: which pose of the scene's trajectory.
        render: renderer (default :func:`default_render`, i.e. glaresim.emulate).
        refresh: render again even if cached.
        **overrides: spec keys, e.g. ``wall_distance_m=2.5`` or ``**{"floor.roughness": 0.01}``.
    Returns:
        the Frame; ``depth_gt_m`` is the exact depth, ``meta['known_frame']`` the parameters.
    """
    from glaresim.scene import build, load_spec

    height = _default_height(width) if height is None else height
    spec = load_spec(scene)
    spec_bytes = spec.path.read_bytes() if spec.path is not None else b""
    render_fn = render or default_render
    params = {
        "scene": spec.name, "spec_sha256": hashlib.sha256(spec_bytes).hexdigest(), "seed": int(seed),
        "width": int(width), "height": int(height), "frame_index": int(frame_index),
        "overrides": json_ready(dict(sorted(overrides.items()))),
        "renderer": f"{getattr(render_fn, '__module__', '?')}.{getattr(render_fn, '__qualname__', repr(render_fn))}",
        "code": _code_version(), "format": FORMAT_VERSION,
    }
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = root / f"{spec.name}-{cache_key(params)}.npz"
    if path.exists() and not refresh:
        try:
            return load_frame(path)
        except DatasetError as err:
            warnings.warn(f"glaresim.testing: re-rendering a bad cache entry ({err})", RuntimeWarning, stacklevel=2)
    built = build(spec, seed, overrides or None)
    if not 0 <= frame_index < len(built.trajectory):
        raise RenderError(f"frame_index {frame_index} is outside the trajectory (0..{len(built.trajectory) - 1})",
                          path=spec.path, frame=frame_index)
    frame = render_fn(built, built.trajectory[frame_index], int(width), int(height), int(seed))
    meta = dict(frame.meta)
    meta["known_frame"] = params
    meta["frame_index"] = int(frame_index)
    stamp = float(built.timestamps_s[frame_index])  # the pose's time on the trajectory
    frame = Frame(frame.depth_m, frame.intrinsics, frame.T_world_from_camera, stamp, frame.rgb,
                  frame.ir_left, frame.ir_right, frame.depth_gt_m, frame.labels, dict(frame.extras), meta)
    save_frame(frame, path)
    return frame


def known_ground_truth(scene: str = "mirror_floor", *, seed: int = 0, frame_index: int = 0,
                       config: CostmapConfig = CostmapConfig(), **overrides: Any):
    """The exact local ground truth (O_gt, F_gt, inflated costs) at a known frame's pose (not cached: cheap).

    Returns:
        a glaresim.scene.GroundTruthMap of the robot's local window at that pose.
    """
    from glaresim.scene import build, ground_truth, load_spec, local_ground_truth

    built = build(load_spec(scene), seed, overrides or None)
    pose = built.trajectory[frame_index]
    whole = ground_truth(built, config=config)
    return local_ground_truth(built, pose, config, whole=whole)


def clear_cache(cache_dir: str | Path | None = None) -> int:
    """Delete the cached known frames; returns how many files went."""
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    n = 0
    for p in root.glob("*.npz"):
        p.unlink()
        n += 1
    return n
