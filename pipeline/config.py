"""The reproduction's settings: one frozen dataclass, presets as data, overrides from a JSON/YAML file.

Sizes (sequences, frames, resolutions, nav trials) are configurable because this evaluation runs on a
2-core CPU: the ``full`` preset keeps the paper's N >= 20 sequences per glare level at a reduced
resolution; ``quick`` and ``tiny`` shrink everything for smoke runs and tests.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glaresim.config import CostmapConfig
from glaresim.costmap import BACKENDS, METHODS, PAPER_METHOD
from glaresim.errors import ConfigError
from pipeline.scenarios import SCENARIO_KINDS

__all__ = ["EVAL_SEED_BASE", "GLASS_GAP_SEED_BASE", "GLASS_HEAD", "GLASS_ORACLE", "GLASS_SOURCES", "METHOD_LABELS",
           "METHOD_ORDER", "NAV_CONTROLS", "PRESETS", "TRAINING_SEEDS", "NavControl", "ReproConfig", "load_config"]

EVAL_SEED_BASE = 10000
"""First scene seed of the held-out evaluation scenes. Training data is rendered with seeds 0..999
(``TRAINING_SEEDS``); sequence k of every level uses scene seed EVAL_SEED_BASE + k, disjoint from those."""

TRAINING_SEEDS = range(0, 1000)
"""Scene seeds reserved for DRM training data; evaluation seeds must not fall in this range."""

METHOD_ORDER = tuple(m for m, cls in METHODS.items() if not cls.needs_glass)
"""Methods in table order: glaresim.costmap.METHODS' names when this module was imported, less the methods that
need a glass source ('drm-glass'): without ``ReproConfig.glass`` the reproduction has none, so they are left out and
its configs and cache keys stay as they were; with it they join right after 'drm' (``ReproConfig.methods_run``)."""

GLASS_METHODS = tuple(m for m, cls in METHODS.items() if cls.needs_glass)
"""The methods that need a glass source ('drm-glass'): run only when ``ReproConfig.glass`` names one."""

GLASS_ORACLE = "gt"
"""``ReproConfig.glass`` for the oracle source (glaresim.costmap.glass_from_ground_truth)."""
GLASS_HEAD = "head"
"""``ReproConfig.glass`` for the shipped glass head (models/glass.safetensors)."""
GLASS_SOURCES = (GLASS_ORACLE, GLASS_HEAD)
"""Named glass sources of ``ReproConfig.glass`` besides a weight-file path: 'gt' = the oracle
(``glaresim.costmap.glass_from_ground_truth``: material_id 4 at the exact depth), 'head' = the shipped glass head
models/glass.safetensors (``glaresim.drm.glass.default_glass_path``)."""
_RGB_DIRECT_MODES = ("path", "lamp_pass")
"""``ReproConfig.rgb_direct`` values besides None: ``glaresim.render.colour_isp.DIRECT_MODES`` (spelt out so the
config loads without the render package; tests/test_pipeline_glass.py keeps them equal)."""

GLASS_GAP_SEED_BASE = 20000
"""First scene seed of the extra glass_gap scenarios (``ReproConfig.glass_gap_scenarios``): apart from the
trials' seeds EVAL_SEED_BASE + k (k < 10000) and from the training seeds 0..999, so they are new scenarios."""


@dataclass(frozen=True)
class NavControl:
    """A costmap the closed-loop trials drive besides the methods, without rendering (an entry of NAV_CONTROLS)."""

    label: str
    """Table label."""
    costmap: Callable[[Any], Any]
    """The scenario's ``glaresim.grid.GroundTruthMap`` -> a glaresim.nav CostmapLike (``update`` + ``costs``)."""


def _empty_costmap(gt: Any) -> Any:
    from glaresim.nav import EmptyCostmap

    return EmptyCostmap()


def _ground_truth_costmap(gt: Any) -> Any:
    from glaresim.nav import StaticCostmap

    return StaticCostmap(gt.costs, gt.grid)


