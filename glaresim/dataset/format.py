"""The on-disk dataset format, version 1: frame EXR files, shard manifests and ``dataset.json``.

Layout (docs/dataset-format.md)::

    DIR/dataset.json                          format, version, job config, the shard plan
    DIR/shards/<shard_id>/manifest.jsonl      one JSON record per complete frame, sorted by frame index
    DIR/shards/<shard_id>/<frame_id>.exr      one multi-channel OpenEXR file per frame

Every file is written to a temporary name in its own folder, fsynced and renamed with ``os.replace``, so a
reader (or a killed job) sees either the old file, the new one, or none, never half a file. EXR files are
deterministic: ZIP compression, scanline storage, no time or host attributes, channels in a fixed order,
so identical frames give byte-identical files (their sha256 is in the manifest).

Channels (``FRAME_CHANNELS``): depth as FLOAT (float32); IR, RGB, masks, reliability targets and normals as
HALF (float16; uint8 values and 0/1 masks are exact in float16, ``reliability_soft`` keeps ~11 bits);
``material_id`` as UINT (uint32); the temporal reference depth (``extras['depth_ref_temporal_m']``, when a
job sets ``reference_renders``) as the FLOAT channel ``extras.depth_ref_temporal_m``, checked on write and
read (an (H, W) float array, finite, >= 0). Intrinsics, pose, timestamp and meta go into the
``glaresim.frame`` header attribute (canonical JSON).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import secrets
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.errors import DatasetError
from glaresim.frame import Frame, Intrinsics, Labels
from glaresim.labels import TEMPORAL_REFERENCE_KEY

__all__ = [
    "DATASET_FILE",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "FRAME_CHANNELS",
    "MANIFEST_FILE",
    "SHARDS_DIR",
    "TMP_MARKER",
    "FrameRecord",
    "atomic_write_bytes",
    "atomic_write_with",
    "canonical_json",
    "check_temporal_reference",
    "file_sha256",
    "frame_id_for",
    "is_tmp_name",
    "jsonable",
    "planned_frame_indices",
    "read_dataset_json",
    "read_frame_exr",
    "read_manifest",
    "slugify",
    "write_frame_exr",
    "write_manifest",
]

FORMAT_NAME = "glaresim-dataset"
"""Value of ``dataset.json["format"]``."""
FORMAT_VERSION = 1
"""Version of this layout; readers refuse datasets with a newer version."""
DATASET_FILE = "dataset.json"
"""Dataset-level file: format, version, job config and shard plan."""
SHARDS_DIR = "shards"
"""Folder holding one sub-folder per shard."""
MANIFEST_FILE = "manifest.jsonl"
"""Per-shard manifest: one JSON object per line, one line per complete frame."""
TMP_MARKER = ".tmp-"
"""Temporary files are named ``.<final name>.tmp-<random>``; a rerun deletes them."""

FRAME_CHANNELS: dict[str, str] = {
    "depth_m": "FLOAT",
    "depth_gt_m": "FLOAT",
    "ir_left": "HALF|UINT",
    "ir_right": "HALF|UINT",
    "rgb.R": "HALF",
    "rgb.G": "HALF",
    "rgb.B": "HALF",
    "labels.hole": "HALF",
    "labels.spike": "HALF",
    "labels.reliability_binary": "HALF",
    "labels.reliability_soft": "HALF",
    "normals_cam.X": "HALF",
    "normals_cam.Y": "HALF",
    "normals_cam.Z": "HALF",
    "material_id": "UINT",
}
"""EXR channel name -> pixel type. Optional parts (RGB, IR, GT, labels, extras) are absent when the frame
lacks them. IR is HALF when uint8 (exact), UINT when uint16. Further extras go to ``extras.<name>[.<c>]``
as FLOAT (float arrays) or UINT (non-negative integer/bool arrays)."""

_FRAME_HEADER = "glaresim.frame"
_RGB = ("R", "G", "B")
_XYZ = ("X", "Y", "Z")
_SLUG_BAD = re.compile(r"[^A-Za-z0-9_.-]+")


def slugify(text: str) -> str:
    """A file-name-safe form of a scene name or spec path stem (``[A-Za-z0-9_.-]``)."""
    stem = Path(text).stem if ("/" in text or text.endswith((".yaml", ".yml", ".json"))) else text
    slug = _SLUG_BAD.sub("-", stem).strip("-.")
    return slug or "scene"


def frame_id_for(spec_slug: str, seed: int, frame_index: int) -> str:
    """Frame id (also the EXR file stem): ``<spec slug>_s<seed>_<frame index, 6 digits>``."""
    return f"{spec_slug}_s{seed}_{frame_index:06d}"


def planned_frame_indices(start: int, stop: int, step: int = 1, burst: int = 1) -> tuple[int, ...]:
    """Trajectory pose indices of one shard plan entry: ``burst`` consecutive poses at each of start,
    start + step, ... < stop (burst <= step, so bursts never overlap), ascending."""
    return tuple(i + b for i in range(start, stop, step) for b in range(burst))


def jsonable(value: Any) -> Any:
    """A JSON-serialisable copy of configs and metadata: dataclasses -> dicts (with ``__type__``), tuples ->
    lists, numpy scalars/arrays -> Python numbers/lists, Paths -> strings.

    A dataclass field declared with ``metadata={"jsonable_omit_default": True}`` is left out while it holds
    its default, so adding an option that changes nothing at its default keeps every existing config hash
    (and dataset folder) valid. One whose default has since changed names its old default instead,
    ``metadata={"jsonable_omit_value": old}``: left out while it holds that value, so a config of the older
    revision keeps the hash it had, and the new default is always written out."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {"__type__": f"{type(value).__module__}.{type(value).__qualname__}"}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if f.metadata.get("jsonable_omit_default") and f.default is not dataclasses.MISSING and v == f.default:
                continue
            if "jsonable_omit_value" in f.metadata and v == f.metadata["jsonable_omit_value"]:
                continue
            out[f.name] = jsonable(v)
        return out
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


