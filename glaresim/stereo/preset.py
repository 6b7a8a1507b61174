"""D4 depth-engine presets: the advanced-mode parameters the matcher reads, and a realsense-viewer JSON loader.

A ``Preset`` holds the D4 settings in the ASIC's own register units (as realsense-viewer shows and saves
them); ``glaresim.stereo.matcher`` documents how each one is scaled to the emulator's cost. The two
built-in presets follow librealsense's advanced-mode tables (../shared/DESIGN.md "The D435 we emulate"):

- ``PRESETS["default"]``: the advanced-mode defaults (DefaultPreset_D435.json).
- ``PRESETS["high_accuracy"]``: the High Accuracy DepthControl values (scoreThreshA 4, scoreThreshB 2893,
  deepSeaMedianThreshold 796, deepSeaSecondPeakThreshold 647, deepSeaNeighborThreshold 108,
  lrAgreeThreshold 10, textureDifferenceThreshold 1722 with textureCountThreshold 0, Robbins-Monro
  +2/-25) on the default cost and
  penalties (lambdaCensus 26, lambdaAD 800, K1 60, K2 342), as librealsense's built-in preset table has it.
  Loading ``HighResHighAccuracyPreset.json`` instead gives that file's own cost/penalty values
  (lambdaCensus 6, lambdaAD 751, K1 155, K2 190), which differ from the built-in table.

JSON keys (``param-*`` and ``aux-param-*``, values strings or numbers) map to fields as listed in
``JSON_KEYS``. Keys that are understood but not emulated (colour controls, RAU support vectors, RSM, edge
taus, exposure/laser controls; ``KNOWN_UNEMULATED_KEYS``) and keys nobody knows are kept verbatim in
``Preset.extra``; the latter are also listed in ``Preset.unknown_keys`` so a caller can report them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glaresim.errors import ConfigError

__all__ = [
    "JSON_KEYS",
    "KNOWN_UNEMULATED_KEYS",
    "MAX_PENALTY_ASIC",
    "PRESETS",
    "Preset",
    "get_preset",
    "load_preset",
    "preset_from_mapping",
]


@dataclass(frozen=True)
class Preset:
    """D4 matcher and DepthControl settings, in the ASIC's register units (realsense-viewer's numbers).

    Cost-unit thresholds (score, second peak, neighbour, median, Robbins-Monro steps, K1/K2) are in ASIC
    cost units; ``glaresim.stereo.matcher.ASIC_PENALTY_UNIT`` / ``ASIC_SCORE_UNIT`` convert them to the
    emulator's cost.
    """

    name: str = "default"
    """Where the preset came from: a built-in name or the JSON file's stem."""
    lambda_census: float = 26.0
    """STHdad lambdaCensus (param-lambdacensus): robust scale of the census Hamming term, bits."""
    lambda_ad: float = 800.0
    """STHdad lambdaAD (param-lambdaad): robust scale of the absolute-difference term, 10-bit grey levels."""
    census_width: int = 9
    """STCensusRadius uDiameter (param-censususize): census window width in pixels (odd, 1..9)."""
    census_height: int = 9
    """STCensusRadius vDiameter (param-censusvsize): census window height in pixels (odd, 1..9)."""
    penalty_k1: float = 60.0
    """STSloPenaltyControl sloK1Penalty (param-scanlinep1): SGM penalty P1 for a 1-disparity step, ASIC units."""
    penalty_k2: float = 342.0
    """STSloPenaltyControl sloK2Penalty (param-scanlinep2): SGM penalty P2 for a larger jump, ASIC units."""
    score_thresh_a: float = 1.0
    """DepthControl scoreThreshA (param-minscorethresha): reject when the best score is below this."""
    score_thresh_b: float = 2047.0
    """DepthControl scoreThreshB (param-maxscorethreshb): reject when the best score is above this."""
    second_peak_thresh: float = 325.0
    """deepSeaSecondPeakThreshold (param-secondpeakdelta): the best score must beat every other local
    minimum of the score curve (farther than 1 px from the winner) by at least this much."""
    neighbor_thresh: float = 7.0
    """deepSeaNeighborThreshold (param-neighborthresh): the two neighbours of the best disparity must rise
    above it by at least this much together (curvature S(d-1) + S(d+1) - 2 S(d))."""
    median_thresh: float = 500.0
    """deepSeaMedianThreshold (param-medianthreshold): the best score must lie this far below the
    Robbins-Monro running median of the pixel's scores."""
    median_plus_increment: float = 10.0
    """DepthControl plusIncrement (param-robbinsmonroincrement): Robbins-Monro step up, ASIC units."""
    median_minus_decrement: float = 10.0
    """DepthControl minusDecrement (param-robbinsmonrodecrement): Robbins-Monro step down, ASIC units."""
    lr_agree_thresh: float = 24.0
    """lrAgreeThreshold (param-leftrightthreshold): max |left - right| disparity, 1/32 px units."""
    texture_difference_thresh: float = 0.0
    """textureDifferenceThreshold (param-texturedifferencethresh): a census-window pixel counts as texture
    when it differs from the centre by more than this (``matcher.TEXTURE_UNITS_PER_10BIT`` per 10-bit
    grey level)."""
    texture_count_thresh: float = 0.0
    """textureCountThreshold (param-texturecountthresh): reject pixels with fewer texture pixels than this
    in their census window (0 = off, whatever texture_difference_thresh says)."""
    disparity_shift: int = 0
    """STDepthTableControl disparityShift (aux-param-disparityshift): the window covers
    [shift, shift + num_disparities - 1] px."""
    depth_clamp_min: int = 0
    """STDepthTableControl depthClampMin (aux-param-depthclampmin), depth units (see depth_units_um)."""
    depth_clamp_max: int = 65536
    """STDepthTableControl depthClampMax (aux-param-depthclampmax), depth units."""
    depth_units_um: int = 1000
    """STDepthTableControl depthUnits (param-zunits): micrometres per depth unit (1000 = 1 mm)."""
    extra: dict[str, Any] = field(default_factory=dict, hash=False)
    """Every JSON key not mapped to a field, with its value as read (understood-but-unemulated and unknown)."""
    unknown_keys: tuple[str, ...] = ()
    """The keys of ``extra`` that are not in ``KNOWN_UNEMULATED_KEYS``: report them to the user."""

    def __post_init__(self) -> None:
        for name in ("census_width", "census_height"):
            value = getattr(self, name)
            if value < 1 or value > 9 or value % 2 == 0:
                msg = f"Preset.{name} must be odd and in 1..9, got {value}"
                raise ConfigError(msg, key=name)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _NONNEGATIVE and (not math.isfinite(value) or value < 0):
                msg = f"Preset.{f.name} must be finite and >= 0, got {value}"
                raise ConfigError(msg, key=f.name)
        if self.lambda_census <= 0 or self.lambda_ad <= 0:
            msg = f"Preset lambdas must be > 0, got {self.lambda_census}, {self.lambda_ad}"
            raise ConfigError(msg, key="lambda_census" if self.lambda_census <= 0 else "lambda_ad")
        if max(self.penalty_k1, self.penalty_k2) > MAX_PENALTY_ASIC:
            msg = f"Preset penalties must be <= {MAX_PENALTY_ASIC}, got {self.penalty_k1}, {self.penalty_k2}"
            raise ConfigError(msg, key="penalty_k1" if self.penalty_k1 > MAX_PENALTY_ASIC else "penalty_k2")
        if self.depth_units_um <= 0:
            msg = f"Preset.depth_units_um must be > 0, got {self.depth_units_um}"
            raise ConfigError(msg, key="depth_units_um")

    @property
    def depth_clamp_m(self) -> tuple[float, float]:
        """(min, max) of the depth clamp in metres (depthClampMin/Max times depth_units_um)."""
        unit_m = self.depth_units_um * 1e-6
        return self.depth_clamp_min * unit_m, self.depth_clamp_max * unit_m


