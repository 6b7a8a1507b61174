"""Provenance a clone can follow (issue 40 item 3): no tracked file names a folder of the machine that made
it, and the committed results name configs that live in the repository."""

from __future__ import annotations

import dataclasses
import json
import re
import shlex
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SYSTEM_ROOTS = {"tmp", "usr", "etc", "dev", "proc", "sys", "bin", "opt"}
"""First components of absolute paths that are the operating system's, not one machine's folders."""

TOPIC_ROOTS = re.compile(r"camera|device_\w+|image|info|tf|tf_static|a|robot|other")
"""First components of ROS / realsense topic names (``/camera/depth/image_rect_raw``, ``/device_0/sensor_0``),
which look like absolute paths but name no folder."""

ABSOLUTE = re.compile(r"""(?:^|(?<=[\s"'`(=,:\[]))/([A-Za-z_][\w.-]*)(?:/[\w.-]+)+""")
"""An absolute POSIX path of at least two components, starting a word or a quoted string."""

WINDOWS = re.compile(r"\b[A-Za-z]:\\(?:Users|home)\\", re.IGNORECASE)


def machine_folders(text: str) -> list[str]:
    """Absolute paths in ``text`` that name a machine's folder (not a system folder or a topic name)."""
    found = [m.group(0) for m in ABSOLUTE.finditer(text)
             if m.group(1) not in SYSTEM_ROOTS and not TOPIC_ROOTS.fullmatch(m.group(1))]
    return found + WINDOWS.findall(text)


def test_machine_folders_finds_what_it_must() -> None:
    # paths as the committed files had them before issue 40, and ones a test or a topic may name
    text = ('"dataset": "/work/exp21/v3-heldout", --cache /home/ann/cache `/Users/b/x.bag` and C:\\Users\\c\\d '
            "but not /tmp/x, /usr/lib/libLLVM.so, /camera/depth/image_rect_raw, 1/30 s, L2 / L0, ~/.cache/x")
    assert machine_folders(text) == ["/work/exp21/v3-heldout", "/home/ann/cache", "/Users/b/x.bag", "C:\\Users\\"]


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.skip(f"not a git checkout ({err}): the tracked files are unknown")
    return [ROOT / p for p in out.decode().split("\0") if p]


def test_no_tracked_text_file_names_a_machine_folder() -> None:
    bad = []
    for path in _tracked_files():
        rel = path.relative_to(ROOT)
        if rel.parts[0] == "tests" or not path.is_file():  # tests may name tmp and made-up paths
            continue
        raw = path.read_bytes()
        if b"\0" in raw[:8192]:  # binary (PNG, EXR, weights: the weights' metadata below)
            continue
        text = raw.decode("utf-8", errors="replace")
        bad += [f"{rel}:{text.count(chr(10), 0, text.find(p)) + 1}: {p}" for p in machine_folders(text)]
    assert not bad, "tracked files name folders of the machine they were made on:\n" + "\n".join(bad)


def _strings(value: object) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [s for v in value.values() for s in _strings(v)]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    return []


def test_weight_metadata_names_no_machine_folder() -> None:
    from glaresim.drm.weights import read_tensors

    weights = sorted((ROOT / "models").glob("*.safetensors"))
    assert weights, "models/ holds no weight file"
    for path in weights:
        _, meta = read_tensors(path)
        bad = []
        for key, value in meta.items():
            try:
                parsed = json.loads(value)
            except ValueError:
                parsed = value
            bad += [f"{key}: {p}" for s in _strings(parsed) for p in machine_folders(s)]
        assert not bad, f"{path.name}'s metadata names machine folders: {bad}"


def test_committed_results_command_runs_from_a_clone() -> None:
    """The results' command names a config in pipeline/configs/ that gives the run's recorded config."""
    import pipeline

    meta = json.loads((ROOT / "pipeline/results/results.json").read_text())["meta"]
    words = shlex.split(meta["command"])
    assert words[:2] == ["glaresim", "reproduce"]
    config_path = Path(words[words.index("--config") + 1])
    assert config_path.parts[:2] == ("pipeline", "configs") and (ROOT / config_path).is_file()
    config = pipeline.load_config("full", ROOT / config_path,
                                  sequences_per_level=int(words[words.index("--sequences") + 1]),
                                  nav_trials_per_level=int(words[words.index("--nav-trials") + 1]))
    assert config.to_dict() == meta["config"]
    assert f"- command: `{meta['command']}`" in (ROOT / "pipeline/results/README.md").read_text()