def canonical_json(value: Any) -> str:
    """Deterministic compact JSON (sorted keys, no spaces) of ``jsonable(value)``."""
    return json.dumps(jsonable(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def file_sha256(path: Path) -> tuple[str, int]:
    """(sha256 hex digest, size in bytes) of a file."""
    digest = hashlib.sha256()
    size = 0
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
            size += len(block)
    return digest.hexdigest(), size


def is_tmp_name(name: str) -> bool:
    """True for the temporary names ``atomic_write_with`` uses."""
    return name.startswith(".") and TMP_MARKER in name


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):  # some file systems (and Windows) cannot fsync a directory
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write_with(path: Path, write: Callable[[Path], None]) -> None:
    """Write ``path`` atomically: ``write(tmp)`` fills a temporary file beside it, which is fsynced and
    renamed over ``path`` (os.replace); the folder is fsynced after. On error the temporary file is removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}{TMP_MARKER}{secrets.token_hex(4)}")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _fsync_dir(path.parent)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """``atomic_write_with`` for a bytes payload."""
    atomic_write_with(path, lambda tmp: tmp.write_bytes(data))


# --------------------------------------------------------------------------------------------------- EXR


def _header_frame_json(frame: Frame, extras_spec: Mapping[str, Any], ir_dtype: str | None) -> str:
    intr = frame.intrinsics
    return canonical_json({
        "format_version": FORMAT_VERSION,
        "intrinsics": {"fx_px": intr.fx_px, "fy_px": intr.fy_px, "cx_px": intr.cx_px, "cy_px": intr.cy_px,
                       "width": intr.width, "height": intr.height},
        "T_world_from_camera": frame.T_world_from_camera,
        "timestamp_s": float(frame.timestamp_s),
        "meta": dict(frame.meta),
        "ir_dtype": ir_dtype,
        "extras": extras_spec,
    })


def _uint_channel(name: str, value: np.ndarray, path: Path) -> np.ndarray:
    if value.dtype.kind == "b":
        return value.astype(np.uint32)
    if value.dtype.kind not in "iu":
        msg = f"extras[{name!r}] has dtype {value.dtype}; only float, integer and bool extras can be stored"
        raise DatasetError(msg, path=path, key=name)
    if value.size and (value.min() < 0 or value.max() > np.iinfo(np.uint32).max):
        msg = f"extras[{name!r}] has values outside [0, 2**32): cannot be stored as an EXR UINT channel"
        raise DatasetError(msg, path=path, key=name)
    return value.astype(np.uint32)


def check_temporal_reference(value: np.ndarray, shape: tuple[int, ...], path: Path,
                             frame_id: str | None = None) -> None:
    """Raise DatasetError (naming the file) unless ``value`` is a usable temporal reference depth: an (H, W)
    float array of the depth's shape, finite, >= 0 (metres, 0 = unknown)."""
    key = TEMPORAL_REFERENCE_KEY
    value = np.asarray(value)
    if value.dtype.kind != "f" or value.shape != tuple(shape):
        msg = (f"extras[{key!r}] must be a float (H, W) = {tuple(shape)} depth map, got {value.dtype} "
               f"{value.shape}")
        raise DatasetError(msg, path=path, key=key, frame=frame_id)
    finite = np.isfinite(value)
    if not finite.all() or (value[finite] < 0).any():
        bad = int((~finite).sum() + (value[finite] < 0).sum())
        msg = f"extras[{key!r}] has {bad} NaN, inf or negative pixels (the reference is metres, 0 = unknown)"
        raise DatasetError(msg, path=path, key=key, frame=frame_id)


def frame_channels(frame: Frame, path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any], str | None]:
    """The EXR channels of ``frame`` (name -> (H, W) float16/float32/uint32 array), the extras spec for the
    header, and the IR dtype name. ``path`` only names the file in errors."""
    ch: dict[str, np.ndarray] = {"depth_m": np.ascontiguousarray(frame.depth_m, dtype=np.float32)}
    if frame.depth_gt_m is not None:
        ch["depth_gt_m"] = np.ascontiguousarray(frame.depth_gt_m, dtype=np.float32)
    ir_dtype = None
    for name in ("ir_left", "ir_right"):
        ir = getattr(frame, name)
        if ir is None:
            continue
        ir_dtype = ir.dtype.name
        ch[name] = ir.astype(np.float16) if ir.dtype == np.uint8 else ir.astype(np.uint32)
    if frame.rgb is not None:
        rgb01 = frame.rgb.astype(np.float32) / np.float32(255.0)
        for c, letter in enumerate(_RGB):
            ch[f"rgb.{letter}"] = rgb01[..., c].astype(np.float16)
    if frame.labels is not None:
        lab = frame.labels
        ch["labels.hole"] = lab.hole.astype(np.float16)
        ch["labels.spike"] = lab.spike.astype(np.float16)
        ch["labels.reliability_binary"] = lab.reliability_binary.astype(np.float16)
        ch["labels.reliability_soft"] = lab.reliability_soft.astype(np.float16)
    extras_spec: dict[str, Any] = {}
    if TEMPORAL_REFERENCE_KEY in frame.extras:
        check_temporal_reference(frame.extras[TEMPORAL_REFERENCE_KEY], frame.shape, path,
                                 frame.meta.get("frame_id"))
    for name in sorted(frame.extras):
        value = np.asarray(frame.extras[name])
        if name == "normals_cam" and value.ndim == 3 and value.shape[2] == 3:
            for c, letter in enumerate(_XYZ):
                ch[f"normals_cam.{letter}"] = value[..., c].astype(np.float16)
            extras_spec[name] = {"dtype": value.dtype.name, "channels": 3, "layer": "normals_cam"}
            continue
        if name == "material_id" and value.ndim == 2:
            ch["material_id"] = _uint_channel(name, value, path)
            extras_spec[name] = {"dtype": value.dtype.name, "channels": 0, "layer": "material_id"}
            continue
        if _SLUG_BAD.search(name) or value.ndim not in (2, 3):
            msg = f"extras[{name!r}] cannot be stored: name must match [A-Za-z0-9_.-], array (H, W) or (H, W, C)"
            raise DatasetError(msg, path=path, key=name)
        planes = [value] if value.ndim == 2 else [value[..., c] for c in range(value.shape[2])]
        conv = (lambda a: a.astype(np.float32)) if value.dtype.kind == "f" else (
            lambda a, n=name: _uint_channel(n, a, path))
        for c, plane in enumerate(planes):
            key = f"extras.{name}" if value.ndim == 2 else f"extras.{name}.{c}"
            ch[key] = conv(plane)
        extras_spec[name] = {"dtype": value.dtype.name, "channels": 0 if value.ndim == 2 else value.shape[2],
                             "layer": f"extras.{name}"}
    return ch, extras_spec, ir_dtype


