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
    assert list(METHODS) == ["naive", "gating", "median", "temporal", "rs-filters", "drm"]
    assert [m for m, c in METHODS.items() if c.needs_reliability] == ["drm"]
    assert [m for m, c in METHODS.items() if c.needs_rgb] == ["drm"]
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