@pytest.fixture(scope="module")
def small_rebuild(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``pipeline.model``'s rebuild at toy sizes (about a minute on 2 cores)."""
    from pipeline.model import rebuild

    out = tmp_path_factory.mktemp("model")
    return out, rebuild(out, plan="small", log=lambda line: None)


def test_model_rebuild_small_runs_every_step(small_rebuild: tuple[Path, dict]) -> None:
    from glaresim.drm.weights import load_model, read_tensors
    from pipeline.model import PLANS

    out, result = small_rebuild
    plan = PLANS["small"]
    rebuilt = json.loads((out / "eval-rebuilt.json").read_text())
    shipped = json.loads((out / "eval-shipped.json").read_text())
    assert shipped["_meta"]["frames"] == rebuilt["_meta"]["frames"] == 4  # 2 scenes x 1 pose x burst 2
    for level in ("L0", "L2", "all"):
        row = result["levels"][level]
        assert row["rebuilt"] == rebuilt[level]["drm"]["auprc_valid"]
        assert row["shipped"] == shipped[level]["drm"]["auprc_valid"]
        assert row["difference"] == pytest.approx(row["rebuilt"] - row["shipped"], abs=1e-12)
    assert result["levels"]["L1"]["rebuilt"] is None  # no L1 frames in the small plan
    assert result["within_tolerance"] == (result["max_abs_difference"] <= 0.01)
    _, info = load_model(out / "drm.safetensors")
    assert info.refinement is not None and info.calibration is not None
    # the weights name their data by the plan's commands, not by this machine's folders
    _, meta = read_tensors(out / "drm.safetensors")
    def recorded(d) -> str:  # what train / refine / calibrate record of a folder: its job, not how it ran
        return f"{d.command().replace(' --workers 0', '')} (config hash {d.config_hash()[:12]})"

    assert json.loads(meta["info"])["dataset"] == recorded(plan.train[0])
    assert json.loads(meta["refinement"])["fit"]["datasets"] == [recorded(plan.fit)]
    assert json.loads(meta["calibration"])["fit"]["datasets"] == [recorded(plan.calibration)]
    assert str(out) not in json.dumps(meta)
    assert "| L0 |" in (out / "comparison.md").read_text()


def test_card_names_data_by_render_commands(small_rebuild: tuple[Path, dict]) -> None:
    from glaresim.drm.card import data_label, dataset_command
    from pipeline.model import PLANS

    out, result = small_rebuild
    fit = PLANS["small"].fit
    # the command back from the folder's dataset.json, with the config hash its frames carry
    recorded = json.loads((out / "data" / "fit" / "dataset.json").read_text())["config_hash"]
    assert recorded == fit.config_hash() == result["config_hashes"]["fit"]
    expected = fit.command().replace(" --workers 0", "")  # how it ran is not part of the job
    assert dataset_command(out / "data" / "fit") == f"`{expected}` (config hash {recorded[:12]})"
    assert data_label([str(out / "data" / "fit")]) == dataset_command(out / "data" / "fit")
    assert data_label(["/gone/v31-fit"]) == "`v31-fit` (a folder; its render command unknown)"
    assert data_label("glaresim render x --out y") == "`glaresim render x --out y`"


def test_model_card_gives_the_rebuilds_commands() -> None:
    """models/card-notes.md lists the full plan's commands as pipeline.model runs them, so they cannot drift."""
    from pipeline.model import PLANS

    notes = (ROOT / "models" / "card-notes.md").read_text()
    missing = [cmd for cmd in PLANS["full"].commands() if cmd not in notes]
    assert not missing, f"models/card-notes.md lacks the rebuild's commands: {missing}"
    card = (ROOT / "models" / "MODEL_CARD.md").read_text()
    assert "glaresim render corridor_L0 corridor_L1 corridor_L2 --frames 4 --stride 10 --burst 2 --seed 30-33" in card


def test_solid_glass_mode_is_part_of_the_job_and_its_command(tmp_path: Path) -> None:
    """``--ir-solid-glass thin`` changes the config hash and comes back from the folder's dataset.json, so a model
    card names such data by a command that renders it again; the default leaves command and hash as they were."""
    from glaresim import jobs
    from glaresim.dataset.provenance import render_command_of
    from glaresim.drm.card import dataset_command
    from glaresim.errors import ConfigError
    from glaresim.jobs.runner import job_config_hash
    from pipeline.model import DataSet

    base = jobs.emulator_config(64, 40)
    assert jobs.with_ir_solid_glass(base, None) is base
    thin = jobs.with_ir_solid_glass(base, "thin")
    assert thin.ir_solid_glass == "thin"
    h_base, h_thin = (job_config_hash(c, jobs.DEFAULT_PRODUCER) for c in (base, thin))
    assert h_base == job_config_hash(jobs.with_ir_solid_glass(base, "refract"), jobs.DEFAULT_PRODUCER)
    assert h_thin != h_base
    with pytest.raises(ConfigError, match="ir_solid_glass must be one of"):
        jobs.with_ir_solid_glass(base, "frosted")
    ds = DataSet("g", ("tabletop",), frames=1, seeds=(3,), stride=2, width=64, height=40, solid_glass="thin")
    assert ds.command() == ("glaresim render tabletop --frames 1 --stride 2 --seed 3 --width 64 --height 40 "
                            "--ir-solid-glass thin --out g")
    assert ds.config_hash() == h_thin
    # a folder's dataset.json as the render job writes it (the config's canonical JSON records the mode)
    from glaresim.dataset.format import jsonable

    folder = tmp_path / "g"
    folder.mkdir()
    (folder / "dataset.json").write_text(json.dumps({
        "config": jsonable(thin), "config_hash": h_thin, "specs": ["tabletop"], "frames_per_spec": 1, "seeds": [3],
        "stride": 2, "burst": 1}))
    job = render_command_of(folder)
    assert job is not None and job.solid_glass == "thin" and job.command == ds.command()
    assert dataset_command(folder) == f"`{ds.command()}` (config hash {h_thin[:12]})"


def test_rgb_direct_mode_is_part_of_the_job_and_its_command(tmp_path: Path) -> None:
    """``--rgb-direct lamp_pass`` changes the config hash and comes back from the folder's dataset.json; the default
    ('path') is left out of the hash, so every hash made before the option stays what it was."""
    from glaresim import jobs
    from glaresim.dataset.format import jsonable
    from glaresim.dataset.provenance import render_command_of
    from glaresim.drm.card import dataset_command
    from glaresim.errors import ConfigError
    from glaresim.jobs.runner import job_config_hash
    from glaresim.render.colour_isp import DIRECT_MODES
    from pipeline.model import DataSet

    assert DIRECT_MODES == ("path", "lamp_pass")  # glaresim render --rgb-direct spells the same choices out
    base = jobs.emulator_config(64, 40)
    assert jobs.with_rgb_direct(base, None) is base
    lamp = jobs.with_rgb_direct(base, "lamp_pass")
    assert lamp.rgb_camera.direct == "lamp_pass" and base.rgb_camera.direct == "path"
    assert dataclasses.replace(lamp.rgb_camera, direct="path") == base.rgb_camera  # nothing else changed
    assert "direct" not in jsonable(base)["rgb_camera"] and jsonable(lamp)["rgb_camera"]["direct"] == "lamp_pass"
    h_base, h_lamp = (job_config_hash(c, jobs.DEFAULT_PRODUCER) for c in (base, lamp))
    assert h_base == job_config_hash(jobs.with_rgb_direct(base, "path"), jobs.DEFAULT_PRODUCER)
    assert h_lamp != h_base
    with pytest.raises(ConfigError, match=r"ColourCameraConfig\.direct must be one of") as err:
        jobs.with_rgb_direct(base, "lamps")
    assert err.value.key == "rgb_camera.direct"
    with pytest.raises(ConfigError, match="its rgb_camera is None") as err:
        jobs.with_rgb_direct(dataclasses.replace(base, rgb_camera=None), "lamp_pass")
    assert err.value.key == "rgb_camera.direct"
    from jobs_helpers import PlaneConfig

    with pytest.raises(ConfigError, match="PlaneConfig cannot take one: it has no rgb_camera field") as err:
        jobs.with_rgb_direct(PlaneConfig(), "path")
    assert err.value.key == "rgb_camera.direct"

    ds = DataSet("c", ("tabletop",), frames=1, seeds=(3,), stride=2, width=64, height=40, solid_glass="thin",
                 rgb_direct="lamp_pass")
    assert ds.command() == ("glaresim render tabletop --frames 1 --stride 2 --seed 3 --width 64 --height 40 "
                            "--ir-solid-glass thin --rgb-direct lamp_pass --out c")
    both = jobs.with_rgb_direct(jobs.with_ir_solid_glass(base, "thin"), "lamp_pass")
    assert ds.config_hash() == job_config_hash(both, jobs.DEFAULT_PRODUCER) not in (h_base, h_lamp)
    plain = dataclasses.replace(ds, solid_glass=None, rgb_direct=None)
    assert "--rgb-direct" not in plain.command() and plain.config_hash() == h_base
    # a folder's dataset.json as the render job writes it (rgb_camera's canonical JSON records the mode)
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / "dataset.json").write_text(json.dumps({
        "config": jsonable(both), "config_hash": ds.config_hash(), "specs": ["tabletop"], "frames_per_spec": 1,
        "seeds": [3], "stride": 2, "burst": 1}))
    job = render_command_of(folder)
    assert job is not None and (job.solid_glass, job.rgb_direct) == ("thin", "lamp_pass")
    assert job.command == ds.command()
    assert dataset_command(folder) == f"`{ds.command()}` (config hash {ds.config_hash()[:12]})"