MAX_PENALTY_ASIC = 16383
"""Largest K1/K2 the emulator accepts (its int16 SGM paths; shipped presets use <= 507)."""

_NONNEGATIVE = {
    "penalty_k1",
    "penalty_k2",
    "score_thresh_a",
    "score_thresh_b",
    "second_peak_thresh",
    "neighbor_thresh",
    "median_thresh",
    "median_plus_increment",
    "median_minus_decrement",
    "lr_agree_thresh",
    "texture_difference_thresh",
    "texture_count_thresh",
    "disparity_shift",
    "depth_clamp_min",
    "depth_clamp_max",
}

JSON_KEYS: dict[str, str] = {
    "param-lambdacensus": "lambda_census",
    "param-lambdaad": "lambda_ad",
    "param-censususize": "census_width",
    "param-censusvsize": "census_height",
    "param-scanlinep1": "penalty_k1",
    "param-scanlinep2": "penalty_k2",
    "param-minscorethresha": "score_thresh_a",
    "param-maxscorethreshb": "score_thresh_b",
    "param-secondpeakdelta": "second_peak_thresh",
    "param-neighborthresh": "neighbor_thresh",
    "param-medianthreshold": "median_thresh",
    "param-robbinsmonroincrement": "median_plus_increment",
    "param-robbinsmonrodecrement": "median_minus_decrement",
    "param-leftrightthreshold": "lr_agree_thresh",
    "param-texturedifferencethresh": "texture_difference_thresh",
    "param-texturecountthresh": "texture_count_thresh",
    "aux-param-disparityshift": "disparity_shift",
    "aux-param-depthclampmin": "depth_clamp_min",
    "aux-param-depthclampmax": "depth_clamp_max",
    "param-zunits": "depth_units_um",
}
"""realsense-viewer JSON key -> Preset field."""

