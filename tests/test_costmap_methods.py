"""The method registry and the map-backend seam (issue 44 items 1-2).

A toy method registered in a few lines runs through ``fuse_frames``, ``glaresim fuse --method`` and a
pipeline config with no other edit; outside the registry no code compares a string with a method (or
nav control) name; backends and cost layers plug into ``Fuser``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from glaresim.config import CostmapConfig
from glaresim.costmap import (
    BACKENDS,
    METHODS,
    DepthMethod,
    Fuser,
    LocalCostmap,
    MapBackend,
    fuse_frames,
    merge_max,
    register_method,
    unregister_method,
)
from glaresim.costmap.synthetic import corridor_frames
from glaresim.errors import ConfigError
from glaresim.frame import Intrinsics
from glaresim.grid import UNKNOWN
from glaresim.sources import scene_ground_truth

ROOT = Path(__file__).resolve().parents[1]
INTR = Intrinsics.from_hfov(160, 96, 89.2)


class Halves(DepthMethod):
    """The toy: every weight 0.5."""

    name, label = "toy", "Every weight 0.5"

    def prepare(self, frame, previous):
        return frame.depth_m, np.full(frame.shape, 0.5, np.float32)


@pytest.fixture
def toy():
    register_method(Halves)
    yield Halves
    unregister_method("toy")


@pytest.fixture(scope="module")
def corridor():
    frames = corridor_frames(8, INTR, seed=0)
    return frames, scene_ground_truth(frames)


def test_toy_method_through_fuse_frames(toy, corridor):
    frames, gt = corridor
    # 0.5 > tau_R = 0.3: under the 'gate' rule a pixel past the gate has w = 1, so the map is naive fusion's
    cfg = CostmapConfig(tau_r=0.3, update_rule="gate")
    got, naive = fuse_frames(frames, "toy", cfg, gt=gt), fuse_frames(frames, "naive", cfg, gt=gt)
    assert got.method == "toy"
    assert naive.occupied.any() and naive.known.any()
    for name in ("costs", "prob", "known", "occupied"):
        np.testing.assert_array_equal(getattr(got, name), getattr(naive, name), err_msg=name)
    # 0.5 <= the default tau_R = 0.55: every pixel is gated, so nothing marks or clears and no cell is known
    gated = fuse_frames(frames, "toy", CostmapConfig(), gt=gt)
    assert CostmapConfig().tau_r > 0.5
    assert not gated.known.any() and np.all(gated.costs == UNKNOWN)
    last = gated.rows[-1]
    assert (last["lethal_cells"], last["for"], last["fsr"]) == (0, 0.0, 0.0)
    assert last["evidence_hr"] == 1.0  # a gated pixel counts as a hole of the evidence


def test_toy_method_through_the_fuse_cli(toy, tmp_path, capsys):
    from glaresim.cli import main
    from glaresim.sources import load_frames

    assert main(["fuse", "synthetic:corridor", "--method", "toy", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    frames = load_frames("synthetic:corridor")
    want = fuse_frames(frames, "toy", gt=scene_ground_truth(frames)).rows[-1]
    assert "method: toy" in out
    assert f"FOR: {want['for']:.4f}  FSR: {want['fsr']:.4f}" in out
    assert f"lethal cells: {want['lethal_cells']}" in out
    written = sorted(p.name for p in tmp_path.iterdir())
    assert any(n.endswith(".yaml") for n in written), written
    # and argparse's choices came from the registry: an unregistered name is refused
    with pytest.raises(SystemExit):
        main(["fuse", "synthetic:corridor", "--method", "not-a-method", "--out", str(tmp_path / "x")])
    assert "not-a-method" in capsys.readouterr().err


def test_toy_method_through_a_pipeline_config(toy, corridor, tmp_path, monkeypatch):
    import pipeline.fuse as fuse_stage
    from pipeline.config import METHOD_LABELS, load_config
    from pipeline.nav import _method_key, nav_key_fields

    path = tmp_path / "repro.yaml"
    path.write_text("methods: [naive, toy]\nnav_methods: [toy, none]\n")
    config = load_config("tiny", path)
    assert config.methods == ("naive", "toy") and config.nav_methods == ("toy", "none")
    assert METHOD_LABELS["toy"] == "Every weight 0.5" and list(METHOD_LABELS)[-3:] == ["toy", "none", "gt"]
    # the toy reads no reliability source: its nav trials' key ignores the source, as naive fusion's
    sub = nav_key_fields(config)
    assert _method_key("L2", 1, "toy", sub, "a") == _method_key("L2", 1, "toy", sub, "b")
    assert _method_key("L2", 1, "drm", sub, "a") != _method_key("L2", 1, "drm", sub, "b")

    frames, gt = corridor
    monkeypatch.setattr(fuse_stage, "ground_truth_for", lambda *args: gt)  # the scripted corridor's geometry
    rows = fuse_stage.evaluate_sequence(frames, "corridor_L2", 0, config.methods, None, config.costmap_stride)
    naive = fuse_frames(frames, "naive", gt=gt, stride=config.costmap_stride).rows[-1]
    assert rows["naive"]["FOR"] == naive["for"] and rows["naive"]["lethal_cells"] == naive["lethal_cells"]
    assert (rows["toy"]["lethal_cells"], rows["toy"]["FOR"], rows["toy"]["FSR"], rows["toy"]["HR_evidence"]) == (
        0, 0.0, 0.0, 1.0)  # every pixel gated at the default tau_R (see the fuse_frames test)


def test_an_unregistered_name_fails_everywhere(toy):
    from pipeline.config import load_config

    unregister_method("toy")
    try:
        with pytest.raises(ConfigError, match=r"unknown method 'toy'; choose one of naive, gating, median"):
            Fuser("toy")
        with pytest.raises(ConfigError, match=r"unknown method\(s\) \['toy'\]"):
            load_config("tiny", methods=("naive", "toy"))
    finally:
        register_method(Halves)


def test_registry_refuses_clashes_and_bad_classes(toy):
    class Other(Halves):
        pass

    with pytest.raises(ConfigError, match="costmap method 'toy' is already registered"):
        register_method(Other)
    with pytest.raises(ConfigError, match="must be a DepthMethod subclass"):
        register_method(int)

    class Nameless(DepthMethod):
        pass

    with pytest.raises(ConfigError, match="Nameless needs a non-empty name and label"):
        register_method(Nameless)
    with pytest.raises(ConfigError, match=r"method 'drm' needs a reliability source"):
        Fuser("drm")
    with pytest.raises(ConfigError, match="method 'median' takes MedianParams params, got GatingParams"):
        from glaresim.costmap.methods import GatingParams

        Fuser("median", params=GatingParams())


def test_methods_state_their_needs():
    assert list(METHODS) == ["naive", "gating", "median", "temporal", "rs-filters", "drm", "drm-glass"]
    assert [m for m, c in METHODS.items() if c.needs_reliability] == ["drm", "drm-glass"]
    assert [m for m, c in METHODS.items() if c.needs_rgb] == ["drm", "drm-glass"]
    assert [m for m, c in METHODS.items() if c.needs_glass] == ["drm-glass"]
    cfg = CostmapConfig(confirm_frames=2)
    assert Fuser("temporal", cfg).backend.confirm_frames == 3  # BaselineConfig.temporal_frames
    assert Fuser("drm", cfg, reliability=lambda f: np.ones(f.shape, np.float32)).backend.confirm_frames == 2
    assert Fuser("naive", cfg).backend.confirm_frames == 1


def test_the_docs_list_the_registered_methods():
    text = (ROOT / "docs" / "contracts.md").read_text()
    line = next(ln for ln in text.splitlines() if "Methods (`glaresim.costmap.METHODS`" in ln)
    assert re.findall(r"'([a-z-]+)'", line) == list(METHODS)


# --- no name comparisons outside the registry ---------------------------------------------------------

REGISTRY = {"glaresim/costmap/methods.py"}
"""The method registry: the one module that may spell a method's name beside a comparison."""

