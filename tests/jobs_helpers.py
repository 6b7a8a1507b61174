"""A cheap, deterministic frame producer for the job and dataset tests (analytic frames of a plane).

The camera looks at a fronto-parallel wall whose distance grows with the frame index:
z = 2.0 + 0.01 * frame_index metres. Measured depth is the exact depth plus Gaussian noise, a random
rectangle of holes and a patch of +0.5 m spikes, all drawn from glaresim.jobs.frame_seed, so a frame
depends only on (spec, seed, frame_index, config). ``GLARESIM_TEST_FRAME_DELAY_S`` slows each frame down
(for the kill test).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from glaresim.frame import Frame, Intrinsics
from glaresim.jobs import frame_seed
from glaresim.labels import compute_labels

PLANE_Z0_M = 2.0
PLANE_STEP_M = 0.01
SPIKE_M = 0.5


@dataclass(frozen=True)
class PlaneConfig:
    """Config of the test producer."""

    width: int = 64
    """Image width, px."""
    height: int = 48
    """Image height, px."""
    noise_m: float = 0.004
    """Depth noise standard deviation, metres."""


def plane_depth_m(frame_index: int) -> float:
    """Exact wall distance of a frame, metres."""
    return PLANE_Z0_M + PLANE_STEP_M * frame_index


def plane_frame(spec: str, seed: int, frame_index: int, config: PlaneConfig) -> Frame:
    delay = float(os.environ.get("GLARESIM_TEST_FRAME_DELAY_S", "0"))
    if delay > 0:
        time.sleep(delay)
    rng = np.random.default_rng(frame_seed(seed, frame_index))
    h, w = config.height, config.width
    intr = Intrinsics.from_hfov(w, h, 87.0)
    gt = np.full((h, w), plane_depth_m(frame_index), np.float32)
    depth = (gt + rng.normal(0.0, config.noise_m, (h, w))).astype(np.float32)
    y0, x0 = rng.integers(0, h // 2), rng.integers(0, w // 2)
    depth[y0:y0 + h // 4, x0:x0 + w // 4] = 0.0
    depth[-4:, -6:] = gt[-4:, -6:] + SPIKE_M
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    ir_l = rng.integers(0, 256, (h, w), dtype=np.uint8)
    ir_r = np.roll(ir_l, -3, axis=1)
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = -1.0
    material = np.ones((h, w), np.int32)
    material[: h // 2] = 2
    pose = np.eye(4)
    pose[0, 3] = 0.05 * frame_index
    level = "L1" if "gloss" in spec else "L0"
    return Frame(depth_m=depth, intrinsics=intr, T_world_from_camera=pose, timestamp_s=frame_index / 30.0,
                 rgb=rgb, ir_left=ir_l, ir_right=ir_r, depth_gt_m=gt, labels=compute_labels(depth, gt),
                 extras={"normals_cam": normals, "material_id": material},
                 meta={"scene": spec, "glare_level": level, "source": "tests.plane"})


def emulator_plane_frame(spec: str, seed: int, frame_index: int, config) -> Frame:
    """``plane_frame`` at the size of an ``EmulatorConfig``'s sensor: a producer for tests of the flags that
    ``glaresim render`` applies to the default config factory's config, without rendering."""
    return plane_frame(spec, seed, frame_index, PlaneConfig(width=config.sensor.width, height=config.sensor.height))


def plane_dataset(root, scenes: tuple[str, ...] = ("plane", "gloss"), frames: int = 3,
                  config: PlaneConfig = PlaneConfig()) -> Path:
    """Render a data set folder of ``plane_frame`` scenes in this process (one seed each); returns ``root``."""
    from glaresim.jobs import render_dataset

    render_dataset(list(scenes), root, frames, config, workers=0, producer="jobs_helpers:plane_frame",
                   progress="off")
    return Path(root)


def train_tiny(datasets, out, *extra: str) -> Path:
    """``glaresim train DATASETS --out OUT`` for one step on half the scenes (a weight file, not a model)."""
    from glaresim import cli

    args = ["train", *map(str, datasets), "--out", str(out), "--epochs", "1", "--batch-size", "2",
            "--max-steps", "1", "--val-fraction", "0.5", *extra]
    assert cli.main(args) == 0
    return Path(out)


def plane_config(width: int, height: int, spp: int | None = None) -> PlaneConfig:
    """Config factory for ``glaresim render --config-factory`` (spp is not used by the plane)."""
    return PlaneConfig(width=width, height=height)


TEMPORAL_OFFSET_M = 0.2
"""How far the known-wrong patch of ``temporal_plane_frame``'s reference lies in front of D*."""


def temporal_plane_frame(spec: str, seed: int, frame_index: int, config: PlaneConfig) -> Frame:
    """``plane_frame`` plus a temporal reference with known answers (``extras['depth_ref_temporal_m']``):
    D* everywhere except three 4 x 6 patches in the bottom rows (never holes): columns -6: (the +0.5 m spike
    patch) take the measured depth (a stable artefact the reference keeps), columns 0-5 are 0 (unknown),
    columns 10-15 are D* - TEMPORAL_OFFSET_M (a wrong reference: spikes against it)."""
    frame = plane_frame(spec, seed, frame_index, config)
    ref = frame.depth_gt_m.copy()
    ref[-4:, -6:] = frame.depth_m[-4:, -6:]
    ref[-4:, :6] = 0.0
    ref[-4:, 10:16] -= TEMPORAL_OFFSET_M
    return replace(frame, extras={**frame.extras, "depth_ref_temporal_m": ref})
