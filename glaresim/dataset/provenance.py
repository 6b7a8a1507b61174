"""How a weight file or report names the data it was made from: the ``glaresim render`` command that
renders a dataset folder (read from its ``dataset.json``), never the folder's absolute path on the machine
that made it, so a clone can follow the provenance (issue 40)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

__all__ = ["DatasetJob", "dataset_record", "render_command", "render_command_of", "seed_arg"]


def seed_arg(seeds: Sequence[int]) -> str:
    """``glaresim render --seed`` of a seed list: ``3``, ``0-9`` or ``0,4,7``."""
    s = [int(v) for v in seeds]
    if len(s) > 1 and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}-{s[-1]}"
    return ",".join(str(v) for v in s)


def render_command(specs: Sequence[str], frames: int, seeds: Sequence[int], *, width: int, height: int,
                   stride: int = 1, burst: int = 1, spp: int | None = None, solid_glass: str | None = None,
                   rgb_direct: str | None = None, out: str = "DATA") -> str:
    """The ``glaresim render`` command line of a job (what a model card names its data by); ``solid_glass``
    its ``--ir-solid-glass``, ``rgb_direct`` its ``--rgb-direct`` (None: the emulator's default, left out)."""
    words = ["glaresim render", *specs, f"--frames {frames}"]
    words += [f"--stride {stride}"] if stride != 1 else []
    words += [f"--burst {burst}"] if burst != 1 else []
    words += [f"--seed {seed_arg(seeds)}", f"--width {width} --height {height}"]
    words += [f"--spp {spp}"] if spp is not None else []
    words += [f"--ir-solid-glass {solid_glass}"] if solid_glass is not None else []
    words += [f"--rgb-direct {rgb_direct}"] if rgb_direct is not None else []
    return " ".join([*words, f"--out {out}"])


class DatasetJob(NamedTuple):
    """What a dataset folder's ``dataset.json`` says of the job that rendered it."""

    command: str
    """The ``glaresim render`` command that renders it into a folder of its name."""
    config_hash: str
    width: int
    height: int
    spp: int | None
    producer: str | None
    """The frame producer it recorded (None: the default one)."""
    solid_glass: str | None = None
    """Its ``--ir-solid-glass`` (``EmulatorConfig.ir_solid_glass`` where the config records one; None: the
    default)."""
    rgb_direct: str | None = None
    """Its ``--rgb-direct`` (``ColourCameraConfig.direct`` where the config's ``rgb_camera`` records one; None:
    the default)."""


def render_command_of(folder: str | Path) -> DatasetJob | None:
    """The job that rendered dataset ``folder`` (its command and recorded config hash first), from its
    ``dataset.json``; None where there is no readable one."""
    folder = Path(folder)
    try:
        info = json.loads((folder / "dataset.json").read_text())
        sensor = info["config"]["sensor"]
        width, height, spp = int(sensor["width"]), int(sensor["height"]), info["config"].get("spp")
        glass = info["config"].get("ir_solid_glass")  # recorded only where not the default
        camera = info["config"].get("rgb_camera")  # absent where None (revision 5)
        direct = camera.get("direct") if isinstance(camera, dict) else None  # recorded only where not the default
        cmd = render_command(info["specs"], int(info["frames_per_spec"]), info.get("seeds") or [info["seed"]],
                             width=width, height=height, stride=int(info.get("stride", 1)),
                             burst=int(info.get("burst", 1)), spp=spp, solid_glass=glass, rgb_direct=direct,
                             out=folder.name)
        return DatasetJob(cmd, str(info["config_hash"]), width, height, spp, info.get("producer"), glass, direct)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def dataset_record(folder: str | Path) -> str:
    """What metadata records of a dataset folder: its render command and config hash (``render_command_of``)
    where its ``dataset.json`` says, else the folder's name alone; never an absolute path."""
    job = render_command_of(folder)
    return f"{job.command} (config hash {job.config_hash[:12]})" if job is not None else Path(folder).name