_INT_FIELDS = {"census_width", "census_height", "disparity_shift", "depth_clamp_min", "depth_clamp_max",
               "depth_units_um"}

KNOWN_UNEMULATED_KEYS: frozenset[str] = frozenset(
    {
        # STColorControl: colour-image guidance (a D435 has mono IR: nothing to emulate).
        "param-disableraucolor",
        "param-disablesadcolor",
        "param-disablesadnormalize",
        "param-disablesloleftcolor",
        "param-disableslorightcolor",
        # STRauSupportVectorControl and STRauColorThresholdsControl: region growing.
        "param-raumine",
        "param-rauminn",
        "param-rauminnssum",
        "param-raumins",
        "param-rauminw",
        "param-rauminwesum",
        "param-regionshrinku",
        "param-regionshrinkv",
        "param-regioncolorthresholdr",
        "param-regioncolorthresholdg",
        "param-regioncolorthresholdb",
        "param-regionspatialthresholdu",
        "param-regionspatialthresholdv",
        # STRsm: remove small segments.
        "param-usersm",
        "param-rsmdiffthreshold",
        "param-rsmrauslodiffthreshold",
        "param-rsmremovethreshold",
        # STSloColorThresholdsControl and the edge-modified penalties of STSloPenaltyControl.
        "param-scanlineedgetaur",
        "param-scanlineedgetaug",
        "param-scanlineedgetaub",
        "param-scanlinep1onediscon",
        "param-scanlinep1twodiscon",
        "param-scanlinep2onediscon",
        "param-scanlinep2twodiscon",
        # STColorCorrection (RGB-to-IR weights), STAEControl and device controls.
        *(f"aux-param-colorcorrection{i}" for i in range(1, 13)),
        "aux-param-autoexposure-setpoint",
        "controls-laserstate",
        "controls-laserpower",
        "controls-autoexposure-auto",
        "controls-autoexposure-manual",
        "controls-depth-gain",
    }
)
"""realsense-viewer keys that are understood but not emulated; kept in Preset.extra, not reported."""


def _parse_number(raw: Any, key: str, path: str | Path | None, *, integer: bool) -> float | int:
    """A JSON value (number or numeric string) as a finite number; ``ConfigError`` naming ``key`` if not."""
    if isinstance(raw, bool):
        msg = f"expected a number, got the boolean {raw!r}"
        raise ConfigError(msg, path=path, key=key)
    if isinstance(raw, (int, float)):
        value = float(raw)
    elif isinstance(raw, str):
        try:
            value = float(raw.strip())
        except ValueError as err:
            msg = f"expected a number, got {raw!r}"
            raise ConfigError(msg, path=path, key=key) from err
    else:
        msg = f"expected a number, got {type(raw).__name__} {raw!r}"
        raise ConfigError(msg, path=path, key=key)
    if not math.isfinite(value):
        msg = f"expected a finite number, got {raw!r}"
        raise ConfigError(msg, path=path, key=key)
    if integer:
        if value != round(value):
            msg = f"expected an integer, got {raw!r}"
            raise ConfigError(msg, path=path, key=key)
        return round(value)
    return value