NOT_A_METHOD = {
    ("glaresim/real/reference.py", "mode not in ('auto', 'recording', 'temporal')"): "a reference mode",
    ("glaresim/real/reference.py", "mode != 'temporal'"): "a reference mode",
    ("glaresim/scene/texture.py", "self.kind != 'none'"): "a texture kind",
    ("glaresim/scene/materials.py", "kind != 'none'"): "a texture kind",
    ("glaresim/render/colour_isp.py", "config.white_balance == 'none'"): "a white-balance mode",
    ("glaresim/sim2real/validate.py", "m != 'drm'"): "a reliability scorer of RELIABILITY_METHODS",
    ("pipeline/config.py", "self.reliability not in ('drm', 'oracle')"): "a reliability source name",
}
"""Comparisons with a string that happens to spell a method or control name but means something else."""


def _strings(node: ast.AST) -> set[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return {node.value}
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return set().union(*(_strings(e) for e in node.elts)) if node.elts else set()
    return set()


def name_comparisons(source: str, names: set[str]) -> list[tuple[int, str]]:
    """(line, expression) of every comparison (==, !=, in, is, match-case) of a string in ``names``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            if set().union(*(_strings(x) for x in (node.left, *node.comparators))) & names:
                out.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.MatchValue) and _strings(node.value) & names:
            out.append((node.lineno, f"case {ast.unparse(node.value)}"))
    return out


def _registered_names() -> set[str]:
    from pipeline.config import NAV_CONTROLS

    return set(METHODS) | set(NAV_CONTROLS)


def test_the_scanner_finds_each_kind_of_comparison():
    source = ("if method == 'drm': pass\nok = 'naive' != m\nx = m in ('gating', 'other')\n"
              "match m:\n    case 'gt':\n        pass\ny = m == 'drm-like'\nz = {'drm': 1}['drm']\n")
    assert name_comparisons(source, _registered_names()) == [
        (1, "method == 'drm'"), (2, "'naive' != m"), (3, "m in ('gating', 'other')"), (5, "case 'gt'")]


def test_no_method_name_comparisons_outside_the_registry():
    names = _registered_names()
    found, allowed = [], set()
    for package in ("glaresim", "pipeline"):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel in REGISTRY:
                continue
            for line, expr in name_comparisons(path.read_text(), names):
                if (rel, expr) in NOT_A_METHOD:
                    allowed.add((rel, expr))
                else:
                    found.append(f"{rel}:{line}: {expr}")
    assert not found, "ask the registry (METHODS[name].needs_*) instead:\n" + "\n".join(found)
    assert allowed == set(NOT_A_METHOD), f"stale exceptions: {set(NOT_A_METHOD) - allowed}"


# --- backends and layers ----------------------------------------------------------------------------------

class Marks:
    """A cost layer with fixed marks: (i, j) -> cost, 255 elsewhere."""

    def __init__(self, marks: dict[tuple[int, int], int]) -> None:
        self.marks, self.updates = marks, 0

    def update(self, frame, depth_m, weights, spec) -> None:
        self.updates += 1

    def costs(self, spec) -> np.ndarray:
        out = np.full(spec.shape, UNKNOWN, np.uint8)
        for (i, j), c in self.marks.items():
            out[i, j] = c
        return out


def test_merge_max_is_nav2_update_with_max():
    master = np.array([[0, 100, 255, 254]], np.uint8)
    layer = np.array([[50, 255, 30, 0]], np.uint8)
    np.testing.assert_array_equal(merge_max(master, layer), [[50, 100, 30, 254]])
    with pytest.raises(ConfigError, match=r"a cost layer must match the map's shape \(1, 4\), got \(2, 2\)"):
        merge_max(master, np.zeros((2, 2), np.uint8))


def test_fuser_merges_layers_and_picks_backends(corridor):
    frames, _ = corridor
    assert BACKENDS["grid"] is LocalCostmap and isinstance(LocalCostmap(), MapBackend)
    plain = Fuser("naive", stride=1)
    layer = Marks({(0, 0): 254, (1, 1): 0})
    fused = Fuser("naive", stride=1, layers=[layer])
    for f in frames:
        plain.step(f)
        fused.step(f)
    base, got = plain.costs(), fused.costs()
    assert layer.updates == len(frames)
    want = base.copy()
    want[0, 0] = 254  # lethal beats anything
    want[1, 1] = 0 if base[1, 1] == UNKNOWN else base[1, 1]  # 0 fills an unknown cell, never lowers a cost
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(fused.backend.costs(), base)  # the backend's own costs are untouched
    with pytest.raises(ConfigError, match="unknown map backend 'voxels'; choose one of grid"):
        Fuser("naive", backend="voxels")


# --- the costmap's input errors: ConfigError (still a ValueError) naming the argument ----------------------

def _error_cases():
    from glaresim.costmap import LocalCostmap, match_reliability, median_depth, validity_weights
    from glaresim.costmap.filters import RealSenseFilters, RsTemporalFilterZ16, rs_spatial_filter_z16
    from glaresim.costmap.synthetic import oracle_reliability
    from glaresim.frame import Frame

    z22, intr = np.zeros((2, 2), np.float32), Intrinsics.from_hfov(4, 2, 89.2)
    pose = np.eye(4)
    no_ref = Frame(depth_m=np.zeros((2, 4), np.float32), intrinsics=intr, T_world_from_camera=pose,
                   meta={"frame_index": 7})
    return [
        (lambda: median_depth(np.zeros((2, 2, 2))), "depth_m", "depth_m must have shape (H, W), got (2, 2, 2)"),
        (lambda: median_depth(z22, 4), "size_px", "size_px must be a positive odd number, got 4"),
        (lambda: validity_weights(np.zeros(3), 0.3, 4.0, 2), "depth_m", "depth_m must have shape (H, W), got (3,)"),
        (lambda: match_reliability(z22, np.zeros((2, 3)), 400.0, 0.05, 0.1), "reliability",
         "reliability and depth_m must have the same (H, W) shape, got (2, 2) and (2, 3)"),
        (lambda: match_reliability(z22, z22, 400.0, 0.05, 0.0), "noise_px",
         "match_reliability needs positive noise_px, fx_px, baseline_m, eps_rel; got 0.0, 400.0, 0.05,"),
        (lambda: rs_spatial_filter_z16(z22), "z16", "z16 must be (H, W) uint16, got float32 (2, 2)"),
        (lambda: RsTemporalFilterZ16()(np.zeros(3, np.uint16)), "z16", "z16 must be (H, W) uint16, got uint16 (3,)"),
        (lambda: RealSenseFilters(intr, backend="builtin").filter_z16(np.zeros((3, 3), np.uint16)), "z16",
         "depth must have shape (2, 4), got (3, 3)"),
        (lambda: RealSenseFilters(intr, backend="builtin")(z22), "depth_m",
         "depth_m must have shape (2, 4), got (2, 2)"),
        (lambda: LocalCostmap(confirm_frames=0), "confirm_frames", "confirm_frames must be >= 1, got 0"),
        (lambda: LocalCostmap(stride=0), "stride", "stride must be >= 1, got 0"),
        (lambda: LocalCostmap().update(z22, intr, pose), "depth_m", "depth_m must have shape (2, 4), got (2, 2)"),
        (lambda: LocalCostmap().update(np.zeros((2, 4), np.float32), intr, pose, reliability=z22), "reliability",
         "reliability must have shape (2, 4), got (2, 2)"),
        (lambda: oracle_reliability(no_ref), "depth_gt_m", "oracle_reliability needs frame.labels or frame.depth_gt_m"),
    ]


@pytest.mark.parametrize("index", range(14))
def test_costmap_input_errors_are_config_errors(index):
    cases = _error_cases()
    assert len(cases) == 14  # the 14 bare ValueErrors of filters.py (9), layer.py (4) and synthetic.py (1)
    call, key, message = cases[index]
    with pytest.raises(ConfigError, match=re.escape(message)) as info:
        call()
    assert isinstance(info.value, ValueError) and info.value.key == key
    if key == "depth_gt_m":
        assert info.value.frame == 7 and str(info.value).startswith("key 'depth_gt_m': frame 7: ")