def write_frame_exr(path: Path, frame: Frame) -> None:
    """Write ``frame`` to ``path`` as one deterministic multi-channel OpenEXR file (not atomic by itself:
    call it through ``atomic_write_with``)."""
    import OpenEXR

    ch, extras_spec, ir_dtype = frame_channels(frame, Path(path))
    header = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        _FRAME_HEADER: _header_frame_json(frame, extras_spec, ir_dtype),
    }
    channels = {name: np.ascontiguousarray(ch[name]) for name in sorted(ch)}
    try:
        OpenEXR.File(header, channels).write(str(path))
    except Exception as err:  # OpenEXR raises RuntimeError/ValueError/TypeError without the file name
        msg = f"could not write the frame EXR: {err}"
        raise DatasetError(msg, path=path) from err


def _channel(channels: Mapping[str, Any], name: str, path: Path, frame_id: str | None) -> np.ndarray:
    try:
        return np.asarray(channels[name].pixels)
    except KeyError:
        msg = f"EXR channel {name!r} is missing"
        raise DatasetError(msg, path=path, key=name, frame=frame_id) from None


def read_frame_exr(path: Path, frame_id: str | None = None) -> Frame:
    """Read a frame EXR written by ``write_frame_exr`` back into a ``Frame``.

    Raises:
        DatasetError: naming the file (and frame) when it cannot be decoded, lacks a channel or has a bad
            ``glaresim.frame`` header.
    """
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        msg = "frame file is missing"
        raise DatasetError(msg, path=path, frame=frame_id)
    try:
        exr = OpenEXR.File(str(path), separate_channels=True)
        header = exr.header()
        channels = exr.channels()
    except Exception as err:  # OpenEXR's errors are RuntimeError/ValueError with C-level text
        msg = f"corrupt or truncated OpenEXR file: {err}"
        raise DatasetError(msg, path=path, frame=frame_id) from err
    raw = header.get(_FRAME_HEADER)
    try:
        info = json.loads(raw)
        intr = Intrinsics(**info["intrinsics"])
        pose = np.asarray(info["T_world_from_camera"], dtype=np.float64)
        timestamp_s = float(info["timestamp_s"])
        meta = dict(info["meta"])
        extras_spec = dict(info["extras"])
        version = int(info["format_version"])
    except (TypeError, ValueError, KeyError) as err:
        msg = f"header attribute {_FRAME_HEADER!r} is missing or malformed ({err})"
        raise DatasetError(msg, path=path, key=_FRAME_HEADER, frame=frame_id) from err
    if version > FORMAT_VERSION:
        msg = f"frame format version {version} is newer than this glaresim reads ({FORMAT_VERSION})"
        raise DatasetError(msg, path=path, frame=frame_id)

    def get(name: str) -> np.ndarray:
        return _channel(channels, name, path, frame_id)

    depth_m = get("depth_m").astype(np.float32)
    depth_gt_m = get("depth_gt_m").astype(np.float32) if "depth_gt_m" in channels else None
    ir = {}
    for name in ("ir_left", "ir_right"):
        if name in channels:
            ir[name] = np.rint(get(name).astype(np.float32)).astype(info.get("ir_dtype") or "uint8")
    rgb = None
    if "rgb.R" in channels:
        rgb01 = np.stack([get(f"rgb.{c}").astype(np.float32) for c in _RGB], axis=-1)
        rgb = np.rint(rgb01 * 255.0).clip(0, 255).astype(np.uint8)
    labels = None
    if "labels.hole" in channels:
        labels = Labels(
            hole=get("labels.hole") > 0.5,
            spike=get("labels.spike") > 0.5,
            reliability_binary=get("labels.reliability_binary").astype(np.float32),
            reliability_soft=get("labels.reliability_soft").astype(np.float32),
        )
    extras: dict[str, np.ndarray] = {}
    for name, spec in sorted(extras_spec.items()):
        layer, n, dtype = spec["layer"], int(spec["channels"]), spec["dtype"]
        if n == 0:
            plane = get(layer)
            extras[name] = plane.astype(dtype)
        else:
            names = [f"{layer}.{c}" for c in (_XYZ if layer == "normals_cam" else range(n))]
            extras[name] = np.stack([get(k) for k in names], axis=-1).astype(dtype)
    if TEMPORAL_REFERENCE_KEY in extras:
        check_temporal_reference(extras[TEMPORAL_REFERENCE_KEY], depth_m.shape, path, frame_id)
    try:
        return Frame(depth_m=depth_m, intrinsics=intr, T_world_from_camera=pose, timestamp_s=timestamp_s,
                     rgb=rgb, ir_left=ir.get("ir_left"), ir_right=ir.get("ir_right"), depth_gt_m=depth_gt_m,
                     labels=labels, extras=extras, meta=meta)
    except ValueError as err:
        msg = f"frame contents are inconsistent: {err}"
        raise DatasetError(msg, path=path, frame=frame_id) from err


