"""The README's recipes work as written (issue 40 item 2): every code block of its "Recipes" section runs, in
order, at the small sizes its first block selects with ``GLARESIM_SMALL=1``, and what each writes is checked.

Blocks that read ``../shared`` (real D435 samples beside the checkout) skip without it; the Ray block skips
without ray. The whole module takes about 2-4 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHARED = ROOT.parent / "shared"
BIN = Path(sys.executable).parent


def _section(text: str, title: str) -> str:
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else len(text)]


def recipe_blocks(text: str) -> list[tuple[str, str, str]]:
    """(recipe heading, language, code) of each fenced block in the README's Recipes section, in order."""
    section = _section(text, "Recipes")
    out, heading = [], "sizes"
    for m in re.finditer(r"^### ([^\n]+)$|^```(\w+)\n(.*?)^```$", section, re.MULTILINE | re.DOTALL):
        if m.group(1):
            heading = m.group(1).strip()
        else:
            out.append((heading, m.group(2), m.group(3)))
    return out


BLOCKS = recipe_blocks(README.read_text())
PREAMBLE = BLOCKS[0][2]
RECIPES = BLOCKS[1:]


def test_readme_is_short_and_starts_with_the_two_commands() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 220
    first = re.search(r"```sh\n(.*?)```", text, re.DOTALL).group(1).splitlines()
    assert [line.split("#")[0].strip() for line in first] == ["make demo", "make test"]
    assert BLOCKS[0][0] == "sizes" and "GLARESIM_SMALL" in PREAMBLE
    assert {h for h, _, _ in RECIPES} >= {"Render a data set", "Train DRM-Net on it", "Fuse my own recording",
                                          "Validate my recordings against the emulator",
                                          "Use known frames in my own tests", "Reproduce the paper's tables"}


@pytest.mark.parametrize(("small", "expected"), [("0", "8 0-9 --width 424 --height 240 30 20 10"),
                                                  ("1", "1 0 --width 64 --height 40 --spp 1 --workers 0 1 1 0")])
def test_recipe_sizes(small: str, expected: str) -> None:
    """The first block gives the real sizes by default and the small ones with GLARESIM_SMALL=1."""
    script = f"set -euo pipefail\n{PREAMBLE}\necho $N $SEEDS $SIZE $EPOCHS $SEQ $TRIALS"
    done = subprocess.run(["bash", "-c", script], env={**os.environ, "GLARESIM_SMALL": small},
                          capture_output=True, text=True, check=True)
    assert done.stdout.split() == expected.split()


def _subparser(parser: argparse.ArgumentParser, words: list[str]) -> argparse.ArgumentParser:
    """The (sub)parser that handles ``glaresim WORDS...``: descend while a word names a subcommand."""
    for word in words:
        sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        if sub is None or word not in sub.choices:
            break
        parser = sub.choices[word]
    return parser


def test_recipe_flags_exist() -> None:
    """Every ``--flag`` a recipe passes to a glaresim command is one that command's parser knows."""
    from glaresim.cli import build_parser

    parser = build_parser()
    for title, lang, code in RECIPES:
        if lang != "sh":
            continue
        for line in code.replace("\\\n", " ").splitlines():
            words = line.split("#")[0].split()
            if not words or words[0] != "glaresim":
                continue
            sub = _subparser(parser, words[1:])
            known = {s for a in sub._actions for s in a.option_strings}
            unknown = {w for w in words if w.startswith("--")} - known
            assert not unknown, f"{title}: {sub.prog} has no {sorted(unknown)}"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder standing in for the checkout's root: pipeline/ linked, ../shared linked where there is one."""
    base = tmp_path_factory.mktemp("recipes")
    work = base / "checkout"
    work.mkdir()
    (work / "pipeline").symlink_to(ROOT / "pipeline")
    if SHARED.is_dir():
        (base / "shared").symlink_to(SHARED)
    return work


def _run_block(work: Path, lang: str, code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "GLARESIM_SMALL": "1", "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
           "GLARESIM_CACHE": str(work.parent / "cache")}
    if lang == "sh":
        cmd = ["bash", "-c", f"set -euo pipefail\n{PREAMBLE}\n{code}"]
    elif "def test_" in code:
        (work / "test_mine.py").write_text(code)
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_mine.py"]
    else:
        cmd = [sys.executable, "-c", code]
    return subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)