def test_cli_render_rgb_direct_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """``glaresim render --rgb-direct lamp_pass`` records the mode; the command read back from the folder, run
    again, is the same job (a different config would be refused); without the flag the command omits it. The
    frames come from a plane producer at the emulator config's size, so nothing is rendered."""
    from glaresim import jobs
    from glaresim.cli import main
    from glaresim.dataset.provenance import render_command_of
    from glaresim.drm.card import dataset_command
    from glaresim.jobs.runner import job_config_hash

    producer = "jobs_helpers:emulator_plane_frame"
    how = ["--workers", "0", "--producer", producer, "--progress", "off"]
    monkeypatch.chdir(tmp_path)
    for name, flags, direct in (("lamp", ["--rgb-direct", "lamp_pass"], "lamp_pass"), ("plain", [], None)):
        args = ["render", "plane", "--frames", "1", "--width", "64", "--height", "40", "--out", name]
        assert main([*args, *flags, *how]) == 0
        assert "rendered 1 frames (0 already done) of 1" in capsys.readouterr().out
        info = json.loads((tmp_path / name / "dataset.json").read_text())
        assert info["config"]["rgb_camera"].get("direct") == direct
        config = jobs.with_rgb_direct(jobs.emulator_config(64, 40), direct)
        assert info["config_hash"] == job_config_hash(config, producer)
        job = render_command_of(tmp_path / name)
        assert job is not None and job.rgb_direct == direct and job.config_hash == info["config_hash"]
        assert ("--rgb-direct lamp_pass" in job.command) == (direct is not None)
        assert "not what this glaresim" not in dataset_command(tmp_path / name)
        words = shlex.split(job.command)
        assert words[:2] == ["glaresim", "render"]
        assert main([*words[1:], *how]) == 0
        assert "rendered 0 frames (1 already done) of 1" in capsys.readouterr().out
    # a config factory whose config has no colour camera: a one-line error naming the key
    assert main(["render", "plane", "--frames", "1", "--out", "x", "--config-factory", "jobs_helpers:plane_config",
                 "--rgb-direct", "lamp_pass", *how]) == 2
    assert "rgb_camera.direct 'lamp_pass' needs a config with a colour camera model" in capsys.readouterr().err