# ---------------------------------------------------------------------------------------------- manifest


@dataclass(frozen=True)
class FrameRecord:
    """One manifest line: where a frame's file is, its checksum, and its provenance."""

    frame_id: str
    """``<spec slug>_s<seed>_<frame index>``; also the EXR file stem."""
    shard_id: str
    """Shard folder name under ``shards/``."""
    frame_index: int
    """Index of the frame in its scene's trajectory."""
    file: str
    """EXR file name inside the shard folder."""
    sha256: str
    """Hex sha256 of the EXR file."""
    bytes: int
    """Size of the EXR file in bytes."""
    spec: str
    """Scene spec as given to the job (shipped name or path)."""
    spec_hash: str
    """sha256 of the scene spec's canonical content."""
    scene: str
    """Scene name."""
    glare_level: str | None
    """'L0', 'L1', 'L2' or None."""
    seed: int
    """Job seed: the scene build seed; the frame's randomness derives from SeedSequence([seed, frame_index])."""
    timestamp_s: float
    """Frame time, seconds."""
    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    intrinsics: dict[str, float]
    """fx_px, fy_px, cx_px, cy_px, width, height of the depth image."""
    T_world_from_camera: list[list[float]]
    """(4, 4) pose of the depth optical frame."""
    config_hash: str
    """sha256 of the canonical job config (emulator config + producer)."""
    emulator: str
    """Emulator (producer) name and version that made the frame."""
    glaresim_version: str
    """glaresim version that wrote the frame."""

    def to_json(self) -> str:
        """One canonical JSON line (no newline)."""
        return canonical_json(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, line: str, path: Path, lineno: int) -> FrameRecord:
        """Parse one manifest line; DatasetError names the manifest and line on failure."""
        try:
            data = json.loads(line)
            names = {f.name for f in dataclasses.fields(cls)}
            missing = sorted(names - set(data))
            if missing:
                msg = f"manifest line {lineno} lacks {', '.join(missing)}"
                raise DatasetError(msg, path=path)
            return cls(**{k: data[k] for k in names})
        except (json.JSONDecodeError, TypeError) as err:
            msg = f"manifest line {lineno} is not a valid frame record ({err})"
            raise DatasetError(msg, path=path) from err


