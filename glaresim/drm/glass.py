"""The glass head (issue 42): per pixel, P(the first surface is transparent) and that surface's depth.

A small network of its own (``GlassNet``), DRM-Net's depthwise-separable U-Net blocks
(``glaresim.drm.model``) at a fraction of the width, trained only on synthetic frames and run on a CPU
through onnxruntime (``GlassHead``), like ``glaresim.drm.infer.Reliability`` runs DRM-Net. ClearGrasp
(Sajjan et al. 2020) is the anchor: a transparent-object mask, then the surface depth completed from
the opaque depth around it.

- Input (``glass_input``), at 320x240: RGB (3 channels, ``(rgb - 0.5) / 0.25`` as DRM-Net's), the
  measured depth (1, scaled as DRM-Net's ``InputNorm``: 0 where invalid (outside 0.17-10 m), else
  ``0.2 + 0.8 D / 10``) and its validity (1, 1 = the camera has a depth in 0.17-10 m).
- Network (``GlassConfig``): a stride-2 stem conv, three strided depthwise-separable encoder blocks (four
  levels below the input: 160x120 down to 20x15), three decoder blocks with skips back to 160x120, two 1x1
  heads; 15,266 parameters. It predicts at 160x120, which is what keeps it cheap: the network pass took
  0.17x DRM-Net's in the same run (benchmarks/bench_drm.py, 2 threads; at stride 1 it took 0.7x).
- Output: the logit of P(glass), and the log-depth residual r of the first surface against an in-filled
  copy F of the measured depth (``fill_depth_m``: log-depth normalised convolution over wide boxes), so
  that surface depth = F exp(r), |r| <= ``max_log_residual``. A pane's depth is usually near the frame
  around it, while the camera reads what is behind it, or nothing. ``GlassHead`` brings both to the frame's
  size bilinearly.
- Targets (``glass_targets``): glass = ``extras['material_id'] == 4`` (``glaresim.frame.MATERIAL_CLASSES``)
  and the first surface's depth = ``depth_gt_m``, the exact pass's depth, which stops at glass panes
  (tests/test_glass_head.py checks it on a glass_partition frame: nearer than the measured depth behind
  the pane).
- Loss: BCE of the logit with a per-batch ``pos_weight`` (negatives / positives, clipped to
  ``max_pos_weight``) + ``dice_weight`` x soft Dice of P(glass), + ``depth_weight`` x L1 of log depth
  inside the glass (where the exact depth and the fill exist).
- ``train_glass(datasets, out, ...)`` reads the dataset shards the DRM trainer reads
  (``glaresim.dataset.DatasetReader``), resizes as ``glaresim.dataset.DRMDataset`` does, holds out
  scenes with ``glaresim.drm.train.split_by_scene``, and is deterministic with its seed on CPU. Weights:
  safetensors (``glaresim-glass-v1``) with the config, the data's render commands
  (``glaresim.dataset.provenance``) and the metrics in the metadata.
- ``evaluate_glass`` / ``GlassAccumulator``: AUPRC of P(glass) over all pixels, the base rate, the surface
  depth's MAE inside the glass against the reference, and the camera's own MAE there (``glaresim drm
  glass-eval``, and the validate report's ``glass`` block on real ClearGrasp frames).
"""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import Dataset

from glaresim.costmap.glass import GlassEstimate
from glaresim.dataset.torch_dataset import resize_nearest, resize_rgb
from glaresim.drm.model import (
    INPUT_HW,
    DecoderBlock,
    InputNorm,
    SeparableBlock,
    _conv_norm,
    fused_conv_params,
    init_convs,
    unet_features,
)
from glaresim.drm.weights import check_state, file_sha256, read_tensors, read_weight_file, state_sha256, write_tensors
from glaresim.errors import ConfigError, DatasetError, ModelError
from glaresim.frame import MATERIAL_CLASSES, Frame
from glaresim.metrics import PRHistogram

__all__ = [
    "FORMAT",
    "GLASS_CLASS",
    "GlassAccumulator",
    "GlassConfig",
    "GlassDataset",
    "GlassHead",
    "GlassNet",
    "GlassTrainResult",
    "GlassWeightInfo",
    "default_glass_path",
    "evaluate_glass",
    "evaluate_glass_directory",
    "fill_at_output",
    "fill_depth_m",
    "glass_input",
    "glass_loss",
    "glass_onnx_bytes",
    "glass_targets",
    "load_glass",
    "save_glass",
    "train_glass",
]

log = logging.getLogger("glaresim.drm.glass")

FORMAT = "glaresim-glass-v1"
"""Value of the ``format`` metadata key of a glass-head weight file."""
GLASS_CLASS = MATERIAL_CLASSES["glass"]
"""``material_id`` of glass / transparent surfaces (4)."""
INPUT_NAME = "input"
"""Name of the ONNX graph input: (N, 5, H, W) float32 from ``glass_input``."""
OUTPUT_NAMES = ("p_glass", "log_residual")
"""Names of the ONNX graph outputs: (N, 1, H, W) P(glass) and the log-depth residual r."""
_LOG_EPS_M = 1e-3
"""Depths are clamped to at least this (metres) before a logarithm."""