NAV_CONTROLS: dict[str, NavControl] = {
    "none": NavControl("Control: empty map", _empty_costmap),
    "gt": NavControl("Oracle: ground-truth map", _ground_truth_costmap),
}
"""Costmaps the closed-loop trials drive besides the methods, without rendering: 'none' marks nothing
(glaresim.nav.EmptyCostmap: a control that must collide) and 'gt' is the ground truth's inflated map
(glaresim.nav.StaticCostmap: an oracle that shows the scenario can be solved)."""


class _Labels(Mapping[str, str]):
    """Table labels read from the registries: each method's ``label``, then the nav controls'."""

    def __getitem__(self, name: str) -> str:
        if name in NAV_CONTROLS:
            return NAV_CONTROLS[name].label
        return METHODS[name].label

    def __iter__(self) -> Iterator[str]:
        yield from METHODS
        yield from NAV_CONTROLS

    def __len__(self) -> int:
        return len(METHODS) + len(NAV_CONTROLS)


METHOD_LABELS: Mapping[str, str] = _Labels()
"""Table labels of the methods and nav controls (a live view of glaresim.costmap.METHODS and NAV_CONTROLS)."""


@dataclass(frozen=True)
class ReproConfig:
    """Everything the reproduction run depends on (the stage hashes are computed from these fields)."""

    levels: tuple[str, ...] = ("L0", "L1", "L2")
    """Glare levels to evaluate; level L uses the shipped spec ``corridor_<L>``."""
    sequences_per_level: int = 20
    """Held-out sequences (scene seeds) per level for the sensor and costmap tables (paper: N >= 20)."""
    frames_per_sequence: int = 10
    """Frames fused per sequence; the map after the last frame is scored (10 frames at 424x240 and 16 spp
    take ~3 s each on a 2-core machine: the full run's 600 frames ~30 minutes)."""
    pose_stride: int = 6
    """Trajectory poses between consecutive frames of a sequence (the trajectory is at 30 fps and
    0.5 m/s, so 6 = 0.1 m and 0.2 s between frames; 10 frames span 0.9 m)."""
    width: int = 424
    """Render width of the sequences, pixels (848 on the D435; the shipped DRM-Net's training frames are
    424x240: the same size keeps the evaluation in its domain)."""
    height: int = 240
    """Render height of the sequences, pixels."""
    spp: int = 16
    """Samples per pixel of the path-traced light of the sequence renders (the emulator's default at 424x240;
    the projector's dots are deterministic)."""
    preset: str = "default"
    """D4 matcher preset of every render: a name in glaresim.stereo.PRESETS or a preset JSON path (e.g. one
    tuned for the reduced resolution)."""
    methods: tuple[str, ...] = METHOD_ORDER
    """Costmap methods to run (names from glaresim.costmap.METHODS)."""
    reliability: str = "drm"
    """Reliability source of 'drm': 'drm' (DRM-Net weights, ``model_path`` or the shipped file) or
    'oracle' (R = the frame's soft target R* from the exact depth: an upper bound, for development)."""
    model_path: str | None = None
    """DRM weight file; None = the shipped models/drm.safetensors."""
    costmap_stride: int = 1
    """Pixel stride of the costmap projection (1 at reduced resolutions: every pixel counts)."""
    nav_trials_per_level: int = 20
    """Closed-loop scenarios per level (pipeline.scenarios: held-out corridor seed EVAL_SEED_BASE + k with an
    obstacle in the way), each driven by every nav method: the paper's N >= 20 runs per setting (Table II). The
    kinds cycle with the seed (``kinds[seed % len(kinds)]``), so a multiple of ``len(nav_scenario_kinds)``
    balances them: 20 = 5 each of box, pillar, glass_gap and narrowing (issue 43; 10 before it)."""
    nav_methods: tuple[str, ...] = METHOD_ORDER + tuple(NAV_CONTROLS)
    """Methods driven in the closed-loop trials (names from glaresim.costmap.METHODS and NAV_CONTROLS)."""
    nav_levels: tuple[str, ...] | None = None
    """Glare levels of the closed-loop trials, a subset of ``levels``; None = all of ``levels``."""
    nav_scenario_kinds: tuple[str, ...] = SCENARIO_KINDS
    """Obstacle kinds the scenario seeds cycle through (pipeline.scenarios.SCENARIO_KINDS)."""
    nav_width: int = 424
    """Render width of the closed-loop frames, pixels (the sequences' size: DRM-Net's training domain)."""
    nav_height: int = 240
    """Render height of the closed-loop frames, pixels."""
    nav_spp: int = 4
    """Samples per pixel of the closed-loop renders."""
    nav_goal_distance_m: float = 5.0
    """Distance from start to goal along the corridor, metres (the goal must lie inside the 12 m map)."""
    nav_start_x_m: float = 1.5
    """Start position along the corridor, metres from its start wall."""
    nav_control_dt_s: float = 0.4
    """Control and sensing period of the robot, seconds (one render and one costmap update per step).
    The D435 runs at 30 Hz; at 2.5 Hz eq. (1)'s lambda = 0.85 acts over 12x more time per frame (an
    obstacle needs 8 frames, 3.2 s, to reach T_on), which the trial set-up tolerates because the camera
    sees ~5 m ahead."""
    nav_time_limit_s: float = 40.0
    """A trial that has not reached the goal by then fails (timeout)."""
    nav_picture_tile_px: int = 200
    """Side of one tile of a scenario's picture (nav/<level>_s<seed>.png: a row per method, a column per
    moment), pixels."""
    nav_picture_columns: int = 5
    """Moments (columns) in a scenario's picture."""
    runtime_width: int = 848
    """Resolution of the runtime measurement (Table VII analog: the D435's 848x480)."""
    runtime_height: int = 480
    """Height of the runtime measurement frame."""
    runtime_spp: int = 1
    """Samples per pixel of the runtime frame (only its depth statistics matter for the timing)."""
    runtime_repeats: int = 10
    """Timed repetitions of each runtime measurement (the median is reported)."""
    seed_base: int = EVAL_SEED_BASE
    """First held-out scene seed (see EVAL_SEED_BASE)."""
    workers: int = 0
    """Render processes: 0 = in this process, N = a pool of N (glaresim.jobs)."""
    glass: str | None = field(default=None, metadata={"omit_default": True})
    """Glass source of the methods that need one ('drm-glass', issue 42): None = none, those methods are left out
    (as before the field existed); 'gt' = the oracle (material_id 4 at the exact depth; emulated frames only);
    'head' = models/glass.safetensors; else a glass-head weight file path (.safetensors). When set, 'drm-glass'
    joins ``methods`` and ``nav_methods`` right after 'drm' and its cache keys hold the source ('gt' or the
    weight file's sha256). Left out of ``to_dict`` at None."""
    rgb_direct: str | None = field(default=None, metadata={"omit_default": True})
    """The colour camera's linear image in every render of the run (``glaresim render --rgb-direct``,
    ``ColourCameraConfig.direct``): None = the emulator's default ('path'); 'lamp_pass' = the deterministic lamp
    pass, whose solid glass lets the lamps' light through, the colour the glass heads trained on the v6 sets
    were trained on (models/card-notes.md: a head shown the other colour model finds fewer panes). Part of the
    render and trial cache keys when set; left out of ``to_dict`` at None."""
    nav_allow_unknown: bool = field(default=True, metadata={"omit_default": True})
    """Planner treatment of unknown cells in the closed-loop trials (Nav2's ``allow_unknown``): True = A* plans
    through cells no frame has seen, at the cost of free cells (as every trial before the field existed); False =
    they are impassable, as lethal ones (``glaresim.nav.NavConfig.allow_unknown``); the emergency stop and the
    collision test do not depend on it. Left out of ``to_dict`` and of the trials' cache keys at True."""
    glass_gap_scenarios: tuple[tuple[str, int], ...] | None = field(default=None, metadata={"omit_default": True})
    """Extra closed-loop scenarios of kind 'glass_gap' per level, besides the ``nav_trials_per_level`` ones: a
    mapping {level: count} (in JSON ``{"L1": 10, "L2": 10}``; stored as ((level, count), ...) in ``levels``'
    order). Level L's extras use scene seeds GLASS_GAP_SEED_BASE + k in turn; a seed whose placement fails
    (SceneError) is skipped and said so in results.json (``meta.glass_gap_skipped``). Every method of
    ``nav_methods`` drives them; they count in the level's figures and in ``meta.nav_by_kind``. None = none
    (left out of ``to_dict``: configs before the field read back equal)."""
    description: str | None = field(default=None, metadata={"omit_default": True})
    """What a config file is for and what it costs (free text; no stage depends on it, so it is in no cache key);
    recorded in results.json's ``meta.config`` and the results' README. Left out of ``to_dict`` at None."""
    map: str = field(default="grid", metadata={"omit_default": True})
    """Map backend every costmap of the run is fused into (``CostmapConfig.backend``: 'grid', the 2-D occupancy
    grid, or 'tsdf', the nvblox-style TSDF and its 2-D slice); every method runs through it unchanged. Left out
    of ``to_dict`` and of every cache key at 'grid', so the grid's recorded configs and cached stages stay
    valid; results.json says which map made it (``meta.map``)."""

    extra_maps: tuple[str, ...] = field(default=(), metadata={"omit_default": True})
    """Map backends besides ``map`` that the same run also evaluates (issue 43: ``("tsdf",)`` beside the grid): for
    each, the map-level figures of every method of ``methods`` over the same sequence renders (the renders do not
    depend on the backend: they are rendered once) and the closed loop driven by ``extra_map_nav_methods``, under a
    top-level results.json key named by the backend (``tsdf.<level>.<method>.FOR``, ...), with their own caches
    (``<cache>/<backend>/costmap``, ``<cache>/<backend>/nav``). Left out of ``to_dict`` at ()."""
    extra_map_nav_methods: tuple[str, ...] = field(default=("naive", "gating", PAPER_METHOD),
                                                   metadata={"omit_default": True})
    """Methods driven in the closed loop on each of ``extra_maps`` (names from glaresim.costmap.METHODS and
    NAV_CONTROLS), plus 'drm-glass' after 'drm' when ``glass`` is set (as ``nav_methods``); () = map tables only.
    Left out of ``to_dict`` at its default."""
    table4_sequences: int = field(default=20, metadata={"omit_default": True})
    """Held-out sequences per level of the Table IV stage (issue 43's ruling: the paper's 848x480, the pixels within
    the mark range outside the left band, SR against the temporal reference); scene seeds ``seed_base + k``, as
    the costmap sequences but rendered apart at ``table4_width`` x ``table4_height``. 0 = no Table IV stage (the
    costmap sequences' whole-frame figures stay in the table, as before). Left out of ``to_dict`` at 20."""
    table4_frames: int = field(default=4, metadata={"omit_default": True})
    """Frames per Table IV sequence (trajectory poses ``pose_stride`` apart, as the costmap sequences). At 848x480,
    4 spp, 5 reference renders and the RGB camera a frame took 5.7 s on the loaded 2-core machine (2026-12-25), so
    the default's 20 x 3 x 4 = 240 frames are ~25 minutes. Left out of ``to_dict`` at 4."""
    table4_width: int = field(default=848, metadata={"omit_default": True})
    """Render width of the Table IV frames, pixels (the D435's and the paper's 848). Left out of ``to_dict`` at 848."""
    table4_height: int = field(default=480, metadata={"omit_default": True})
    """Render height of the Table IV frames, pixels. Left out of ``to_dict`` at 480."""
    table4_spp: int = field(default=4, metadata={"omit_default": True})
    """Samples per pixel of the Table IV renders. Left out of ``to_dict`` at 4."""
    table4_reference_renders: int = field(default=5, metadata={"omit_default": True})
    """Renders of each Table IV frame's temporally filtered reference (paper Fig. 2a, eqs. (2)-(3):
    ``EmulatorConfig.reference_renders``, ``extras['depth_ref_temporal_m']``: the per-pixel median, 0 where fewer
    than half are valid). Left out of ``to_dict`` at 5."""
    table4_range_m: float = field(default=5.0, metadata={"omit_default": True})
    """Table IV's pixels: reference depth within this range (the costmap's 5 m mark range,
    ``CostmapConfig.mark_range_m``). Left out of ``to_dict`` at 5.0."""

    def __post_init__(self) -> None:
        self._check_glass()
        for name in ("sequences_per_level", "frames_per_sequence", "pose_stride", "width", "height", "spp",
                     "costmap_stride", "nav_width", "nav_height", "nav_spp", "runtime_width", "runtime_height",
                     "runtime_spp", "runtime_repeats", "nav_picture_tile_px", "nav_picture_columns"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)!r}", key=name)
        for name in ("table4_frames", "table4_width", "table4_height", "table4_spp", "table4_reference_renders"):
            if isinstance(getattr(self, name), bool) or int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)!r}", key=name)
        if self.table4_sequences < 0:
            raise ConfigError(f"table4_sequences must be >= 0, got {self.table4_sequences!r}", key="table4_sequences")
        if not self.table4_range_m > 0:
            raise ConfigError(f"table4_range_m must be > 0, got {self.table4_range_m!r}", key="table4_range_m")
        bad_maps = [m for m in self.extra_maps if m not in BACKENDS or m == self.map]
        if bad_maps or len(set(self.extra_maps)) != len(self.extra_maps):
            raise ConfigError(f"extra_maps must name backends of {', '.join(BACKENDS)} other than map {self.map!r}, "
                              f"once each, got {list(self.extra_maps)}", key="extra_maps")
        if self.nav_trials_per_level < 0 or self.workers < 0:
            raise ConfigError("nav_trials_per_level and workers must be >= 0", key="nav_trials_per_level")
        for key, known in (("methods", tuple(METHODS)), ("nav_methods", (*METHODS, *NAV_CONTROLS)),
                           ("extra_map_nav_methods", (*METHODS, *NAV_CONTROLS))):
            bad = [m for m in getattr(self, key) if m not in known]
            if bad:
                raise ConfigError(f"unknown method(s) {bad}; choose from {', '.join(known)}", key=key)
        bad_kinds = [k for k in self.nav_scenario_kinds if k not in SCENARIO_KINDS]
        if bad_kinds or not self.nav_scenario_kinds:
            raise ConfigError(f"nav_scenario_kinds must be a non-empty subset of {', '.join(SCENARIO_KINDS)}, got "
                              f"{list(self.nav_scenario_kinds)}", key="nav_scenario_kinds")
        bad_levels = [lv for lv in self.levels if lv not in ("L0", "L1", "L2")]
        if bad_levels or not self.levels:
            raise ConfigError(f"levels must be a non-empty subset of L0, L1, L2, got {list(self.levels)}",
                              key="levels")
        bad_nav = [lv for lv in (self.nav_levels or ()) if lv not in self.levels]
        if bad_nav or self.nav_levels == ():
            raise ConfigError(f"nav_levels must be a non-empty subset of levels {list(self.levels)}, got "
                              f"{list(self.nav_levels)}", key="nav_levels")
        if self.map not in BACKENDS:
            raise ConfigError(f"unknown map backend {self.map!r}; choose from {', '.join(BACKENDS)}", key="map")
        if self.reliability not in ("drm", "oracle"):
            raise ConfigError(f"reliability must be 'drm' or 'oracle', got {self.reliability!r}", key="reliability")
        if self.seed_base in TRAINING_SEEDS or self.seed_base + self.sequences_per_level - 1 in TRAINING_SEEDS:
            raise ConfigError(f"seed_base {self.seed_base} overlaps the training seeds 0..999", key="seed_base")
        if not 2.0 <= self.nav_goal_distance_m <= 5.5:
            raise ConfigError("nav_goal_distance_m must be in [2, 5.5] m (room to see and pass the scenario's "
                              "obstacle; the goal must stay inside the robot's 12 m local map), got "
                              f"{self.nav_goal_distance_m}", key="nav_goal_distance_m")

    def _check_glass(self) -> None:
        """Validate ``glass`` and ``glass_gap_scenarios`` (the latter normalised to ((level, count), ...))."""
        if self.glass is not None:
            g = self.glass
            if not isinstance(g, str) or not (g in GLASS_SOURCES or g.endswith(".safetensors")):
                raise ConfigError(f"unknown glass source {g!r}; choose {', '.join(map(repr, GLASS_SOURCES))} or a "
                                  "glass-head weight file (.safetensors)", key="glass")
        named = [m for m in (*self.methods, *self.nav_methods, *self.extra_map_nav_methods) if m in GLASS_METHODS]
        if named and self.glass is None:
            raise ConfigError(f"method(s) {sorted(set(named))} need a glass source: set glass to 'gt' (the oracle), "
                              "'head' (models/glass.safetensors) or a glass-head weight file", key="glass")
        if self.rgb_direct is not None and self.rgb_direct not in _RGB_DIRECT_MODES:
            raise ConfigError(f"rgb_direct must be one of {list(_RGB_DIRECT_MODES)} or null, got {self.rgb_direct!r}",
                              key="rgb_direct")
        if not isinstance(self.nav_allow_unknown, bool):
            raise ConfigError(f"nav_allow_unknown must be true or false, got {self.nav_allow_unknown!r}",
                              key="nav_allow_unknown")
        extra = self.glass_gap_scenarios
        if extra is None:
            return
        pairs = list(extra.items()) if isinstance(extra, Mapping) else [tuple(p) for p in extra]
        bad = [p for p in pairs if len(p) != 2 or p[0] not in self.levels or isinstance(p[1], bool)
               or not isinstance(p[1], int) or p[1] < 0]
        if bad or len({p[0] for p in pairs}) != len(pairs):
            raise ConfigError(f"glass_gap_scenarios must map levels of {list(self.levels)} to counts >= 0, once "
                              f"each, got {extra!r}", key="glass_gap_scenarios")
        order = {lv: k for k, lv in enumerate(self.levels)}
        object.__setattr__(self, "glass_gap_scenarios", tuple(sorted(pairs, key=lambda p: order[p[0]])))

    def with_glass(self, methods: tuple[str, ...]) -> tuple[str, ...]:
        """``methods`` with GLASS_METHODS right after 'drm' (else after the last method that is no nav control)
        when ``glass`` names a source and ``methods`` names none of them; unchanged otherwise."""
        if self.glass is None or any(m in GLASS_METHODS for m in methods):
            return tuple(methods)
        at = [k for k, m in enumerate(methods) if m == PAPER_METHOD] or [k for k, m in enumerate(methods)
                                                                 if m not in NAV_CONTROLS]
        k = at[-1] + 1 if at else 0
        return (*methods[:k], *GLASS_METHODS, *methods[k:])

    @property
    def methods_run(self) -> tuple[str, ...]:
        """The costmap methods the fuse stage runs: ``methods``, plus 'drm-glass' after 'drm' when ``glass`` is set."""
        return self.with_glass(self.methods)

    @property
    def nav_methods_run(self) -> tuple[str, ...]:
        """The methods the closed-loop trials drive: ``nav_methods``, plus 'drm-glass' after 'drm' when ``glass``
        is set."""
        return self.with_glass(self.nav_methods)

    def on_map(self, backend: str) -> ReproConfig:
        """This config on the map backend ``backend`` of ``extra_maps``: ``map`` = it, no extra maps, and the closed
        loop driven by ``extra_map_nav_methods`` (the sequences, renders and scenarios are the same)."""
        return dataclasses.replace(self, map=backend, extra_maps=(), nav_methods=self.extra_map_nav_methods)

    @property
    def glass_gap_counts(self) -> dict[str, int]:
        """{level: extra glass_gap scenarios} of the levels the trials run at (``glass_gap_scenarios``)."""
        return {lv: n for lv, n in (self.glass_gap_scenarios or ()) if lv in self.nav_levels_run}

    @property
    def nav_levels_run(self) -> tuple[str, ...]:
        """The levels the closed-loop trials run at (``nav_levels``, or every level), in ``levels``' order."""
        return tuple(lv for lv in self.levels if self.nav_levels is None or lv in self.nav_levels)

    def spec_of(self, level: str) -> str:
        """The shipped scene spec of a glare level."""
        return f"corridor_{level}"

    def costmap_config(self) -> CostmapConfig:
        """The ``CostmapConfig`` every map of the run uses: the defaults (paper Tables II / III) on ``map``."""
        return CostmapConfig(backend=self.map)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the fields (tuples as lists); a field marked ``omit_default`` (``map``) is left out
        at its default, so a config recorded before the field existed reads back equal."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata.get("omit_default") and v == f.default:
                continue
            if f.name == "glass_gap_scenarios":
                v = dict(v)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


