"""DRM-Net weight files: safetensors (no pickle) with a config, provenance and a checksum in the header.

A weight file holds the model's float32 state dict and string metadata:

- ``format``: ``glaresim-drm-v1``;
- ``config``: ``DRMConfig.to_dict()`` as JSON (architecture and input normalisation);
- ``tensors_sha256``: SHA-256 over the tensors in key order (name, dtype, shape, bytes), checked on load,
  so a flipped byte in the data section is reported instead of silently changing the output;
- ``glaresim_version`` and ``info`` (JSON provenance: data, steps, metrics...);
- optionally ``refinement``: a fitted ``glaresim.drm.refine.NativeRefinement`` (JSON) that ``Reliability``
  applies after the network; written by ``set_refinement`` (``glaresim drm refine``) without touching the
  tensors, so ``tensors_sha256`` (and an exported ONNX graph) stay valid;
- optionally ``calibration``: a fitted ``glaresim.drm.calibrate.ReliabilityCalibration`` (JSON), the monotone
  map from the final R to P(reliable) that ``Reliability`` applies after the refinement; written by
  ``set_calibration`` (``glaresim drm calibrate``) the same way. It is fitted on R after the refinement, so
  ``set_refinement`` removes it (unless told to keep it).

Training checkpoints use the same container with more tensors (optimizer state) and metadata.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from glaresim.drm.calibrate import ReliabilityCalibration
from glaresim.drm.model import DRMConfig, DRMNet
from glaresim.drm.refine import NativeRefinement
from glaresim.errors import ModelError

__all__ = [
    "FORMAT",
    "WeightInfo",
    "check_state",
    "default_model_path",
    "file_sha256",
    "load_model",
    "read_tensors",
    "read_weight_file",
    "save_model",
    "set_calibration",
    "set_refinement",
    "state_sha256",
    "tensors_sha256",
    "write_tensors",
]

FORMAT = "glaresim-drm-v1"
"""Value of the ``format`` metadata key of a DRM weight file."""


@dataclass(frozen=True)
class WeightInfo:
    """What a weight file says about itself."""

    path: Path
    """The file."""
    config: DRMConfig
    """Architecture and input normalisation."""
    sha256: str
    """SHA-256 of the whole file (hex)."""
    glaresim_version: str
    """glaresim version that wrote it."""
    info: Mapping[str, Any] = field(default_factory=dict)
    """Provenance written by the trainer (JSON)."""
    refinement: NativeRefinement | None = None
    """Native-resolution refinement fitted for these weights (None: R is the network's alone)."""
    calibration: ReliabilityCalibration | None = None
    """Map from the final R to P(reliable) fitted for these weights and refinement (None: R as it is)."""


def default_model_path() -> Path:
    """The shipped weights: ``models/drm.safetensors`` (inside an installed wheel, else the checkout's; see
    ``glaresim.shipped``)."""
    from glaresim.shipped import shipped_dir

    return shipped_dir("models") / "drm.safetensors"


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def tensors_sha256(tensors: Mapping[str, torch.Tensor]) -> str:
    """SHA-256 (hex) over tensors in sorted key order: name, dtype, shape and raw bytes of each."""
    h = hashlib.sha256()
    for key in sorted(tensors):
        t = tensors[key].detach().cpu().contiguous()
        h.update(key.encode())
        h.update(str(t.dtype).encode())
        h.update(json.dumps(list(t.shape)).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def state_sha256(model: torch.nn.Module) -> str:
    """``tensors_sha256`` of a model's state dict (what a weight file's ``tensors_sha256`` holds)."""
    return tensors_sha256(model.state_dict())


def write_tensors(path: str | Path, tensors: Mapping[str, torch.Tensor], metadata: Mapping[str, str]) -> Path:
    """Write tensors + metadata (with ``tensors_sha256`` added) atomically: a crash never leaves half a file."""
    from safetensors.torch import save

    path = Path(path)
    tensors = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    meta = {**{k: str(v) for k, v in metadata.items()}, "tensors_sha256": tensors_sha256(tensors)}
    data = save(tensors, metadata=meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def read_tensors(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Read a safetensors file and verify its checksum; raises ModelError naming the file and the problem."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    path = Path(path)
    if not path.is_file():
        msg = "DRM weight file does not exist" if not path.exists() else "DRM weight path is not a file"
        raise ModelError(msg, path=path)
    raw = path.read_bytes()
    if len(raw) < 8:
        msg = f"not a safetensors file: only {len(raw)} bytes (truncated?)"
        raise ModelError(msg, path=path)
    header_len = int.from_bytes(raw[:8], "little")
    if header_len > len(raw) - 8:
        msg = f"truncated or not a safetensors file: header claims {header_len} bytes, file has {len(raw) - 8}"
        raise ModelError(msg, path=path)
    try:
        header = json.loads(raw[8:8 + header_len].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        msg = f"corrupt safetensors header (not valid JSON: {err})"
        raise ModelError(msg, path=path) from err
    metadata = header.get("__metadata__") if isinstance(header, dict) else None
    if not isinstance(metadata, dict):
        msg = "safetensors header has no metadata: not a glaresim weight file"
        raise ModelError(msg, path=path)
    try:
        tensors = load(raw)
    except (SafetensorError, ValueError, RuntimeError) as err:
        msg = f"corrupt safetensors file ({err})"
        raise ModelError(msg, path=path) from err
    expected = metadata.get("tensors_sha256")
    if expected is None:
        msg = "no tensors_sha256 in the metadata: not a glaresim weight file"
        raise ModelError(msg, path=path, key="tensors_sha256")
    if tensors_sha256(tensors) != expected:
        msg = "tensor data does not match its checksum (tensors_sha256): the file is corrupt"
        raise ModelError(msg, path=path, key="tensors_sha256")
    return tensors, {str(k): str(v) for k, v in metadata.items()}


def save_model(path: str | Path, model: DRMNet, info: Mapping[str, Any] | None = None,
               refinement: NativeRefinement | None = None,
               calibration: ReliabilityCalibration | None = None) -> Path:
    """Write ``model``'s weights, config, provenance ``info`` (JSON-serialisable) and an optional
    ``refinement`` and ``calibration`` to ``path``."""
    import glaresim

    state = dict(model.state_dict())
    meta = {
        "format": FORMAT,
        "config": json.dumps(model.config.to_dict(), sort_keys=True),
        "glaresim_version": glaresim.__version__,
        "info": json.dumps(dict(info or {}), sort_keys=True),
    }
    if refinement is not None:
        meta["refinement"] = json.dumps(refinement.to_dict(), sort_keys=True)
    if calibration is not None:
        meta["calibration"] = json.dumps(calibration.to_dict(), sort_keys=True)
    return write_tensors(path, state, meta)


def _set_metadata(path: str | Path, key: str, value: str | None, out_path: str | Path | None,
                  drop: tuple[str, ...] = ()) -> Path:
    """Set metadata ``key`` to ``value`` (None: remove it) of an intact DRM weight file, removing the keys in
    ``drop`` either way."""
    load_model(path)  # a DRM weight file, intact
    tensors, meta = read_tensors(path)
    meta = {k: v for k, v in meta.items() if k not in ("tensors_sha256", key, *drop)}
    if value is not None:
        meta[key] = value
    return write_tensors(out_path if out_path is not None else path, tensors, meta)


def set_refinement(path: str | Path, refinement: NativeRefinement | None,
                   out_path: str | Path | None = None, *, keep_calibration: bool = False) -> Path:
    """Store ``refinement`` (None: remove it) in the weight file ``path`` (or a copy at ``out_path``).

    Only the metadata changes: tensors, their checksum and the trainer's ``info`` are kept. A calibration
    in the file was fitted on R after the old refinement and is removed unless ``keep_calibration``.
    Raises ModelError as ``load_model`` does for a bad file.
    """
    value = None if refinement is None else json.dumps(refinement.to_dict(), sort_keys=True)
    return _set_metadata(path, "refinement", value, out_path, drop=() if keep_calibration else ("calibration",))


def set_calibration(path: str | Path, calibration: ReliabilityCalibration | None,
                    out_path: str | Path | None = None) -> Path:
    """Store ``calibration`` (None: remove it) in the weight file ``path`` (or a copy at ``out_path``).

    Only the metadata changes (as ``set_refinement``). Raises ModelError as ``load_model`` does for a bad file.
    """
    value = None if calibration is None else json.dumps(calibration.to_dict(), sort_keys=True)
    return _set_metadata(path, "calibration", value, out_path)



def read_weight_file(path: Path, default_path: Path, fmt: str, what: str,
                     train_hint: str) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """(tensors, metadata) of a weight file whose metadata ``format`` must be ``fmt``; ModelError naming the
    file where it is missing (with ``train_hint`` where it is the shipped ``default_path``), unreadable or of
    another format. ``what`` names the kind in messages ('DRM', 'glass-head')."""
    if not path.exists() and path == default_path:
        msg = f"no shipped {what} weights yet: train them with {train_hint}"
        raise ModelError(msg, path=path)
    tensors, meta = read_tensors(path)
    if meta.get("format") != fmt:
        msg = f"format is {meta.get('format')!r}, expected {fmt!r}: not a {what} weight file"
        raise ModelError(msg, path=path, key="format")
    return tensors, meta


def check_state(tensors: Mapping[str, torch.Tensor], expected: Mapping[str, torch.Tensor], net: str,
                path: Path) -> None:
    """ModelError naming ``path`` (and the tensor) unless ``tensors`` has exactly ``expected``'s keys, shapes
    and dtypes and only finite floats; ``net`` names the network in messages."""
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    if missing or unexpected:
        msg = f"weights do not fit {net}: missing {missing[:5]}, unexpected {unexpected[:5]}"
        raise ModelError(msg, path=path)
    for key, ref in expected.items():
        if tuple(tensors[key].shape) != tuple(ref.shape):
            msg = f"weights do not fit {net}: shape {tuple(tensors[key].shape)}, expected {tuple(ref.shape)}"
            raise ModelError(msg, path=path, key=key)
        if tensors[key].dtype != ref.dtype:
            msg = f"weights do not fit {net}: dtype {tensors[key].dtype}, expected {ref.dtype}"
            raise ModelError(msg, path=path, key=key)
        if ref.is_floating_point() and not bool(torch.isfinite(tensors[key]).all()):
            msg = "weights contain NaN or inf"
            raise ModelError(msg, path=path, key=key)

def load_model(path: str | Path | None = None) -> tuple[DRMNet, WeightInfo]:
    """Load a DRM weight file (``default_model_path()`` if None) into an eval-mode ``DRMNet``.

    Raises:
        ModelError: the file is missing, truncated, corrupt, not a DRM file, or does not fit the model.
    """
    path = Path(path) if path is not None else default_model_path()
    tensors, meta = read_weight_file(path, default_model_path(), FORMAT, "DRM",
                                     "`glaresim train DATASET --out models/drm.safetensors` or pass model_path")
    try:
        config = DRMConfig.from_dict(json.loads(meta["config"]))
        info = json.loads(meta.get("info", "{}"))
    except (KeyError, TypeError, ValueError) as err:
        msg = f"malformed model config in the metadata ({err!r})"
        raise ModelError(msg, path=path, key="config") from err
    refinement = None
    if "refinement" in meta:
        try:
            refinement = NativeRefinement.from_dict(json.loads(meta["refinement"]))
        except (KeyError, TypeError, ValueError) as err:
            msg = f"malformed native refinement in the metadata ({err!r})"
            raise ModelError(msg, path=path, key="refinement") from err
    calibration = None
    if "calibration" in meta:
        try:
            calibration = ReliabilityCalibration.from_dict(json.loads(meta["calibration"]))
        except (TypeError, ValueError) as err:  # json.JSONDecodeError is a ValueError
            msg = f"malformed reliability calibration in the metadata ({err})"
            raise ModelError(msg, path=path, key="calibration") from err
    model = DRMNet(config)
    check_state(tensors, model.state_dict(), "DRMNet", path)
    model.load_state_dict(tensors)
    model.eval()
    winfo = WeightInfo(
        path=path, config=config, sha256=file_sha256(path),
        glaresim_version=meta.get("glaresim_version", "unknown"), info=info, refinement=refinement,
        calibration=calibration,
    )
    return model, winfo