def preset_from_mapping(
    params: Mapping[str, Any], *, name: str = "custom", base: Preset | None = None, path: str | Path | None = None
) -> Preset:
    """A ``Preset`` from realsense-viewer key/value pairs, on top of ``base`` (default: the default preset).

    Args:
        params: ``{"param-lambdaad": "800", ...}``; values are numbers or numeric strings.
        name: the preset's name.
        base: values for the keys ``params`` does not set (default ``PRESETS["default"]``).
        path: the file the pairs came from, for error messages.

    Raises:
        ConfigError: with ``key`` set, when a mapped value is not a number or out of range.
    """
    base = PRESETS["default"] if base is None else base
    values: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    for key, raw in params.items():
        field_name = JSON_KEYS.get(key.lower()) if isinstance(key, str) else None
        if field_name is None:
            extra[str(key)] = raw
            continue
        number = _parse_number(raw, key, path, integer=field_name in _INT_FIELDS)
        try:
            dataclasses.replace(base, **{field_name: number})
        except ValueError as err:
            raise ConfigError(f"invalid value {raw!r}: {getattr(err, 'msg', err)}", path=path, key=key) from err
        values[field_name] = number
    unknown = tuple(sorted(k for k in extra if k.lower() not in KNOWN_UNEMULATED_KEYS))
    try:
        return dataclasses.replace(base, name=name, extra=extra, unknown_keys=unknown, **values)
    except ValueError as err:
        raise ConfigError(f"inconsistent preset: {getattr(err, 'msg', err)}", path=path) from err


def load_preset(path: str | Path) -> Preset:
    """Read a realsense-viewer advanced-mode preset JSON file.

    Accepts the flat layout (``{"param-lambdaad": "800", ...}``) and the newer one with the pairs under
    ``"parameters"``. Keys the file leaves out take the default preset's values.

    Raises:
        ConfigError: with ``path`` set when the file cannot be read or is not a JSON object, and ``key`` set
            when a value is malformed.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read preset file: {err}", path=path) from err
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        msg = f"not valid JSON at line {err.lineno} column {err.colno}: {err.msg}"
        raise ConfigError(msg, path=path) from err
    if isinstance(data, dict) and isinstance(data.get("parameters"), dict):
        data = data["parameters"]
    if not isinstance(data, dict):
        msg = f"a preset file must hold a JSON object of key/value pairs, got {type(data).__name__}"
        raise ConfigError(msg, path=path)
    return preset_from_mapping(data, name=path.stem, path=path)


_DEFAULT = Preset()

PRESETS: dict[str, Preset] = {
    "default": _DEFAULT,
    "high_accuracy": dataclasses.replace(
        _DEFAULT,
        name="high_accuracy",
        score_thresh_a=4.0,
        score_thresh_b=2893.0,
        median_thresh=796.0,
        median_plus_increment=2.0,
        median_minus_decrement=25.0,
        second_peak_thresh=647.0,
        neighbor_thresh=108.0,
        lr_agree_thresh=10.0,
        texture_difference_thresh=1722.0,
        texture_count_thresh=0.0,
    ),
}
"""Built-in presets by name."""


def get_preset(name_or_path: str | Path | Preset) -> Preset:
    """A built-in preset by name (``"default"``, ``"high_accuracy"``), a JSON file by path, or a Preset as is.

    Raises:
        ConfigError: for a name that is neither built in nor an existing file.
    """
    if isinstance(name_or_path, Preset):
        return name_or_path
    key = str(name_or_path).strip().lower().replace("-", "_").replace(" ", "_")
    if key in PRESETS:
        return PRESETS[key]
    path = Path(name_or_path)
    if path.suffix.lower() == ".json" or path.exists():
        if not path.is_file():
            raise ConfigError("preset file does not exist", path=path)
        return load_preset(path)
    msg = f"unknown preset {str(name_or_path)!r}; built-in presets: {', '.join(sorted(PRESETS))}, or a JSON path"
    raise ConfigError(msg, key=str(name_or_path))