PRESETS: dict[str, ReproConfig] = {
    "full": ReproConfig(),
    "quick": ReproConfig(sequences_per_level=3, frames_per_sequence=8, width=128, height=72, spp=4,
                         nav_trials_per_level=2, nav_width=80, nav_height=48, nav_goal_distance_m=3.0,
                         nav_time_limit_s=30.0, runtime_width=424, runtime_height=240, runtime_repeats=5,
                         table4_sequences=2, table4_frames=2, table4_width=424, table4_height=240,
                         table4_reference_renders=3),
    "tiny": ReproConfig(sequences_per_level=2, frames_per_sequence=2, width=48, height=32, spp=1,
                        methods=("naive", "gating", "drm"), nav_trials_per_level=1,
                        nav_methods=("naive", "drm", "none", "gt"), nav_width=32, nav_height=24, nav_spp=1,
                        nav_goal_distance_m=2.0, nav_control_dt_s=0.5, nav_time_limit_s=6.0,
                        nav_picture_tile_px=64, nav_picture_columns=4, runtime_width=64, runtime_height=40,
                        runtime_repeats=2, table4_sequences=1, table4_frames=2, table4_width=64, table4_height=40,
                        table4_spp=1, table4_reference_renders=2),
}
"""Named configurations: 'full' (the committed run), 'quick' (minutes on 2 cores), 'tiny' (the test)."""


