"""Rebuild the shipped DRM-Net from a clone (issue 40 item 3): ``make model`` / ``python -m pipeline.model``.

Renders the model card's training, refinement-fit, calibration and held-out sets by the card's commands
(``PLANS['full']``: the data of models/drm.safetensors; ``--plan v4`` / ``v5`` the measured v4 / v5), trains,
fits the native refinement, calibrates (each step records its data by render command:
``glaresim.dataset.provenance``), evaluates the rebuilt and the shipped weights on the same held-out render, and
writes ``comparison.json`` / ``comparison.md``: held-out AUPRC per glare level of both, and whether they agree
within ``AUPRC_TOLERANCE``.

Every step runs the ``glaresim`` command the card prints (``glaresim.cli.main``), so the card's commands and
the rebuild cannot drift apart. Resumable: a rerun with the same ``--out`` and ``--cache`` keeps complete
frames (the render jobs' resume), the training checkpoint, and every step whose output is there.
``--small`` (``PLANS['small']``) runs the same path at toy sizes in about a minute (tests/test_provenance.py).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glaresim.errors import GlaresimError, ModelError

__all__ = ["AUPRC_TOLERANCE", "PLANS", "DataSet", "ModelPlan", "compare", "main", "rebuild"]

AUPRC_TOLERANCE = 0.01
"""Largest held-out AUPRC difference per level (valid pixels) at which the rebuild counts as the shipped model."""

LEVELS = ("L0", "L1", "L2", "all")

_GEOMETRY_424 = {"width": 424, "height": 240, "burst": 2}


@dataclass(frozen=True)
class DataSet:
    """One ``glaresim render`` job of the plan (every (spec, seed) one scene, frame k = pose k x stride)."""

    name: str
    """Folder name (the command's ``--out``)."""
    specs: tuple[str, ...]
    frames: int
    seeds: tuple[int, ...]
    stride: int
    width: int
    height: int
    burst: int = 1
    extra: tuple[str, ...] = ()
    """Further ``glaresim render`` arguments (the small plan's ``--workers 0``)."""
    solid_glass: str | None = None
    """The IR views' solid-glass model (``glaresim render --ir-solid-glass``); None: the emulator's default."""
    rgb_direct: str | None = None
    """How the colour camera's linear image is made (``glaresim render --rgb-direct``); None: the emulator's
    default."""

    def command(self, out: str | Path | None = None) -> str:
        """The command line that renders this set into ``out`` (default: its name)."""
        from glaresim.drm.card import render_command

        cmd = render_command(self.specs, self.frames, self.seeds, width=self.width, height=self.height,
                             stride=self.stride, burst=self.burst, solid_glass=self.solid_glass,
                             rgb_direct=self.rgb_direct, out=str(out if out is not None else self.name))
        return " ".join([cmd, *self.extra])

    def config_hash(self) -> str:
        """The config hash ``glaresim render`` gives this set's frames with this glaresim."""
        from glaresim import jobs
        from glaresim.jobs.runner import job_config_hash

        config = jobs.with_render_flags(jobs.emulator_config(self.width, self.height), solid_glass=self.solid_glass,
                                        rgb_direct=self.rgb_direct)
        return job_config_hash(config, jobs.DEFAULT_PRODUCER)


@dataclass(frozen=True)
class ModelPlan:
    """The data and the fit settings of one DRM-Net build."""

    train: tuple[DataSet, ...]
    fit: DataSet
    """The refinement's fit set (scenes neither trained on nor held out)."""
    calibration: DataSet
    heldout: DataSet
    train_args: tuple[str, ...] = ("--epochs", "6", "--batch-size", "8", "--target", "soft", "--seed", "0",
                                   "--cache")
    refine_args: tuple[str, ...] = ("--tables", "16", "--target", "binary")
    shipped_frames: dict[str, int] = field(default_factory=dict)
    """Frames the shipped model had of a training set, where its render was stopped early."""

    def commands(self, cache: str | Path | None = None, out: str | Path | None = None) -> list[str]:
        """Every command of the build, in order (folders in ``cache`` and ``out``; None: bare names)."""
        def at(root: str | Path | None, name: str) -> str:
            return name if root is None else str(Path(root) / name)

        weights = at(out, "drm.safetensors")
        train = " ".join(at(cache, d.name) for d in self.train)
        cmds = [d.command(at(cache, d.name)) for d in (*self.train, self.fit, self.calibration, self.heldout)]
        return [
            *cmds,
            f"glaresim train {train} --out {at(out, 'drm-trained.safetensors')} {' '.join(self.train_args)}",
            f"glaresim drm refine {at(cache, self.fit.name)} --model {at(out, 'drm-trained.safetensors')} "
            f"--out {at(out, 'drm-refined.safetensors')} {' '.join(self.refine_args)}",
            f"glaresim drm calibrate {at(out, 'drm-refined.safetensors')} {at(cache, self.calibration.name)} "
            f"--out {weights}",
            f"glaresim drm eval {at(cache, self.heldout.name)} --model {weights} --out {at(out, 'eval-rebuilt.json')}",
            f"glaresim drm eval {at(cache, self.heldout.name)} --out {at(out, 'eval-shipped.json')}",  # shipped weights
        ]


_R8 = {"frames": 8, "stride": 6, **_GEOMETRY_424}
_F4 = {"frames": 4, "stride": 10, **_GEOMETRY_424}
_SMALL = {"frames": 1, "stride": 2, "width": 64, "height": 40, "burst": 2, "extra": ("--workers", "0")}

_V4_SPECS = ("corridor_L0", "corridor_L1", "corridor_L2", "randomised", "tabletop")
_V4_CORRIDORS = DataSet("v4-train-corridor", _V4_SPECS[:3], seeds=tuple(range(14)), **_R8)
"""v4's corridor training set, which v5 trains on too (one render serves both)."""
_V4_HELDOUT = DataSet("v4-heldout", _V4_SPECS[:3], seeds=(100, 101), **_R8)
"""v4's held-out set (v3.1's held-out corridor seeds at revision 6), v5's too."""

PLANS: dict[str, ModelPlan] = {
    # DRM-Net v4 (issue 41): corridors, domain-randomised rooms and tabletops at emulator revision 6 (the
    # colour imager model), 1184 training frames against v3.1's 781 (1.52x); fit and calibration on all five
    # families' own seeds (80 frames each), held out on v3.1's held-out corridor seeds.
    "v4": ModelPlan(
        train=(_V4_CORRIDORS,
               DataSet("v4-train-randomised", ("randomised",), seeds=tuple(range(16)), **_R8),
               DataSet("v4-train-tabletop", ("tabletop",), seeds=tuple(range(16)), **_R8)),
        fit=DataSet("v4-fit", _V4_SPECS, seeds=(30, 31), **_F4),
        calibration=DataSet("v4-cal", _V4_SPECS, seeds=(40, 41), **_F4),
        heldout=_V4_HELDOUT,
        # 4 epochs of ~950 training frames: ~475 steps of 8, as many as v3.1's 480 (6 epochs of 629 frames),
        # whose validation AUPRC had flattened by its third epoch
        train_args=("--epochs", "4", "--batch-size", "8", "--target", "soft", "--seed", "0", "--cache"),
    ),
    # DRM-Net v5 (issue 41): v4's corridors and held-out set, with the randomised rooms, the tabletops and the
    # fit and calibration sets rendered with thin-walled solid glass in the IR views (--ir-solid-glass thin):
    # a real D435 reads the table through a ClearGrasp cup (62-85 % of its valid glass pixels further than the
    # cup), where the refracting solid body of revision 6 is dark, dotless and matched into noise; 6 epochs,
    # where v4's validation AUPRC was still rising after 4.
    "v5": ModelPlan(
        train=(_V4_CORRIDORS,
               DataSet("v5-train-randomised", ("randomised",), seeds=tuple(range(16)), solid_glass="thin", **_R8),
               DataSet("v5-train-tabletop", ("tabletop",), seeds=tuple(range(16)), solid_glass="thin", **_R8)),
        fit=DataSet("v5-fit", _V4_SPECS, seeds=(30, 31), solid_glass="thin", **_F4),
        calibration=DataSet("v5-cal", _V4_SPECS, seeds=(40, 41), solid_glass="thin", **_F4),
        heldout=_V4_HELDOUT,
        train_args=("--epochs", "6", "--batch-size", "8", "--target", "soft", "--seed", "0", "--cache"),
    ),
    # DRM-Net v6 (issues 41, 42): v5's sets with the colour camera's deterministic lamp pass (--rgb-direct
    # lamp_pass), whose solid glass passes the lamps' light (ColourDirectConfig.glass_shadows): revision 6's
    # path-traced colour draws a cup's shadow and the table inside it black, so emulated glass read darker
    # and smoother than its surroundings (glass / ring mean level 0.80) where real ClearGrasp glass reads
    # brighter (1.16-2.06); the lamp pass reads 0.98. The corridors and the held-out set stay v4's.
    "v6": ModelPlan(
        train=(_V4_CORRIDORS,
               DataSet("v6-train-randomised", ("randomised",), seeds=tuple(range(16)), solid_glass="thin",
                       rgb_direct="lamp_pass", **_R8),
               DataSet("v6-train-tabletop", ("tabletop",), seeds=tuple(range(16)), solid_glass="thin",
                       rgb_direct="lamp_pass", **_R8)),
        fit=DataSet("v6-fit", _V4_SPECS, seeds=(30, 31), solid_glass="thin", rgb_direct="lamp_pass", **_F4),
        calibration=DataSet("v6-cal", _V4_SPECS, seeds=(40, 41), solid_glass="thin", rgb_direct="lamp_pass",
                            **_F4),
        heldout=_V4_HELDOUT,
        train_args=("--epochs", "6", "--batch-size", "8", "--target", "soft", "--seed", "0", "--cache"),
    ),
    # DRM-Net v3.1's data (models/MODEL_CARD.md until v4). Its corridor_L0 + L1 render was stopped after
    # 557 frames (L0 seeds 0-23 whole, L1 seeds 0-12 in part); the rebuild renders L0 and L1 whole. Its
    # weights were trained on revision 3 frames: this plan renders with the current revision.
    "v31": ModelPlan(
        train=(DataSet("v3-train-L0", ("corridor_L0",), seeds=tuple(range(24)), **_R8),
               DataSet("v3-train-L1", ("corridor_L1",), seeds=tuple(range(13)), **_R8),
               DataSet("v3-train-L2", ("corridor_L2",), seeds=tuple(range(14)), **_R8)),
        fit=DataSet("v31-fit", ("corridor_L0", "corridor_L1", "corridor_L2"), seeds=tuple(range(30, 34)), **_F4),
        calibration=DataSet("v31-cal", ("corridor_L0", "corridor_L1", "corridor_L2"), seeds=tuple(range(40, 44)),
                            **_F4),
        heldout=DataSet("v3-heldout", ("corridor_L0", "corridor_L1", "corridor_L2"), seeds=(100, 101), **_R8),
        shipped_frames={"v3-train-L0": 384, "v3-train-L1": 173, "v3-train-L2": 224},
    ),
    # The same path at toy sizes: the test's.
    "small": ModelPlan(
        train=(DataSet("train", ("corridor_L0", "corridor_L2"), seeds=(0, 1), **_SMALL),),
        fit=DataSet("fit", ("corridor_L2",), seeds=(30,), **_SMALL),
        calibration=DataSet("cal", ("corridor_L2",), seeds=(40,), **_SMALL),
        heldout=DataSet("heldout", ("corridor_L0", "corridor_L2"), seeds=(100,), **_SMALL),
        train_args=("--epochs", "1", "--batch-size", "2", "--target", "soft", "--seed", "0", "--max-steps", "2"),
        refine_args=("--tables", "4", "--target", "binary", "--pixels-per-frame", "500"),
    ),
}
PLANS["full"] = PLANS["v31"]
"""Named builds: 'full' (the shipped model's, ``make model``: v3.1), 'v31', 'v4', 'v5' and 'v6' (by version; v4,
v5 and v6 were built and measured on 2026-12-25, not shipped: models/card-notes.md) and 'small' (the code path at toy
sizes)."""


def _run(cmd: str, log: Callable[[str], None]) -> None:
    from glaresim.cli import main as glaresim_main

    words = shlex.split(cmd)
    log(f"$ {cmd}")
    status = glaresim_main(words[1:])
    if status != 0:
        msg = f"step failed with exit status {status}: {cmd}"
        raise ModelError(msg)


def _auprc(report_path: Path) -> dict[str, float | None]:
    report = json.loads(report_path.read_text())
    return {lv: report.get(lv, {}).get("drm", {}).get("auprc_valid") for lv in LEVELS}


def compare(rebuilt: Path, shipped: Path, committed: Path | None = None,
            tolerance: float = AUPRC_TOLERANCE) -> dict[str, Any]:
    """Held-out AUPRC (valid pixels) per level of the rebuilt and the shipped weights, both evaluated on the
    same render (``drm eval`` reports), beside the committed card's (``committed``: models/eval.json)."""
    a, b = _auprc(rebuilt), _auprc(shipped)
    c = _auprc(committed) if committed is not None and committed.is_file() else {}
    rows = {lv: {"rebuilt": a[lv], "shipped": b[lv], "shipped_committed": c.get(lv),
                 "difference": None if a[lv] is None or b[lv] is None else a[lv] - b[lv]} for lv in LEVELS}
    diffs = [abs(r["difference"]) for r in rows.values() if r["difference"] is not None]
    return {"tolerance": tolerance, "levels": rows, "max_abs_difference": max(diffs) if diffs else None,
            "within_tolerance": bool(diffs) and max(diffs) <= tolerance}


def _comparison_md(result: dict[str, Any], plan: ModelPlan, seconds: float) -> str:
    lines = ["Rebuilt from a clone (`make model`, `python -m pipeline.model`): held-out AUPRC among valid pixels "
             f"on the same {plan.heldout.name} render, rebuilt against shipped weights "
             f"(tolerance {result['tolerance']}; {seconds:.0f} s).", "",
             "| level | rebuilt | shipped | difference | shipped, committed models/eval.json |",
             "|---|---|---|---|---|"]

    def f(v: float | None, sign: bool = False) -> str:
        return "–" if v is None else (f"{v:+.3f}" if sign else f"{v:.3f}")

    for lv, r in result["levels"].items():
        lines.append(f"| {lv} | {f(r['rebuilt'])} | {f(r['shipped'])} | {f(r['difference'], True)} | "
                     f"{f(r['shipped_committed'])} |")
    verdict = "within" if result["within_tolerance"] else "NOT within"
    lines += ["", f"Largest difference {f(result['max_abs_difference'])}: {verdict} {result['tolerance']}.", ""]
    return "\n".join(lines)


def rebuild(out: str | Path, cache: str | Path | None = None, plan: str | ModelPlan = "full",
            log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the build ``plan`` into ``out`` (weights, reports) with its data in ``cache`` (default
    OUT/data); returns the comparison (also written to OUT/comparison.json and .md).

    Raises:
        ModelError: a step's command failed (naming it).
    """
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    the_plan = PLANS[plan] if isinstance(plan, str) else plan
    out = Path(out)
    cache = Path(cache) if cache is not None else out / "data"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cmds = the_plan.commands(cache, out)
    products = [None] * (len(cmds) - 5) + ["drm-trained.safetensors", "drm-refined.safetensors", "drm.safetensors",
                                           "eval-rebuilt.json", "eval-shipped.json"]
    for cmd, product in zip(cmds, products, strict=True):
        if product is not None and (out / product).is_file():
            log(f"# {product} is there: skipped {cmd}")
            continue
        _run(cmd, log)  # a render resumes on its own: complete frames are kept
    from glaresim.shipped import shipped_dir

    result = compare(out / "eval-rebuilt.json", out / "eval-shipped.json", shipped_dir("models") / "eval.json")
    result["commands"] = the_plan.commands()
    result["config_hashes"] = {d.name: d.config_hash() for d in (*the_plan.train, the_plan.fit,
                                                                 the_plan.calibration, the_plan.heldout)}
    seconds = time.perf_counter() - t0
    (out / "comparison.json").write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    (out / "comparison.md").write_text(_comparison_md(result, the_plan, seconds))
    log((out / "comparison.md").read_text())
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pipeline.model``: rebuild the shipped model (or ``--print`` the commands)."""
    p = argparse.ArgumentParser(prog="python -m pipeline.model", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("model-rebuild"),
                   help="weights and reports (default model-rebuild/; resumable)")
    p.add_argument("--cache", type=Path, default=None, help="the rendered data sets (default OUT/data)")
    p.add_argument("--small", action="store_true", help="the same path at toy sizes (about a minute)")
    p.add_argument("--plan", choices=sorted(PLANS), default="full",
                   help="which build (default full: the shipped model's; --small is --plan small)")
    p.add_argument("--print", action="store_true", dest="print_only",
                   help="print the build's commands with their config hashes and stop")
    args = p.parse_args(argv)
    plan = "small" if args.small else args.plan
    if args.print_only:
        the_plan = PLANS[plan]
        sets = (*the_plan.train, the_plan.fit, the_plan.calibration, the_plan.heldout)
        for d in sets:
            print(f"{d.command()}   # config hash {d.config_hash()[:12]}")
        for cmd in the_plan.commands()[len(sets):]:
            print(cmd)
        return 0
    try:
        result = rebuild(args.out, args.cache, plan)
    except GlaresimError as err:
        print(f"pipeline.model: error: {err}", file=sys.stderr)
        return 2
    return 0 if result["within_tolerance"] or args.small else 1


if __name__ == "__main__":
    sys.exit(main())