@dataclass(frozen=True)
class GlassConfig:
    """Architecture and input handling of ``GlassNet`` (stored with the weights)."""

    stem_channels: int = 8
    """Stem conv3x3 output channels (DRM-Net: 16)."""
    stem_stride: int = 2
    """Stride of the stem conv: 2 = the network works and predicts at half the input's resolution (160x120),
    which is what keeps it within 5 ms of DRM-Net (at stride 1 it cost 0.7x DRM-Net's time: the full-size
    layers are memory-bound whatever their width)."""
    encoder_channels: tuple[int, ...] = (24, 48, 64)
    """Output channels of the encoder blocks, each at half the previous resolution (DRM-Net: 32-128); with the
    strided stem, four levels below the input: 160x120, 80x60, 40x30, 20x15."""
    decoder_channels: tuple[int, ...] = (48, 24, 8)
    """Output channels of the decoder blocks, back up to the stem's resolution (DRM-Net: 96-16). At these
    widths the network has 15,266 parameters; the widths below 160x120 cost little time (8 / 32-64-96 /
    64-32-8: 26,666 parameters, 1.25x the time)."""
    batch_norm: bool = True
    """Batch norm after the stem and every pointwise conv (folded away in the ONNX graph)."""
    input_hw: tuple[int, int] = INPUT_HW
    """(H, W) the inputs are resized to (DRM-Net's 240x320)."""
    norm: InputNorm = field(default_factory=lambda: InputNorm(temporal=False))
    """RGB and depth scaling (DRM-Net's ``InputNorm``; its temporal channel is not used)."""
    fill_windows_px: tuple[int, ...] = (9, 31)
    """Box sides (pixels at ``output_hw``) of the in-fill's normalised convolutions, narrow first: a pixel
    takes the narrowest box that holds valid depth (``fill_depth_m``)."""
    max_log_residual: float = 1.5
    """|r| bound of the log-depth residual (r = bound tanh(raw)): surface depth in [F / e^1.5, F e^1.5]."""

    def __post_init__(self) -> None:
        if len(self.decoder_channels) != len(self.encoder_channels):
            msg = (f"GlassConfig needs one decoder block per encoder block, got {len(self.encoder_channels)} "
                   f"encoder and {len(self.decoder_channels)} decoder channels")
            raise ConfigError(msg, key="decoder_channels")
        if self.stem_stride not in (1, 2):
            msg = f"GlassConfig.stem_stride must be 1 or 2, got {self.stem_stride}"
            raise ConfigError(msg, key="stem_stride")
        div = self.stem_stride * 2 ** len(self.encoder_channels)
        if len(self.input_hw) != 2 or self.input_hw[0] % div or self.input_hw[1] % div:
            msg = f"GlassConfig.input_hw must be two positive multiples of {div}, got {self.input_hw}"
            raise ConfigError(msg, key="input_hw")
        if not self.fill_windows_px or any(k < 1 for k in self.fill_windows_px):
            msg = f"GlassConfig.fill_windows_px must be positive box sides, got {self.fill_windows_px}"
            raise ConfigError(msg, key="fill_windows_px")
        if not self.max_log_residual > 0:
            msg = f"GlassConfig.max_log_residual must be > 0, got {self.max_log_residual}"
            raise ConfigError(msg, key="max_log_residual")

    @property
    def output_hw(self) -> tuple[int, int]:
        """(H, W) of the network's outputs: ``input_hw`` / ``stem_stride``."""
        return (self.input_hw[0] // self.stem_stride, self.input_hw[1] // self.stem_stride)

    def to_dict(self) -> dict:
        """JSON-serialisable form (stored in the weight file)."""
        d = asdict(self)
        for key in ("encoder_channels", "decoder_channels", "input_hw", "fill_windows_px"):
            d[key] = list(d[key])
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GlassConfig:
        """Inverse of ``to_dict``; raises KeyError/TypeError/ValueError on a malformed dict."""
        d = dict(d)
        for key in ("encoder_channels", "decoder_channels", "input_hw", "fill_windows_px"):
            d[key] = tuple(int(c) for c in d[key])
        d["norm"] = InputNorm(**d["norm"])
        return cls(**d)


class GlassNet(nn.Module):
    """(N, 5, H, W) ``glass_input`` -> (logit of P(glass), log-depth residual r), each (N, 1, H, W).

    DRM-Net's layout (stem conv3x3, four strided depthwise-separable encoder blocks, four decoder blocks
    with skips; ``glaresim.drm.model``) at the widths of ``GlassConfig``, with two 1x1 heads.
    """

    def __init__(self, config: GlassConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else GlassConfig()
        c = self.config
        self.stem = _conv_norm(5, c.stem_channels, 3, c.batch_norm, stride=c.stem_stride)
        chans = [c.stem_channels, *c.encoder_channels]
        self.encoder = nn.ModuleList(
            SeparableBlock(chans[i], chans[i + 1], stride=2, batch_norm=c.batch_norm)
            for i in range(len(c.encoder_channels))
        )
        skips = chans[:-1][::-1]
        dec_in = [chans[-1], *c.decoder_channels[:-1]]
        self.decoder = nn.ModuleList(
            DecoderBlock(dec_in[i], skips[i], c.decoder_channels[i], batch_norm=c.batch_norm)
            for i in range(len(c.decoder_channels))
        )
        self.head_glass = nn.Conv2d(c.decoder_channels[-1], 1, 1, bias=True)
        self.head_depth = nn.Conv2d(c.decoder_channels[-1], 1, 1, bias=True)
        init_convs(self)
        nn.init.normal_(self.head_glass.weight, std=0.01)
        nn.init.normal_(self.head_depth.weight, std=0.01)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, 5, H, W) -> (logit, r in [-max_log_residual, max_log_residual]), each (N, 1, H / s, W / s) with
        s = ``stem_stride``."""
        if x.ndim != 4 or x.shape[1] != 5:
            msg = f"GlassNet input must have shape (N, 5, H, W), got {tuple(x.shape)}"
            raise ConfigError(msg, key="input")
        div = self.config.stem_stride * 2 ** len(self.encoder)
        if x.shape[2] % div or x.shape[3] % div:
            msg = f"GlassNet input height and width must be divisible by {div}, got {tuple(x.shape[2:])}"
            raise ConfigError(msg, key="input")
        y = unet_features(x, self.stem, self.encoder, self.decoder)
        return self.head_glass(y), self.config.max_log_residual * torch.tanh(self.head_depth(y))


# -- inputs and targets ---------------------------------------------------------------------------------------
def _valid(depth_m: np.ndarray, norm: InputNorm) -> np.ndarray:
    return (depth_m >= np.float32(norm.depth_min_m)) & (depth_m <= np.float32(norm.depth_max_m))


def fill_depth_m(depth_m: np.ndarray, norm: InputNorm, windows_px: Sequence[int]) -> np.ndarray:
    """The in-filled depth F the surface depth is a residual on: (H, W) float32 metres, > 0 everywhere.

    Per box side k (narrow first), the normalised convolution of log depth over the valid pixels,
    exp(box_k(v ln D) / box_k(v)); a pixel takes the narrowest box holding any valid depth, then the
    median of the frame's valid depth, then 1 m where the frame has none.

    Args:
        depth_m: (H, W) float32 metres, 0 = invalid (outside the ``norm`` range: invalid).
    """
    import cv2

    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if d.ndim != 2:
        msg = f"depth_m must have shape (H, W), got {d.shape}"
        raise ConfigError(msg, key="depth_m")
    v = _valid(d, norm).astype(np.float32)
    if not v.any():
        return np.ones_like(d)
    logd = np.where(v > 0, np.log(np.maximum(d, _LOG_EPS_M)), 0.0).astype(np.float32)
    out = np.full(d.shape, np.float32(np.median(logd[v > 0])), np.float32)
    done = np.zeros(d.shape, bool)
    for k in windows_px:
        num = cv2.blur(logd * v, (int(k), int(k)), borderType=cv2.BORDER_CONSTANT)
        den = cv2.blur(v, (int(k), int(k)), borderType=cv2.BORDER_CONSTANT)
        take = ~done & (den > 1e-6)
        out[take] = num[take] / den[take]
        done |= take
    return np.exp(out).astype(np.float32)


def glass_input(rgb: np.ndarray, depth_m: np.ndarray, norm: InputNorm) -> np.ndarray:
    """(5, H, W) float32 network input from inputs already at the network's size.

    Args:
        rgb: (H, W, 3) float32 in [0, 1].
        depth_m: (H, W) float32 metres, 0 = invalid.
    Returns:
        channels (rgb - mean) / std (3), the depth channel of ``InputNorm`` (1), validity 0/1 (1).
    """
    rgb = np.asarray(rgb, dtype=np.float32)
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[:2] != d.shape:
        msg = f"rgb must have shape (H, W, 3) and depth_m (H, W) of the same H, W, got {rgb.shape} and {d.shape}"
        raise ConfigError(msg, key="input")
    f32 = np.float32
    valid = _valid(d, norm)
    x = np.zeros((5, *d.shape), np.float32)
    x[:3] = ((np.clip(rgb, 0.0, 1.0) - f32(norm.rgb_mean)) / f32(norm.rgb_std)).transpose(2, 0, 1)
    x[3] = np.where(valid, f32(norm.valid_offset) + f32(1.0 - norm.valid_offset) * d / f32(norm.depth_max_m),
                    f32(0.0))
    x[4] = valid
    return x


def _frame_planes(frame: Frame, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(rgb (h, w, 3) float32 in [0, 1], depth (h, w) float32) of ``frame`` at ``size`` = (w, h), resized
    as ``glaresim.dataset.DRMDataset`` resizes its items (area / nearest); no RGB = a black image."""
    if frame.rgb is None:
        rgb = np.zeros((size[1], size[0], 3), np.float32)
    else:
        rgb = resize_rgb(frame.rgb, size)
    depth = resize_nearest(np.ascontiguousarray(frame.depth_m, dtype=np.float32), size)
    return rgb, depth


def fill_at_output(depth_m: np.ndarray, config: GlassConfig) -> np.ndarray:
    """The in-fill F (``fill_depth_m``) at the network's ``output_hw`` of a depth at its ``input_hw``
    (nearest-sampled to the output size first)."""
    size = (int(config.output_hw[1]), int(config.output_hw[0]))
    small = resize_nearest(np.ascontiguousarray(depth_m, dtype=np.float32), size)
    return fill_depth_m(small, config.norm, config.fill_windows_px)


def glass_targets(frame: Frame, *, path: Path | str | None = None, frame_id: str | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(glass (H, W) bool, first-surface depth (H, W) float32 metres, 0 = no surface) of a synthetic frame.

    glass = ``extras['material_id'] == 4``; depth = ``depth_gt_m`` (the exact pass's, which ends at panes).

    Raises:
        DatasetError: the frame has no ``material_id`` (a real frame: use its mask) or no ``depth_gt_m``,
            or they do not have the depth's shape; the message names ``path`` and ``frame_id``.
    """
    where = frame_id if frame_id is not None else frame.meta.get("frame_index")
    material = frame.extras.get("material_id")
    if material is None:
        msg = ("frame has no extras['material_id']: glass targets need the emulator's material classes "
               "(a real frame has none; score it against its transparent mask instead)")
        raise DatasetError(msg, path=path, key="material_id", frame=where)
    if frame.depth_gt_m is None:
        msg = "frame has no depth_gt_m: glass targets need the exact first-surface depth"
        raise DatasetError(msg, path=path, key="depth_gt_m", frame=where)
    for key, value in (("material_id", material), ("depth_gt_m", frame.depth_gt_m)):
        if np.shape(value) != frame.shape:
            msg = f"{key} has shape {np.shape(value)}, the depth {frame.shape}"
            raise DatasetError(msg, path=path, key=key, frame=where)
    return np.asarray(material) == GLASS_CLASS, np.asarray(frame.depth_gt_m, dtype=np.float32)


def glass_item(frame: Frame, config: GlassConfig, *, frame_id: str, path: Path | None = None) -> dict[str, Any]:
    """One training item of a synthetic frame: inputs at the network's ``input_hw``, targets at its
    ``output_hw``.

    Keys: ``rgb`` (3, h, w) float32 in [0, 1], ``depth_m`` (1, h, w) (input size); ``glass`` (1, h', w') 0/1,
    ``depth_gt_m`` (1, h', w') (output size); ``scene``, ``glare_level``, ``frame_id``. Targets are resized
    from the native frame by centred nearest sampling, like the depth.
    """
    size = (int(config.input_hw[1]), int(config.input_hw[0]))
    out_size = (int(config.output_hw[1]), int(config.output_hw[0]))
    glass, gt = glass_targets(frame, path=path, frame_id=frame_id)
    rgb, depth = _frame_planes(frame, size)
    return {
        "rgb": torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))),
        "depth_m": torch.from_numpy(depth)[None],
        "glass": torch.from_numpy(resize_nearest(glass.astype(np.float32), out_size))[None],
        "depth_gt_m": torch.from_numpy(resize_nearest(np.ascontiguousarray(gt), out_size))[None],
        "scene": str(frame.meta.get("scene", "")),
        "glare_level": str(frame.meta.get("glare_level") or ""),
        "frame_id": frame_id,
    }


class GlassDataset(Dataset):
    """Glass-head training items (``glass_item``) of a rendered dataset folder, at the network's size.

    ``reader`` is the folder's ``glaresim.dataset.DatasetReader`` (``split_by_scene`` reads the scenes of
    its records without decoding frames, as for ``DRMDataset``).
    """

    def __init__(self, source: str | Path, config: GlassConfig | None = None, *, cache: bool = False,
                 check_checksums: bool = True) -> None:
        from glaresim.dataset.reader import DatasetReader

        self.reader = DatasetReader(source, check_checksums=check_checksums)
        self.config = config if config is not None else GlassConfig()
        self._cache: dict[int, dict[str, Any]] | None = {} if cache else None

    def __len__(self) -> int:
        return len(self.reader)

    def __getitem__(self, index: int) -> dict[str, Any]:
        index = int(index)
        if self._cache is not None and index in self._cache:
            return self._cache[index]
        rec = self.reader.record(index)
        frame = self.reader.frame(rec.frame_id)
        item = glass_item(frame, self.config, frame_id=rec.frame_id, path=self.reader.path(rec.frame_id))
        if self._cache is not None:
            self._cache[index] = item
        return item


# -- loss and training ----------------------------------------------------------------------------------------
def _batch(items: Sequence[Mapping[str, Any]], config: GlassConfig) -> tuple[torch.Tensor, ...]:
    """(input (N, 5, h, w), then at the output size: fill F, glass, depth_gt_m (N, 1, h', w')) of items."""
    xs, fills = [], []
    for it in items:
        rgb = it["rgb"].numpy().transpose(1, 2, 0)
        depth = it["depth_m"][0].numpy()
        xs.append(glass_input(rgb, depth, config.norm))
        fills.append(fill_at_output(depth, config)[None])
    x = torch.from_numpy(np.stack(xs))
    fill = torch.from_numpy(np.stack(fills))
    return x, fill, torch.stack([it["glass"] for it in items]), torch.stack([it["depth_gt_m"] for it in items])


def glass_loss(logit: torch.Tensor, log_residual: torch.Tensor, fill_m: torch.Tensor, glass: torch.Tensor,
               depth_gt_m: torch.Tensor, *, dice_weight: float = 1.0, depth_weight: float = 1.0,
               max_pos_weight: float = 50.0) -> tuple[torch.Tensor, dict[str, float]]:
    """The training loss of a batch; all (N, 1, h, w).

    BCE(logit, glass) with pos_weight = clip(negatives / positives, 1, max_pos_weight) of the batch, plus
    ``dice_weight`` (1 - soft Dice of sigmoid(logit)), plus ``depth_weight`` x mean |ln F + r - ln D*| over
    the glass pixels with D* > 0 (0 when there are none).

    Returns:
        (loss, {'bce', 'dice', 'depth_l1'} as floats).
    """
    pos = float(glass.sum())
    neg = float(glass.numel()) - pos
    pos_weight = torch.tensor(min(max(neg / max(pos, 1.0), 1.0), max_pos_weight), dtype=logit.dtype)
    bce = F.binary_cross_entropy_with_logits(logit, glass, pos_weight=pos_weight)
    p = torch.sigmoid(logit)
    dice = 1.0 - (2.0 * (p * glass).sum() + 1.0) / (p.sum() + glass.sum() + 1.0)
    mask = (glass > 0.5) & (depth_gt_m > 0)
    if bool(mask.any()):
        err = (torch.log(fill_m.clamp_min(_LOG_EPS_M)) + log_residual - torch.log(depth_gt_m.clamp_min(_LOG_EPS_M)))
        depth_l1 = err.abs()[mask].mean()
    else:
        depth_l1 = log_residual.sum() * 0.0
    loss = bce + dice_weight * dice + depth_weight * depth_l1
    return loss, {"bce": float(bce.detach()), "dice": float(dice.detach()), "depth_l1": float(depth_l1.detach())}


@dataclass
class GlassTrainResult:
    """What ``train_glass`` returns."""

    model: GlassNet
    """The trained network (eval mode), as saved."""
    history: list[dict]
    """One record per epoch: losses, validation AUPRC, base rate and depth MAE."""
    out_path: Path
    """The weight file written."""
    steps: int
    """Optimizer steps taken."""


def _augment(item: Mapping[str, Any], gen: torch.Generator, hflip_p: float) -> dict[str, Any]:
    """DRM's photometric jitter of ``rgb`` (``glaresim.drm.train.augment_item``), then a horizontal flip of
    every image of the item with probability ``hflip_p``."""
    from glaresim.drm.train import TrainConfig, augment_item

    out = augment_item(item, TrainConfig(hflip_p=0.0), gen)
    if float(torch.rand((), generator=gen)) < hflip_p:
        out = {k: torch.flip(v, dims=[-1]) if isinstance(v, torch.Tensor) else v for k, v in out.items()}
    return out


def train_glass(
    datasets: Sequence[str | Path],
    out: str | Path,
    epochs: int = 20,
    batch_size: int = 8,
    seed: int = 0,
    max_steps: int | None = None,
    *,
    lr: float = 2e-3,
    weight_decay: float = 1e-4,
    val_fraction: float = 0.2,
    dice_weight: float = 1.0,
    depth_weight: float = 1.0,
    hflip_p: float = 0.5,
    config: GlassConfig | None = None,
    cache: bool = False,
    progress: str = "auto",
    info: Mapping[str, Any] | None = None,
    resume: bool = True,
) -> GlassTrainResult:
    """Train ``GlassNet`` on rendered dataset folders and write its weights to ``out``.

    Frames are pooled over ``datasets`` and split by scene instance (``glaresim.drm.train.split_by_scene``,
    ``val_fraction`` of the scenes per glare level held out; 0: no validation). AdamW at ``lr`` with
    cosine decay to 5 % over the steps; batches drawn in an order seeded by (seed, epoch), augmentation by
    (seed, epoch, step), ``torch.use_deterministic_algorithms`` on CPU: the same seed gives the same bytes.
    After each epoch the weights and the optimizer state go to ``<out>.ckpt/last.safetensors`` (no pickle);
    with ``resume`` a run continues from there, to the same bytes as an uninterrupted run.

    Raises:
        ConfigError: no dataset, bad epochs/batch size, a split that leaves no training frame, or a checkpoint
            made with other settings (its ``key`` names the first that differs).
        ModelError: a checkpoint that is not one of this trainer's.
        DatasetError: a frame without ``material_id`` or ``depth_gt_m`` (``glass_targets``).
    """
    from glaresim.dataset.provenance import dataset_record
    from glaresim.drm.train import _progress, pool_and_split

    dirs = [Path(d) for d in datasets]
    if not dirs:
        msg = "no dataset folder given"
        raise ConfigError(msg, key="dataset")
    if epochs < 1 or batch_size < 1 or (max_steps is not None and max_steps < 1):
        msg = f"train_glass needs epochs, batch_size and max_steps >= 1, got {epochs}, {batch_size}, {max_steps}"
        raise ConfigError(msg, key="epochs")
    config = config if config is not None else GlassConfig()
    parts = [GlassDataset(d, config, cache=cache) for d in dirs]
    data, train_set, val_set, scenes = pool_and_split(parts, val_fraction, seed)
    if len(train_set) == 0:
        msg = "the training split is empty"
        raise ConfigError(msg, key="train_set")
    out = Path(out)
    train_args = {"epochs": epochs, "batch_size": batch_size, "seed": seed, "max_steps": max_steps, "lr": lr,
                  "weight_decay": weight_decay, "val_fraction": val_fraction, "dice_weight": dice_weight,
                  "depth_weight": depth_weight, "hflip_p": hflip_p}
    prev_det = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(seed)
        # channels-last: 2.7x faster forward + backward on CPU (batch 8 at 320x240: 0.71 s against 1.96 s on
        # 2 loaded cores), as for DRM-Net; the saved weights are contiguous either way
        model = GlassNet(config).to(memory_format=torch.channels_last)
        opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
        steps_per_epoch = math.ceil(len(train_set) / batch_size)
        total = steps_per_epoch * epochs if max_steps is None else min(steps_per_epoch * epochs, max_steps)
        history: list[dict] = []
        step, start_epoch = 0, 0
        ckpt = out.with_name(out.name + ".ckpt") / "last.safetensors"
        run = {**train_args, "model": config.to_dict()}
        if resume and ckpt.is_file():
            start_epoch, step, history = _load_glass_checkpoint(ckpt, model, opt, run)
            log.info("resumed from %s at epoch %d, step %d", ckpt, start_epoch, step)
        bar = _progress(progress, total, step)
        t0 = time.perf_counter()
        model.train()
        try:
            for epoch in range(start_epoch, epochs):
                if step >= total:
                    break
                order = torch.randperm(len(train_set), generator=torch.Generator().manual_seed(
                    seed * 1_000_003 + epoch)).tolist()
                parts_log: list[dict[str, float]] = []
                losses: list[float] = []
                for b in range(steps_per_epoch):
                    if step >= total:
                        break
                    gen = torch.Generator().manual_seed((seed * 1_000_003 + epoch) * 100_003 + b)
                    items = [_augment(train_set[i], gen, hflip_p)
                             for i in order[b * batch_size:(b + 1) * batch_size]]
                    x, fill, glass, gt = _batch(items, config)
                    t = min(step / max(total - 1, 1), 1.0)
                    for group in opt.param_groups:
                        group["lr"] = lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * t)))
                    logit, res = model(x.contiguous(memory_format=torch.channels_last))
                    loss, terms = glass_loss(logit, res, fill, glass, gt, dice_weight=dice_weight,
                                             depth_weight=depth_weight)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    step += 1
                    losses.append(float(loss.detach()))
                    parts_log.append(terms)
                    bar.update(label=f"epoch {epoch} loss {losses[-1]:.4f}",
                               postfix={"epoch": epoch, "loss": f"{losses[-1]:.4f}"})
                record: dict[str, Any] = {
                    "epoch": epoch, "step": step, "train_loss": float(np.mean(losses)),
                    **{k: float(np.mean([p[k] for p in parts_log])) for k in ("bce", "dice", "depth_l1")},
                    "elapsed_s": round(time.perf_counter() - t0, 3),
                }
                if len(val_set) > 0:
                    model.eval()
                    head = GlassHead(model=model, backend="torch")
                    val = evaluate_glass(((val_set[i], None) for i in range(len(val_set))), head, items=True)
                    model.train()
                    record["val"] = val["all"]
                history.append(record)
                log.info("epoch %d: %s", epoch, json.dumps(record))
                _save_glass_checkpoint(ckpt, model, opt, epoch + 1, step, run, history)
        finally:
            bar.close()
        model.eval()
        resolved = [dataset_record(d) for d in dirs]  # render commands, never this machine's folders
        meta_info = {
            "dataset": resolved[0] if len(resolved) == 1 else resolved,
            "frames": len(data), "train_frames": len(train_set), "val_frames": len(val_set),
            "train_scenes": sorted({scenes[i] for i in train_set.indices}),
            "val_scenes": sorted({scenes[i] for i in val_set.indices}),
            "train_config": train_args, "steps": step, "history": history,
            "metrics": history[-1].get("val") if history else None,
            **dict(info or {}),
        }
        save_glass(out, model, meta_info)
        return GlassTrainResult(model=model, history=history, out_path=out, steps=step)
    finally:
        torch.use_deterministic_algorithms(prev_det)


_CHECKPOINT_FORMAT = "glaresim-glass-checkpoint-v1"
_RESUME_KEYS = ("seed", "batch_size", "lr", "weight_decay", "val_fraction", "dice_weight", "depth_weight",
                "hflip_p", "model")
"""Settings a resumed run must share with its checkpoint (epochs and max_steps may grow)."""


def _save_glass_checkpoint(path: Path, model: GlassNet, opt: torch.optim.Optimizer, epoch: int, step: int,
                           run: Mapping[str, Any], history: list[dict]) -> None:
    from glaresim.drm.train import checkpoint_tensors

    tensors = checkpoint_tensors(model, opt)
    write_tensors(path, tensors, {"format": _CHECKPOINT_FORMAT, "epoch": str(epoch), "step": str(step),
                                  "run": json.dumps(run, sort_keys=True), "history": json.dumps(history)})


def _load_glass_checkpoint(path: Path, model: GlassNet, opt: torch.optim.Optimizer,
                           run: Mapping[str, Any]) -> tuple[int, int, list[dict]]:
    tensors, meta = read_tensors(path)
    if meta.get("format") != _CHECKPOINT_FORMAT:
        msg = f"not a glass-head training checkpoint (format {meta.get('format')!r})"
        raise ModelError(msg, path=path, key="format")
    saved = json.loads(meta["run"])
    for key in _RESUME_KEYS:
        if saved.get(key) != json.loads(json.dumps(run.get(key))):
            msg = f"checkpoint was trained with {key}={saved.get(key)!r}, this run has {run.get(key)!r}"
            raise ConfigError(msg, path=path, key=key)
    from glaresim.drm.train import restore_checkpoint

    restore_checkpoint(tensors, model, opt)
    return int(meta["epoch"]), int(meta["step"]), json.loads(meta["history"])


# -- weight files -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GlassWeightInfo:
    """What a glass weight file says about itself."""

    path: Path
    config: GlassConfig
    sha256: str
    """SHA-256 of the whole file."""
    glaresim_version: str
    info: Mapping[str, Any] = field(default_factory=dict)
    """Provenance and metrics written by ``train_glass``."""


def default_glass_path() -> Path:
    """``models/glass.safetensors`` (shipped data; ``glaresim.shipped.shipped_glass_head``): the default glass head."""
    from glaresim.shipped import shipped_glass_head

    return shipped_glass_head()


def save_glass(path: str | Path, model: GlassNet, info: Mapping[str, Any] | None = None) -> Path:
    """Write the network's state, config and provenance ``info`` (JSON) as safetensors with a checksum."""
    import glaresim
    from glaresim.jsonutil import json_ready

    meta = {"format": FORMAT, "config": json.dumps(model.config.to_dict(), sort_keys=True),
            "glaresim_version": glaresim.__version__,
            "info": json.dumps(json_ready(dict(info or {})), sort_keys=True, allow_nan=False)}
    return write_tensors(path, dict(model.state_dict()), meta)


def load_glass(path: str | Path | None = None) -> tuple[GlassNet, GlassWeightInfo]:
    """Load a glass weight file (``default_glass_path()`` if None) into an eval-mode ``GlassNet``.

    Raises:
        ModelError: missing, truncated, corrupt, not a glass file, or tensors that do not fit the config.
    """
    path = Path(path) if path is not None else default_glass_path()
    tensors, meta = read_weight_file(path, default_glass_path(), FORMAT, "glass-head",
                                     "`glaresim drm glass-train DATA --out models/glass.safetensors` or pass a path")
    try:
        config = GlassConfig.from_dict(json.loads(meta["config"]))
        info = json.loads(meta.get("info", "{}"))
    except (KeyError, TypeError, ValueError) as err:
        msg = f"malformed glass-head config in the metadata ({err!r})"
        raise ModelError(msg, path=path, key="config") from err
    model = GlassNet(config)
    check_state(tensors, model.state_dict(), "GlassNet", path)
    model.load_state_dict(tensors)
    model.eval()
    return model, GlassWeightInfo(path=path, config=config, sha256=file_sha256(path),
                                  glaresim_version=meta.get("glaresim_version", "unknown"), info=info)


# -- ONNX and inference -----------------------------------------------------------------------------------------
def glass_onnx_bytes(model: GlassNet, opset: int = 17) -> bytes:
    """Serialised ONNX graph of ``model`` (batch norm folded), built node by node as
    ``glaresim.drm.export.onnx_bytes`` builds DRM-Net's, so it is deterministic: input ``input`` (N, 5, H, W),
    outputs ``p_glass`` (sigmoid of the logit) and ``log_residual`` (bound x tanh), each (N, 1, H, W)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    import glaresim

    in_h, in_w = (int(v) for v in model.config.input_hw)
    out_h, out_w = (int(v) for v in model.config.output_hw)
    fused = fused_conv_params(model)  # type: ignore[arg-type]  (any module of ConvNorm / Conv2d blocks)
    inits: list = []
    nodes: list = []

    def init(name: str, value: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    def conv(x: str, prefix: str, out: str, *, groups: int = 1, stride: int = 1) -> str:
        w, b = fused[prefix]
        k = int(w.shape[-1])
        ins = [x, init(f"{prefix}.weight", w.cpu().numpy())]
        if b is not None:
            ins.append(init(f"{prefix}.bias", b.cpu().numpy()))
        nodes.append(helper.make_node("Conv", ins, [out], name=out, group=groups, strides=[stride, stride],
                                      pads=[k // 2] * 4, kernel_shape=[k, k], dilations=[1, 1]))
        return out

    def relu(x: str) -> str:
        nodes.append(helper.make_node("Relu", [x], [f"{x}_relu"], name=f"{x}_relu"))
        return f"{x}_relu"

    def separable(x: str, prefix: str, stride: int) -> str:
        c_in = int(fused[f"{prefix}.dw"][0].shape[0])
        y = conv(x, f"{prefix}.dw", f"{prefix}.dw", groups=c_in, stride=stride)
        return relu(conv(y, f"{prefix}.pw.conv", f"{prefix}.pw"))

    feats = [relu(conv(INPUT_NAME, "stem.conv", "stem", stride=model.config.stem_stride))]
    for i in range(len(model.encoder)):
        feats.append(separable(feats[-1], f"encoder.{i}", stride=2))
    init("scales_x2", np.array([1.0, 1.0, 2.0, 2.0], dtype=np.float32))
    y = feats[-1]
    for i, skip in enumerate(feats[-2::-1]):
        nodes.append(helper.make_node("Resize", [y, "", "scales_x2"], [f"decoder.{i}.up"], name=f"decoder.{i}.up",
                                      mode="linear", coordinate_transformation_mode="half_pixel"))
        nodes.append(helper.make_node("Concat", [f"decoder.{i}.up", skip], [f"decoder.{i}.cat"],
                                      name=f"decoder.{i}.cat", axis=1))
        y = separable(f"decoder.{i}.cat", f"decoder.{i}.conv", stride=1)
    nodes.append(helper.make_node("Sigmoid", [conv(y, "head_glass", "head_glass")], [OUTPUT_NAMES[0]],
                                  name="sigmoid"))
    init("max_log_residual", np.array(model.config.max_log_residual, dtype=np.float32))
    nodes.append(helper.make_node("Tanh", [conv(y, "head_depth", "head_depth")], ["depth_tanh"], name="tanh"))
    nodes.append(helper.make_node("Mul", ["depth_tanh", "max_log_residual"], [OUTPUT_NAMES[1]], name="bound"))
    graph = helper.make_graph(
        nodes, "glass_net",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["N", 5, in_h, in_w])],
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["N", 1, out_h, out_w]) for n in OUTPUT_NAMES],
        initializer=inits,
    )
    proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)], producer_name="glaresim",
                              producer_version=glaresim.__version__)
    proto.ir_version = min(proto.ir_version, 8)
    helper.set_model_props(proto, {"weights_tensors_sha256": state_sha256(model),
                                   "config": json.dumps(model.config.to_dict(), sort_keys=True)})
    onnx.checker.check_model(proto)
    return proto.SerializeToString(deterministic=True)


class GlassHead:
    """The glass source of the costmap's glass layer: ``GlassHead.load(path)(frame) -> GlassEstimate``.

    The frame is resized to the network's 320x240 as ``glaresim.drm.infer`` resizes it for DRM-Net (RGB by
    area, depth by centred nearest sampling); P(glass) and the surface depth F exp(r) come back to the
    frame's size bilinearly (half-pixel centres), as R does. ``surface_depth_m`` is 0 where P(glass) <
    ``surface_min_p`` (default 0: an estimate at every pixel; the layer weighs it by P(glass)).

    Args:
        model_path: a glass weight file (None: ``default_glass_path()``).
        backend: 'auto' (onnxruntime if installed, else torch), 'onnxruntime' or 'torch'.
        threads: intra-op threads (None: 2 for onnxruntime, as DRM-Net's ``Reliability``; torch's setting).
        model: an in-memory ``GlassNet`` instead of a file.
        surface_min_p: see above, in [0, 1].
    Raises:
        ModelError: weights missing or corrupt, unknown backend, onnxruntime requested but not installed.
    """

    def __init__(self, model_path: str | Path | None = None, backend: str = "auto", *, threads: int | None = None,
                 model: GlassNet | None = None, surface_min_p: float = 0.0) -> None:
        if backend not in ("auto", "onnxruntime", "torch"):
            msg = f"unknown glass-head backend {backend!r}; choose one of auto, onnxruntime, torch"
            raise ModelError(msg, key="backend")
        if not 0.0 <= surface_min_p <= 1.0:
            msg = f"surface_min_p must be in [0, 1], got {surface_min_p}"
            raise ModelError(msg, key="surface_min_p")
        if model is not None:
            self.model, self.info = model.eval(), None
        else:
            self.model, self.info = load_glass(model_path)
        if backend == "auto":
            backend = "onnxruntime" if importlib.util.find_spec("onnxruntime") is not None else "torch"
        self.backend = backend
        self.threads = threads
        self.surface_min_p = float(surface_min_p)
        self._session = self._make_session() if backend == "onnxruntime" else None

    @classmethod
    def load(cls, path: str | Path | None = None, **kwargs: Any) -> GlassHead:
        """``GlassHead(path, **kwargs)``."""
        return cls(path, **kwargs)

    def _make_session(self):
        try:
            import onnxruntime as ort
        except ImportError as err:
            msg = "backend 'onnxruntime' requested but onnxruntime is not installed (pip install onnxruntime)"
            raise ModelError(msg, key="backend") from err
        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.intra_op_num_threads = self.threads if self.threads is not None else 2
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # as DRM-Net's session
        return ort.InferenceSession(glass_onnx_bytes(self.model), options, providers=["CPUExecutionProvider"])

    def predict_input(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 5, h, w) ``glass_input`` -> (P(glass) (N, 1, h, w), r (N, 1, h, w)), float32."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        if self._session is not None:
            p, r = self._session.run(list(OUTPUT_NAMES), {INPUT_NAME: x})
            return p, r
        with torch.inference_mode():
            if self.threads is not None:
                torch.set_num_threads(self.threads)
            logit, r = self.model(torch.from_numpy(x))
            return torch.sigmoid(logit).numpy(), r.numpy()

    def predict_small(self, rgb: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P(glass), surface depth F exp(r)) at the network's ``output_hw`` from inputs at its ``input_hw``
        ((h, w, 3) RGB in [0, 1], (h, w) depth)."""
        c = self.model.config
        p, r = self.predict_input(glass_input(rgb, depth_m, c.norm)[None])
        fill = fill_at_output(depth_m, c)
        return p[0, 0], (fill * np.exp(r[0, 0])).astype(np.float32)

    def __call__(self, frame: Frame) -> GlassEstimate:
        """The ``GlassEstimate`` of ``frame`` at its depth's (H, W)."""
        import cv2

        c = self.model.config
        h, w = frame.shape
        rgb, depth = _frame_planes(frame, (int(c.input_hw[1]), int(c.input_hw[0])))
        p, surface = self.predict_small(rgb, depth)
        if p.shape != (h, w):
            p = cv2.resize(p, (w, h), interpolation=cv2.INTER_LINEAR)
            surface = cv2.resize(surface, (w, h), interpolation=cv2.INTER_LINEAR)
        p = np.clip(p, 0.0, 1.0, out=np.ascontiguousarray(p, dtype=np.float32))
        if self.surface_min_p > 0.0:
            surface[p < np.float32(self.surface_min_p)] = 0.0
        return GlassEstimate(p_glass=p, surface_depth_m=np.ascontiguousarray(surface, dtype=np.float32))


# -- evaluation -------------------------------------------------------------------------------------------------
class GlassAccumulator:
    """Pools the glass figures over frames: AUPRC of P(glass) against a mask over every pixel (scores
    quantised to 1/4096, ``glaresim.metrics.PRHistogram``), the mask's share of pixels, and mean absolute
    depth errors inside the mask against a reference depth."""

    def __init__(self) -> None:
        self.hist = PRHistogram()
        self.frames = 0
        self._surface = [0.0, 0]
        self._raw = [0.0, 0]
        self._surface_at_raw = [0.0, 0]

    def add(self, estimate: GlassEstimate, mask: np.ndarray, reference_m: np.ndarray, raw_depth_m: np.ndarray) -> None:
        """Count one frame.

        Args:
            estimate: the head's output (H, W).
            mask: (H, W) bool, the first surface is transparent (synthetic: material 4; ClearGrasp: its mask).
            reference_m: (H, W) the true surface depth there (synthetic: ``depth_gt_m``; ClearGrasp: the
                opaque stand-in's depth), metres, 0 = unknown.
            raw_depth_m: (H, W) the camera's depth, metres, 0 = none.
        Raises:
            ConfigError: shapes disagree.
        """
        mask = np.asarray(mask, dtype=bool)
        shapes = {np.shape(a) for a in (estimate.p_glass, mask, reference_m, raw_depth_m)}
        if len(shapes) != 1:
            msg = (f"glass evaluation needs one (H, W) for the estimate {estimate.p_glass.shape}, the mask "
                   f"{mask.shape}, the reference {np.shape(reference_m)} and the raw depth {np.shape(raw_depth_m)}")
            raise ConfigError(msg, key="glass")
        self.hist.add(estimate.p_glass.ravel(), mask.ravel())
        self.frames += 1
        ref = np.asarray(reference_m, dtype=np.float64)
        known = mask & (ref > 0) & np.isfinite(ref)
        surface = np.asarray(estimate.surface_depth_m, dtype=np.float64)
        raw = np.asarray(raw_depth_m, dtype=np.float64)
        has_surface, has_raw = known & (surface > 0), known & (raw > 0) & np.isfinite(raw)
        for acc, depth, use in ((self._surface, surface, has_surface), (self._raw, raw, has_raw),
                                (self._surface_at_raw, surface, has_surface & has_raw)):
            acc[0] += float(np.abs(depth[use] - ref[use]).sum())
            acc[1] += int(use.sum())

    def result(self) -> dict[str, Any]:
        """{'auprc', 'base_rate', 'surface_mae_m', 'raw_mae_m', 'pixels' (mask pixels), 'surface_pixels',
        'raw_pixels' (mask pixels with a reference and an estimate / a camera depth), 'surface_mae_at_raw_m'
        (the head's MAE on the pixels ``raw_mae_m`` counts: like for like, since the camera's depth is missing
        at the harder pixels), 'all_pixels', 'frames'}; NaN where a figure has no denominator."""
        def mae(acc: list) -> float:
            return acc[0] / acc[1] if acc[1] else math.nan

        return {"auprc": self.hist.average_precision(), "base_rate": self.hist.positive_rate,
                "surface_mae_m": mae(self._surface), "raw_mae_m": mae(self._raw),
                "surface_mae_at_raw_m": mae(self._surface_at_raw),
                "pixels": int(self.hist.pos.sum()), "surface_pixels": self._surface[1], "raw_pixels": self._raw[1],
                "all_pixels": self.hist.n, "frames": self.frames}


def evaluate_glass(frames: Iterable[tuple[Any, str | None]], head: Any, *, items: bool = False) -> dict[str, Any]:
    """Glass figures (``GlassAccumulator.result``) per glare level and over all frames ('all').

    Args:
        frames: (synthetic Frame, frame id or None) pairs; with ``items``, (``glass_item``, None) pairs
            instead (scored at the item's size: training-time validation).
        head: a glass source, Frame -> ``GlassEstimate`` (a ``GlassHead``); with ``items`` a ``GlassHead``.
    Raises:
        DatasetError: a frame without ``material_id`` / ``depth_gt_m``.
    """
    accs: dict[str, GlassAccumulator] = {"all": GlassAccumulator()}
    for frame, frame_id in frames:
        if items:
            rgb = frame["rgb"].numpy().transpose(1, 2, 0)
            depth = frame["depth_m"][0].numpy()
            p, surface = head.predict_small(rgb, depth)
            estimate = GlassEstimate(p_glass=np.clip(p, 0, 1).astype(np.float32), surface_depth_m=surface)
            mask, ref, level = frame["glass"][0].numpy() > 0.5, frame["depth_gt_m"][0].numpy(), frame["glare_level"]
            depth = resize_nearest(depth, (mask.shape[1], mask.shape[0]))
        else:
            mask, ref = glass_targets(frame, frame_id=frame_id)
            estimate, depth, level = head(frame), frame.depth_m, str(frame.meta.get("glare_level") or "")
        for key in ("all", level or "unknown"):
            accs.setdefault(key, GlassAccumulator()).add(estimate, mask, ref, depth)
    return {k: v.result() for k, v in sorted(accs.items())}


def evaluate_glass_directory(datasets: Sequence[str | Path], head: Any) -> dict[str, Any]:
    """``evaluate_glass`` over every frame of rendered dataset folders (at their native resolution), with the
    folders' render commands under 'datasets'."""
    from glaresim.dataset.provenance import dataset_record
    from glaresim.dataset.reader import DatasetReader

    def frames() -> Iterable[tuple[Frame, str]]:
        for d in datasets:
            reader = DatasetReader(d)
            for i in range(len(reader)):
                rec = reader.record(i)
                yield reader.frame(rec.frame_id), rec.frame_id

    report = evaluate_glass(frames(), head)
    return {"levels": report, "datasets": [dataset_record(d) for d in datasets]}