def load_config(preset: str = "full", path: str | Path | None = None, **overrides: Any) -> ReproConfig:
    """A preset, then the fields in a JSON or YAML file, then keyword overrides (None values ignored).

    Raises:
        ConfigError: unknown preset, unreadable file, unknown field or a bad value (naming the file).
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}", key="preset")
    values: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text()
            if p.suffix in (".yaml", ".yml"):
                import yaml

                data = yaml.safe_load(text)
            else:
                data = json.loads(text)
        except (OSError, ValueError) as err:
            raise ConfigError(f"cannot read the reproduction config ({err})", path=p) from err
        if not isinstance(data, dict):
            raise ConfigError("the reproduction config must be a mapping of field names to values", path=p)
        values.update(data)
    values.update({k: v for k, v in overrides.items() if v is not None})
    names = {f.name: f for f in dataclasses.fields(ReproConfig)}
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ConfigError(f"unknown field(s) {unknown}; known: {', '.join(sorted(names))}",
                          path=path, key=unknown[0])
    fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    if isinstance(fixed.get("glass_gap_scenarios"), dict):
        fixed["glass_gap_scenarios"] = tuple(fixed["glass_gap_scenarios"].items())
    try:
        return dataclasses.replace(PRESETS[preset], **fixed)
    except ConfigError as err:  # a field's own check: keep its key, add the file
        raise ConfigError(err.msg, path=path, key=err.key) from err
    except (TypeError, ValueError) as err:
        raise ConfigError(f"bad reproduction config value ({err})", path=path) from err
