"""Fit a few emulator knobs to a real recording's hole/spike statistics (``glaresim calibrate``).

The statistics are those of the sim-to-real report (``glaresim.sim2real.sensor.SensorAccumulator``):
per surface type, s = [HR, SR, median |D - D*| / D*]. The distance between a real recording and the
emulator on a scene is the weighted L2 norm

    dist = sqrt( sum_{surface} sum_k w_k (s_real,k - s_syn,k)^2 )

over the surface types both have (the specific ones, 'transparent' / 'mirror' / 'other', when they share
any; else 'all') and the statistics finite in both.

The search is coordinate descent over a few-point grid per knob (``Knob.values``, plus the start value):
each sweep tries every value of one knob with the others fixed and keeps the best, and stops after
``sweeps`` sweeps or when a sweep changes nothing, so it emulates at most
``sweeps * sum(len(values) + 1)`` configurations of ``frames`` tiny frames each. Every configuration is
emulated with the same seeds (common random numbers), so differences come from the knobs, not the noise.

Knobs are dotted names: ``projector.power``, ``ir.<IRSensorConfig field>``, ``preset.<Preset field>``
(the D4 matcher thresholds, e.g. ``preset.second_peak_thresh``), or a top-level ``EmulatorConfig``
field (``ambient_ir_radiance``). Note: with auto-exposure on (the D435 default) the IR image is scaled to
its brightest dots, so projector power only matters relative to the ambient IR (``ambient_ir_radiance``,
fixed during the fit): with no ambient IR it changes nothing.

The fitted config is written as JSON (``save_emulator_config``) that ``load_emulator_config`` turns back
into an ``EmulatorConfig``; a fitted matcher preset goes to a realsense-viewer style JSON file beside it,
which ``EmulatorConfig.preset`` names (``glaresim.stereo.load_preset`` reads it).
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glaresim.errors import ConfigError
from glaresim.frame import Frame

__all__ = [
    "DEFAULT_KNOBS",
    "PAPER_TABLE_IV",
    "STATISTICS",
    "CalibrationConfig",
    "CalibrationResult",
    "Knob",
    "apply_knobs",
    "calibrate",
    "calibrate_recordings",
    "calibrate_table_iv",
    "knob_value",
    "load_emulator_config",
    "save_emulator_config",
    "sensor_statistics",
    "statistics_distance",
    "table_iv_statistics",
]

STATISTICS = ("hole_rate", "spike_rate", "median_abs_rel_error")
"""The statistics compared, per surface type (s_k above)."""


@dataclass(frozen=True)
class Knob:
    """One emulator parameter the fit may change, and the values it tries."""

    name: str
    """Dotted name: 'projector.power', 'ir.read_noise_e', 'preset.second_peak_thresh', 'ambient_ir_radiance'..."""
    values: tuple[float, ...]
    """Candidate values (the start value is always tried too)."""

    def __post_init__(self) -> None:
        if not self.values or not all(math.isfinite(v) for v in self.values):
            msg = f"Knob {self.name!r} needs finite candidate values, got {self.values}"
            raise ConfigError(msg, key=self.name)


DEFAULT_KNOBS = (
    Knob("projector.power", (0.25, 0.5, 1.0, 2.0, 4.0)),
    Knob("ir.read_noise_e", (2.0, 4.0, 16.0, 64.0)),
    Knob("preset.second_peak_thresh", (100.0, 200.0, 325.0, 500.0, 700.0)),
)
"""Projector power (relative to the ambient IR), IR read noise (electrons) and the D4 second-peak test."""


@dataclass(frozen=True)
class CalibrationConfig:
    """How the fit runs."""

    knobs: tuple[Knob, ...] = DEFAULT_KNOBS
    """The knobs and their candidate values."""
    frames: int = 2
    """Emulated frames per configuration (seeds 0..frames-1 at the scene's first pose)."""
    width: int = 424
    """Emulated width, pixels (below ~424 the disparity step alone dominates the errors)."""
    height: int = 240
    """Emulated height, pixels."""
    spp: int = 4
    """IR samples per pixel."""
    ambient_ir_radiance: float = 0.01
    """Ambient IR of the emulated scene during the fit (fixed; projector power is relative to it)."""
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """w_k of HR, SR and median |e|/d in the distance."""
    sweeps: int = 2
    """Most coordinate-descent sweeps."""
    surfaces: tuple[str, ...] | None = None
    """Surface types to match; None = the specific ones both have, else 'all'."""

    def __post_init__(self) -> None:
        if self.frames < 1 or self.sweeps < 1 or not self.knobs:
            msg = "CalibrationConfig needs frames >= 1, sweeps >= 1 and at least one knob"
            raise ConfigError(msg, key="knobs")
        if len(self.weights) != len(STATISTICS) or any(w < 0 for w in self.weights):
            msg = f"CalibrationConfig.weights must be {len(STATISTICS)} non-negative numbers, got {self.weights}"
            raise ConfigError(msg, key="weights")
        names = [k.name for k in self.knobs]
        if len(set(names)) != len(names):
            msg = f"CalibrationConfig.knobs names repeat: {names}"
            raise ConfigError(msg, key="knobs")


@dataclass
class CalibrationResult:
    """What ``calibrate`` found."""

    config: Any
    """The fitted ``EmulatorConfig`` (its ``preset`` is a ``glaresim.stereo.Preset`` object)."""
    values_before: dict[str, float]
    """Knob values at the start."""
    values_after: dict[str, float]
    """Fitted knob values."""
    distance_before: float
    """Distance real vs emulator at the start."""
    distance_after: float
    """Distance after the fit (<= distance_before)."""
    real: dict[str, Any]
    """The real statistics by surface type."""
    synthetic_before: dict[str, Any]
    """Emulator statistics by surface type at the start."""
    synthetic_after: dict[str, Any]
    """Emulator statistics by surface type with the fitted knobs."""
    surfaces: list[str]
    """Surface types matched."""
    evaluations: list[dict[str, Any]] = field(default_factory=list)
    """Every configuration emulated: {'values', 'distance'} in search order."""

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable summary (without the config object)."""
        return {
            "values_before": self.values_before, "values_after": self.values_after,
            "distance_before": self.distance_before, "distance_after": self.distance_after,
            "surfaces": self.surfaces, "real": self.real, "synthetic_before": self.synthetic_before,
            "synthetic_after": self.synthetic_after, "evaluations": self.evaluations,
        }


# -- statistics -------------------------------------------------------------------------------------------
def sensor_statistics(frames: Sequence[Frame]) -> dict[str, dict[str, float]]:
    """The report's figures by surface type of labelled frames (``SensorAccumulator.result()['by_surface']``)."""
    from glaresim.sim2real.sensor import SensorAccumulator

    acc = SensorAccumulator()
    for f in frames:
        acc.add(f)
    return acc.result()["by_surface"]


def _matched_surfaces(real: Mapping[str, Any], synthetic: Mapping[str, Any],
                      surfaces: Sequence[str] | None) -> list[str]:
    if surfaces is not None:
        missing = [s for s in surfaces if s not in real or s not in synthetic]
        if missing:
            msg = (f"surface types {missing} are not in both the recording ({sorted(real)}) and the emulated "
                   f"scene ({sorted(synthetic)})")
            raise ConfigError(msg, key="surfaces")
        return list(surfaces)
    shared = sorted((set(real) & set(synthetic)) - {"all"})
    return shared or ["all"]


def statistics_distance(real: Mapping[str, Mapping[str, float]], synthetic: Mapping[str, Mapping[str, float]],
                        weights: Sequence[float] = (1.0, 1.0, 1.0),
                        surfaces: Sequence[str] | None = None) -> tuple[float, list[str]]:
    """Weighted L2 distance of [HR, SR, median |e|/d] over matched surface types (module docstring).

    Args:
        real, synthetic: {surface: {statistic: value}} (``sensor_statistics``).
    Returns:
        (distance, surfaces used). Statistics NaN in either side are left out.
    Raises:
        ConfigError: no statistic is finite on both sides.
    """
    used = _matched_surfaces(real, synthetic, surfaces)
    total, terms = 0.0, 0
    for surface in used:
        for key, w in zip(STATISTICS, weights, strict=True):
            a, b = float(real[surface][key]), float(synthetic[surface][key])
            if math.isfinite(a) and math.isfinite(b):
                total += w * (a - b) ** 2
                terms += 1
    if terms == 0:
        msg = f"no statistic is finite in both the recording and the emulator on surfaces {used}"
        raise ConfigError(msg, key="surfaces")
    return math.sqrt(total), used


# -- knobs ------------------------------------------------------------------------------------------------
def _get(obj: Any, parts: Sequence[str], name: str) -> Any:
    for p in parts:
        if not dataclasses.is_dataclass(obj) or p not in {f.name for f in dataclasses.fields(obj)}:
            msg = f"unknown emulator knob {name!r} (no field {p!r} in {type(obj).__name__})"
            raise ConfigError(msg, key=name)
        obj = getattr(obj, p)
    return obj


def _set(obj: Any, parts: Sequence[str], value: Any, name: str) -> Any:
    if not dataclasses.is_dataclass(obj) or parts[0] not in {f.name for f in dataclasses.fields(obj)}:
        msg = f"unknown emulator knob {name!r} (no field {parts[0]!r} in {type(obj).__name__})"
        raise ConfigError(msg, key=name)
    if len(parts) == 1:
        current = getattr(obj, parts[0])
        if isinstance(current, bool) or not isinstance(current, (int, float)):
            msg = f"emulator knob {name!r} is not a number (it is {type(current).__name__})"
            raise ConfigError(msg, key=name)
        new = round(value) if isinstance(current, int) else float(value)
    else:
        new = _set(getattr(obj, parts[0]), parts[1:], value, name)
    try:
        return dataclasses.replace(obj, **{parts[0]: new})
    except (ValueError, ConfigError) as err:
        msg = f"emulator knob {name!r} = {value}: {err}"
        raise ConfigError(msg, key=name) from err


def _preset_of(config: Any) -> Any:
    from glaresim.stereo import get_preset

    return get_preset(config.preset)


def knob_value(config: Any, name: str) -> float:
    """The value of knob ``name`` in an ``EmulatorConfig`` (``preset.*`` read from its preset)."""
    parts = name.split(".")
    if parts[0] == "preset":
        return float(_get(_preset_of(config), parts[1:], name))
    return float(_get(config, parts, name))


def apply_knobs(config: Any, values: Mapping[str, float]) -> Any:
    """``config`` with the knobs set; ``preset.*`` knobs turn ``config.preset`` into a ``Preset`` object."""
    preset = None
    for name, value in values.items():
        parts = name.split(".")
        if parts[0] == "preset":
            if len(parts) != 2:
                raise ConfigError(f"unknown emulator knob {name!r}", key=name)
            preset = _set(preset if preset is not None else _preset_of(config), parts[1:], value, name)
        else:
            config = _set(config, parts, value, name)
    if preset is not None:
        config = dataclasses.replace(config, preset=preset)
    return config


# -- the fit ----------------------------------------------------------------------------------------------
def calibrate(real: Mapping[str, Mapping[str, float]], scene: str, base_config: Any | None = None,
              config: CalibrationConfig = CalibrationConfig()) -> CalibrationResult:
    """Fit the knobs so the emulator's statistics on ``scene`` approach the real ones (module docstring).

    Args:
        real: the recording's statistics by surface type (``sensor_statistics``).
        scene: the emulated scene (``glaresim.emulate`` names: 'builtin:glass_pane', shipped names...).
        base_config: the starting ``EmulatorConfig`` (default: ``EmulatorConfig()`` with
            ``config.ambient_ir_radiance``), resized to ``config.width`` x ``config.height``.
    """
    from glaresim.render.emulator import EmulatorConfig, with_resolution
    from glaresim.sim2real.inputs import synthetic_frames

    if base_config is None:
        base_config = EmulatorConfig(ambient_ir_radiance=config.ambient_ir_radiance)
    base = dataclasses.replace(with_resolution(base_config, config.width, config.height), spp=config.spp,
                               render_rgb=False)
    start = {k.name: knob_value(base, k.name) for k in config.knobs}
    cache: dict[tuple[float, ...], tuple[float, dict[str, Any]]] = {}
    evaluations: list[dict[str, Any]] = []
    surfaces: list[str] = []

    def evaluate(values: Mapping[str, float]) -> float:
        key = tuple(float(values[k.name]) for k in config.knobs)
        if key not in cache:
            frames = synthetic_frames(scene, apply_knobs(base, values), config.frames)
            stats = sensor_statistics(frames)
            dist, used = statistics_distance(real, stats, config.weights, config.surfaces)
            surfaces[:] = used
            cache[key] = (dist, stats)
            evaluations.append({"values": dict(values), "distance": dist})
        return cache[key][0]

    current = dict(start)
    best = evaluate(current)
    for _ in range(config.sweeps):
        changed = False
        for knob in config.knobs:
            for v in sorted({*knob.values, current[knob.name]}):
                trial = {**current, knob.name: float(v)}
                d = evaluate(trial)
                if d < best - 1e-12:
                    best, current, changed = d, trial, True
        if not changed:
            break
    key0 = tuple(start[k.name] for k in config.knobs)
    key1 = tuple(current[k.name] for k in config.knobs)
    fitted = apply_knobs(dataclasses.replace(base_config, ambient_ir_radiance=base.ambient_ir_radiance), current)
    return CalibrationResult(
        config=fitted, values_before=start, values_after=current, distance_before=cache[key0][0],
        distance_after=cache[key1][0], real={k: dict(v) for k, v in real.items()},
        synthetic_before=cache[key0][1], synthetic_after=cache[key1][1], surfaces=list(surfaces),
        evaluations=evaluations,
    )


def calibrate_recordings(recordings: Sequence[str | Path], scene: str, out_dir: str | Path,
                         config: CalibrationConfig = CalibrationConfig(), base_config: Any | None = None,
                         subsample: int = 1) -> tuple[CalibrationResult, list[Path]]:
    """Fit the emulator to the pooled statistics of real recordings; write the results to ``out_dir``.

    Writes ``emulator_config.json`` (``load_emulator_config`` reads it), ``emulator_preset.json`` when a
    matcher threshold was fitted, and ``calibration.json`` (before/after values, distances, statistics,
    every configuration tried; strict JSON, null for figures without a denominator).
    """
    from glaresim.sim2real.inputs import load_recording
    from glaresim.sim2real.sensor import SensorAccumulator

    acc = SensorAccumulator()
    sources = []
    for path in recordings:
        frames, info = load_recording(path, subsample=subsample)
        for f in frames:
            acc.add(f)
        sources.append(info)
    result = calibrate(acc.result()["by_surface"], scene, base_config, config)
    return result, _write_report(result, out_dir, scene, config, {"recordings": sources})


PAPER_TABLE_IV = {
    "L0": {"hole_rate": 0.012, "spike_rate": 0.005},
    "L1": {"hole_rate": 0.185, "spike_rate": 0.094},
    "L2": {"hole_rate": 0.452, "spike_rate": 0.276},
}
"""The paper's Table IV baseline rows (real D435 under glare levels L0-L2): HR and SR as fractions. The
paper's SR is against its temporally filtered reference; the fit compares with the emulator's SR against
the exact depth D* (``sensor_statistics``), which counts repeatable sub-pixel errors too."""


def table_iv_statistics(level: str) -> dict[str, dict[str, float]]:
    """Table IV's figures of ``level`` ('L0', 'L1', 'L2') as real statistics ({'all': {HR, SR, NaN}})."""
    row = PAPER_TABLE_IV.get(level)
    if row is None:
        msg = f"Table IV has glare levels {', '.join(PAPER_TABLE_IV)}, got {level!r}"
        raise ConfigError(msg, key="table_iv")
    return {"all": {"hole_rate": row["hole_rate"], "spike_rate": row["spike_rate"], "median_abs_rel_error": math.nan}}


def calibrate_table_iv(level: str, out_dir: str | Path, config: CalibrationConfig = CalibrationConfig(),
                       base_config: Any | None = None, scene: str | None = None
                       ) -> tuple[CalibrationResult, list[Path]]:
    """Fit the emulator on ``scene`` (default the shipped ``corridor_<level>``) to the paper's Table IV row
    of ``level`` (HR and SR of all pixels); writes what :func:`calibrate_recordings` writes."""
    real = table_iv_statistics(level)
    scene = scene or f"corridor_{level}"
    result = calibrate(real, scene, base_config, config)
    return result, _write_report(result, out_dir, scene, config, {"table_iv": level, "recordings": []})


def _write_report(result: CalibrationResult, out_dir: str | Path, scene: str, config: CalibrationConfig,
                  source: Mapping[str, Any]) -> list[Path]:
    """``emulator_config.json`` (+ preset) and ``calibration.json`` in ``out_dir``."""
    from glaresim.jsonutil import json_ready

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = save_emulator_config(result.config, out / "emulator_config.json")
    summary = {"schema": "glaresim-calibrate-v1", "scene": scene, **source,
               "knobs": {k.name: list(k.values) for k in config.knobs}, "weights": list(config.weights),
               "frames": config.frames, "resolution": [config.width, config.height], "spp": config.spp,
               "ambient_ir_radiance": config.ambient_ir_radiance, "config_file": written[0].name,
               **result.to_json()}
    path = out / "calibration.json"
    path.write_text(json.dumps(json_ready(summary), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return [*written, path]


# -- EmulatorConfig as JSON -------------------------------------------------------------------------------
def _to_plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _to_plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def save_emulator_config(config: Any, path: str | Path) -> list[Path]:
    """Write an ``EmulatorConfig`` as JSON (every field, nested configs as objects).

    A ``Preset`` object in ``config.preset`` is written to ``<stem>_preset.json`` beside it
    (realsense-viewer keys, ``glaresim.stereo.JSON_KEYS``) and the config names that file (relative).
    Returns the files written (config first).
    """
    from glaresim.stereo import JSON_KEYS, Preset

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = _to_plain(dataclasses.replace(config, preset="default"))
    written = [path]
    if isinstance(config.preset, Preset):
        preset_path = path.with_name(f"{path.stem}_preset.json")
        params = {key: getattr(config.preset, name) for key, name in JSON_KEYS.items()}
        preset_path.write_text(json.dumps(params, indent=2, sort_keys=True) + "\n")
        data["preset"] = preset_path.name
        written.append(preset_path)
    else:
        data["preset"] = str(config.preset)
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return written


def _from_plain(cls: type, data: Any, path: Path, prefix: str) -> Any:
    if not isinstance(data, Mapping):
        msg = f"expected a JSON object for {cls.__name__}, got {type(data).__name__}"
        raise ConfigError(msg, path=path, key=prefix or None)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        msg = f"unknown {cls.__name__} field(s) {unknown}"
        raise ConfigError(msg, path=path, key=f"{prefix}{unknown[0]}")
    kwargs = {}
    for name, raw in data.items():
        kwargs[name] = _convert(hints[name], raw, path, f"{prefix}{name}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        msg = f"invalid {cls.__name__}: {err}"
        raise ConfigError(msg, path=path, key=prefix.rstrip(".") or None) from err


def _convert(hint: Any, raw: Any, path: Path, key: str) -> Any:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if raw is None:
            return None
        hint = args[0] if len(args) == 1 else hint
        origin = typing.get_origin(hint)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _from_plain(hint, raw, path, key + ".")
    if origin is tuple and isinstance(raw, list):
        return tuple(raw)
    return raw


def load_emulator_config(path: str | Path) -> Any:
    """Read an ``EmulatorConfig`` written by ``save_emulator_config`` (fields left out keep defaults).

    A relative ``preset`` file name is resolved against the config file's folder.

    Raises:
        ConfigError: with ``path`` (and ``key``) set when the file is unreadable, not JSON, or has an
            unknown or invalid field.
    """
    from glaresim.render.emulator import EmulatorConfig

    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"cannot read emulator config: {err}", path=path) from err
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"emulator config is not valid JSON: {err}", path=path) from err
    config = _from_plain(EmulatorConfig, data, path, "")
    preset = str(config.preset)
    if preset.lower().endswith(".json") and not Path(preset).is_absolute():
        config = dataclasses.replace(config, preset=str(path.parent / preset))
    return config