def write_manifest(path: Path, records: Iterable[FrameRecord]) -> None:
    """Atomically write a shard manifest (records sorted by frame index: same frames, same bytes)."""
    lines = [r.to_json() for r in sorted(records, key=lambda r: r.frame_index)]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode() if lines else b"")


def read_manifest(path: Path) -> list[FrameRecord]:
    """Records of a shard manifest; [] if the file does not exist."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        msg = f"cannot read manifest ({err})"
        raise DatasetError(msg, path=path) from err
    return [FrameRecord.from_json(line, path, i + 1) for i, line in enumerate(text.splitlines()) if line.strip()]


def read_dataset_json(root: Path) -> dict[str, Any]:
    """Parse and check ``root/dataset.json`` (format name and version)."""
    path = Path(root) / DATASET_FILE
    if not path.is_file():
        msg = f"not a glaresim dataset: {DATASET_FILE} is missing"
        raise DatasetError(msg, path=path)
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        msg = f"cannot parse {DATASET_FILE} ({err})"
        raise DatasetError(msg, path=path) from err
    if not isinstance(info, dict) or info.get("format") != FORMAT_NAME:
        msg = f"'format' must be {FORMAT_NAME!r}, got {info.get('format') if isinstance(info, dict) else info!r}"
        raise DatasetError(msg, path=path, key="format")
    version = info.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        msg = f"format_version {version!r} is not one this glaresim reads (<= {FORMAT_VERSION})"
        raise DatasetError(msg, path=path, key="format_version")
    for key in ("shards", "config"):
        if key not in info:
            msg = f"{DATASET_FILE} lacks {key!r}"
            raise DatasetError(msg, path=path, key=key)
    return info