def _check(title: str, work: Path) -> None:
    """What each recipe must have written, with the figures the small sizes fix."""
    if title == "Render a data set":
        for name in ("train", "heldout"):
            info = json.loads((work / "data" / name / "dataset.json").read_text())
            assert info["specs"] == ["corridor_L0", "corridor_L1", "corridor_L2"] and info["burst"] == 2
            records = [json.loads(line) for p in (work / "data" / name).rglob("manifest.jsonl")
                       for line in p.read_text().splitlines()]
            assert len(records) == 3 * 1 * 2  # 3 specs x 1 seed x 1 pose x burst 2
            assert {(r["width"], r["height"]) for r in records} == {(64, 40)}
    elif title == "Render a data set (Ray)":
        assert len(list((work / "data" / "ray").rglob("*.exr"))) == 1
    elif title == "Train DRM-Net on it":
        from glaresim.drm.weights import load_model

        _, info = load_model(work / "my-drm.safetensors")
        assert info.refinement is not None and info.calibration is not None
        report = json.loads((work / "my-eval.json").read_text())
        assert {lv: report[lv]["frames"] for lv in ("L0", "L1", "L2")} == {"L0": 2, "L1": 2, "L2": 2}
        assert "Held-out evaluation" in (work / "MY_MODEL_CARD.md").read_text()
    elif title == "Fuse my own recording":
        assert (work / "fuse-drm" / "costmap.yaml").is_file()
        with (work / "fuse-drm" / "frames.csv").open() as f:
            assert len(list(csv.DictReader(f))) == 2  # the bag holds 2 depth frames
        with (work / "fuse-naive" / "frames.csv").open() as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == 2 and all(row["for"] not in ("", "nan") for row in rows)  # scored: the geometry is known
    elif title == "Validate my recordings against the emulator":
        report = json.loads((work / "report" / "report.json").read_text())
        assert (work / "report" / "index.html").is_file()
        names = json.dumps(report)
        assert "cleargrasp-d435" in names and "single_depth_color_640x480.bag" in names
    elif title == "Reproduce the paper's tables":
        results = json.loads((work / "results" / "results.json").read_text())
        assert {"L0", "L1", "L2"} <= set(results) and (work / "results" / "tables.md").is_file()
        assert results["meta"]["config"]["sequences_per_level"] == 1


def _ids() -> list[str]:
    seen: dict[str, int] = {}
    ids = []
    for title, _, _ in RECIPES:
        seen[title] = seen.get(title, 0) + 1
        ids.append(title if seen[title] == 1 else f"{title} ({seen[title]})")
    return ids


@pytest.mark.parametrize(("index",), [(i,) for i in range(len(RECIPES))], ids=_ids())
def test_recipe_runs(index: int, workdir: Path) -> None:
    title, lang, code = RECIPES[index]
    if "../shared" in code and not SHARED.is_dir():
        pytest.skip(f"{SHARED} is absent: the real D435 samples beside the checkout")
    ray = "--ray" in code
    if ray and shutil.which("ray", path=str(BIN)) is None:
        pytest.skip("ray is not installed (pip install 'glaresim[cluster]')")
    done = _run_block(workdir, lang, code)
    assert done.returncode == 0, f"recipe {title!r} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    _check(f"{title} (Ray)" if ray else title, workdir)


def _table_rows(section: str, caption: str) -> dict[str, list[str]]:
    """First column -> the other cells of the Markdown table after ``caption`` in ``section``."""
    block = section[section.index(caption):].split("\n\n")[1]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in block.splitlines()[2:]]
    return {r[0]: r[1:] for r in rows}


def _figures(cell: str) -> list[float]:
    return [float(v) for v in re.findall(r"\d+(?:\.\d+)?", cell.replace("**", ""))]


def test_readme_results_quote_the_committed_run() -> None:
    """Results at a glance: each figure is pipeline/results/results.json's (and the paper's, pipeline.tables.PAPER)
    at the digits shown, so the README cannot drift from the committed run."""
    from pipeline.tables import PAPER

    results = json.loads((ROOT / "pipeline/results/results.json").read_text())
    section = _section(README.read_text(), "Results at a glance")
    sensor = _table_rows(section, "**Sensor**")
    maps = _table_rows(section, "**Map**")
    loop = _table_rows(section, "**Closed loop**")
    for lv in ("L0", "L1", "L2"):
        raw = results[lv]["naive"]  # the raw sensor rows are the same for every method
        assert _figures(sensor[lv][0]) == [round(100 * raw["HR_raw"], 1), PAPER["table4"][lv]["naive"][0]]
        assert _figures(sensor[lv][1]) == [round(100 * raw["SR_raw"], 1), PAPER["table4"][lv]["naive"][1]]
        assert _figures(sensor[lv][2]) == [round(raw["RMSE_raw_m"], 3), PAPER["table4"][lv]["naive"][2]]
        for cell, method in zip(maps[lv], ("naive", "gating", "drm"), strict=True):
            r = results[lv][method]
            paper = [PAPER["table5"][lv][method][0]] if method != "gating" else []
            assert _figures(cell) == [round(r["FOR"], 3), round(r["OR"], 3), *paper], (lv, method)
        for cell, method in zip(loop[lv], ("naive", "gating", "drm", "gt"), strict=True):
            r = results[lv][method]
            want = [r["successes"]] + ([round(r["stops_per_10m"], 2)] if method != "gt" else [])
            want += [PAPER["table5"][lv][method][3]] if method in ("naive", "drm") else []
            assert _figures(cell) == want, (lv, method)
