"""The counting rule of issue 44's error census: which ``raise`` statements raise a bare ``ValueError``.

A raise is counted by the class it names, read with ``ast`` (so strings and comments never count):
``raise ValueError(...)``, ``raise ValueError`` and ``raise builtins.ValueError(...)`` are bare ValueErrors;
``raise ConfigError(...)`` (or ``errors.ConfigError``, any name in ``glaresim.errors.__all__``) is a raise
of the error root's classes. Re-raises (``raise`` alone, ``raise err``) name no class and are not counted.

Run it as ``python tests/error_census.py [ROOT]`` for the totals and the bare raises' locations.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT_CLASSES = frozenset({"GlaresimError", "ConfigError", "SceneError", "RenderError", "ReaderError",
                          "DatasetError", "ModelError"})
PACKAGES = ("glaresim", "pipeline")


def raised_class(node: ast.Raise) -> str | None:
    """The class name a raise statement names (``ValueError`` for ``raise ValueError(...)``), else None."""
    exc = node.exc
    if isinstance(exc, ast.Call):
        exc = exc.func
    if isinstance(exc, ast.Name):
        return exc.id
    if isinstance(exc, ast.Attribute):
        return exc.attr
    return None


def census_of(source: str, name: str = "<source>") -> dict[str, list[int]]:
    """{'ValueError': [lines], 'root': [lines]} of the raises in ``source``."""
    out: dict[str, list[int]] = {"ValueError": [], "root": []}
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Raise):
            cls = raised_class(node)
            if cls == "ValueError":
                out["ValueError"].append(node.lineno)
            elif cls in ROOT_CLASSES:
                out["root"].append(node.lineno)
    return {k: sorted(v) for k, v in out.items()}


WRAPPED = "wrapped where a user's file reaches it: the caller adds path/frame"
SHAPES = "a caller's array or tensor of the wrong shape/dtype: a programming error"
LEFT: dict[str, dict[str, str]] = {
    # The bare ValueErrors issue 44 left in the packages converted (core, scene, stereo, dataset, jobs, real, drm,
    # sim2real, nav, testing, pipeline), by file and function, with why. A new bare ValueError elsewhere in
    # them fails tests/test_error_census.py: raise an error root's class, or list it here with its reason.
    "glaresim/dataset/torch_dataset.py": {"delta_depth_m": SHAPES},
    "glaresim/drm/calibrate.py": {"_flat": SHAPES, "fit_calibration": "no valid pixel; calibrate_directory turns it "
                                  "into ConfigError('datasets'), and a caller's own arrays are its own"},
    "glaresim/drm/evaluate.py": {"local_depth_variance_reliability": SHAPES, "local_depth_residual_reliability": SHAPES,
                                 "realisation_frequency_reliability": SHAPES},
    "glaresim/drm/export.py": {"int8_onnx_bytes": SHAPES},
    "glaresim/drm/infer.py": {"frame_input": SHAPES, "Reliability.__call__": "previous and current frame of two "
                              "sizes: the readers give one size per recording"},
    "glaresim/drm/model.py": {"DRMNet.logits": SHAPES, "_as_nchw": SHAPES, "prepare_input": SHAPES,
                              "upsample_to": SHAPES, "to_native": SHAPES},
    "glaresim/drm/refine.py": {"_residual": "window sizes are checked as ConfigError by NativeRefinement and "
                               "fit_refinement first", "NativeRefinement.apply": SHAPES},
    "glaresim/frame.py": {
        "Intrinsics.__post_init__": WRAPPED + " (readers: ReaderError 'Intrinsics are invalid' / 'CameraInfo does "
        "not describe a pinhole camera'; SensorConfig checks its own)",
        "Intrinsics.project": SHAPES, "Intrinsics.backproject": SHAPES, "Intrinsics.backproject_image": SHAPES,
        "check_pose": "a caller's (4, 4) array that is not rigid; " + WRAPPED + " (readers: ReaderError naming "
        "the topic; the CLI's --pose: ConfigError 'pose')",
        "sanitize_depth": SHAPES, "_check_image": "Frame's own invariants; " + WRAPPED,
        "_check_labels_array": "Labels' own invariants; " + WRAPPED, "Frame.__post_init__": "Frame's own "
        "invariants; " + WRAPPED},
    "glaresim/grid.py": {"occupancy_from_points": SHAPES, "inflate": SHAPES},
    "glaresim/labels.py": {"compute_labels": SHAPES, "temporal_median_reference": SHAPES},
    "glaresim/mapio.py": {"occupancy_from_costs": SHAPES, "occupancy_from_state": SHAPES, "write_pgm": SHAPES,
                          "_yaml_value": "control flow: read_map catches it and raises ReaderError with the key"},
    "glaresim/metrics.py": {"_mask": SHAPES, "_same_shape": SHAPES, "navigation_range_mask": SHAPES},
    "glaresim/nav.py": {"EmptyCostmap.costs": "asked before the first update: a programming error",
                        "StaticCostmap.__init__": SHAPES, "plan_path": SHAPES},
    "glaresim/real/align.py": {"color_coordinates": SHAPES, "align_color_to_depth": SHAPES + " (the readers check "
                               "each image's size against its CameraInfo first, as ReaderError)"},
    "glaresim/real/messages.py": {"matrix_from_transform": WRAPPED + " (rsbag, ros: ReaderError naming the topic)"},
    "glaresim/real/reference.py": {"reproject_depth": SHAPES, "temporal_reference": "index outside the window "
                                   "passed: a programming error"},
    "glaresim/scene/ground_truth.py": {"rasterize_triangles": SHAPES, "visible_cells": SHAPES},
    "glaresim/shipped.py": {"shipped_dir": "the name is the code's ('scenes' or 'models'), never a user's"},
    "glaresim/sim2real/reliability.py": {"ReliabilityAccumulator.add": SHAPES + " (scores come from the methods)"},
    "glaresim/stereo/matcher.py": {"_as_10bit": SHAPES, "match": SHAPES + "; the penalty check guards an invariant "
                                   "that Preset's own ConfigError already keeps (K2 <= 16383 = 4096 units)"},
    "glaresim/stereo/synthetic.py": {"DotTexture.__init__": "synthetic test patterns made by tests and benchmarks",
                                     "planar_pair": "synthetic test patterns made by tests and benchmarks"},
    "pipeline/stats.py": {"_check_paired": SHAPES},
    "pipeline/trial_picture.py": {"write_trial_picture": "no run to draw (a programming error) or cv2 failed to "
                                  "encode the picture"},
}
CONVERTED_SCOPE = ("glaresim/", "pipeline/")
NOT_IN_SCOPE = ("glaresim/costmap/", "glaresim/cli.py", "glaresim/cliargs.py", "glaresim/demo.py")
"""Files issue 44 item 6 left to other engineers: the census counts them, ``LEFT`` does not cover them.
(glaresim/render/ has no bare ValueError left since issue 44 item 3, so it is checked like the rest.)"""


def bare_value_errors_by_function(source: str, name: str = "<source>") -> dict[str, list[int]]:
    """{qualified function name ('Class.method', '<module>'): [lines]} of the bare ValueError raises."""
    out: dict[str, list[int]] = {}

    def walk(node: ast.AST, stack: list[str]) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                walk(child, [*stack, child.name])
                continue
            if isinstance(child, ast.Raise) and raised_class(child) == "ValueError":
                out.setdefault(".".join(stack) or "<module>", []).append(child.lineno)
            walk(child, stack)

    walk(ast.parse(source, name), [])
    return out


def census(root: Path) -> dict[str, dict[str, list[int]]]:
    """{file relative to ``root``: census_of(file)} over the ``.py`` files of glaresim/ and pipeline/."""
    files = sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.py"))
    return {str(p.relative_to(root)): census_of(p.read_text(encoding="utf-8"), str(p)) for p in files}


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1]
    found = census(root)
    bare = sum(len(c["ValueError"]) for c in found.values())
    rooted = sum(len(c["root"]) for c in found.values())
    for path, counts in found.items():
        for line in counts["ValueError"]:
            print(f"{path}:{line}: raise ValueError")
    print(f"bare ValueError raises: {bare}; raises of the error root's classes: {rooted}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
