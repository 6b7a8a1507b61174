"""Training DRM-Net: L1 on reliability targets (paper eq. 4) or cross-entropy, AdamW, honest augmentation, scene split.

``train(train_set, val_set, config, out_path)`` takes any torch ``Dataset`` whose items are dicts in
physical units (``rgb`` (3, H, W) in [0, 1], ``depth_m``, ``delta_depth_m``, ``reliability_soft``,
``reliability_binary``, ``valid`` (1, H, W), ``scene``, ``glare_level``, ``frame_id``; the layout of
``glaresim.dataset``), so it runs on the rendered data set and on synthetic test data alike.

- Loss: L1 between R (``to_native``: upsampled to each item's native resolution and 0 where the depth
  is invalid, exactly as at inference) and the
  soft (eq. 3) or binary (eq. 2) target, averaged over the image domain (eq. 4), then over the batch.
  ``loss='bce'`` takes the binary cross-entropy of the same R instead: a proper scoring rule, so R is
  pushed towards the probability of the target rather than towards its median (for a binary target L1's
  optimum is 0 or 1, which could lose the ranking AUPRC and RGF use). Measured on revision-4 data, the two
  rank alike (validation AUPRC 0.811 against 0.808 after 250 steps; models/card-notes.md), so eq. 4 stays
  the default.
- Augmentation: photometric jitter on RGB only (brightness, contrast, per-channel gain, gamma), and
  horizontal flips of RGB, depth, |delta depth|, targets and validity together. A flip mirrors the stereo
  rig (the right IR imager and the projector would sit on the left, and occlusion holes move from the
  left to the right of foreground edges), but the labels are per pixel of the *measured* depth, which
  flips with them: each flipped target is still the exact label of its flipped pixel. What changes is
  only the prior of where occlusion holes appear, which the depth channel shows anyway. Intrinsics,
  where an item carries them, get cx -> W - 1 - cx. Nothing else is warped, so depth values stay true.
- Validation: by scene (``split_by_scene``), never by frame, so no scene leaks between the splits.
- Determinism on CPU: ``torch.manual_seed``, ``torch.use_deterministic_algorithms(True)``, items read
  in this process (no loader workers) in an order drawn from a generator seeded with (seed, epoch),
  augmentation from a generator seeded with (seed, epoch, step). Resuming from a checkpoint therefore
  gives the same weights as an uninterrupted run.
- Checkpoints (``<out>.ckpt/last.safetensors``, no pickle) after every epoch; a metrics log (JSON lines:
  one record per epoch with train loss, val loss, val AUPRC and F1 at tau 0.3, per glare level too).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, Subset

from glaresim.config import TAU_R_PAPER
from glaresim.dataset.provenance import dataset_record
from glaresim.drm.evaluate import evaluate_reliability
from glaresim.drm.model import DRMConfig, DRMNet, prepare_input, to_native
from glaresim.drm.weights import read_tensors, save_model, write_tensors
from glaresim.errors import ConfigError, ModelError
from glaresim.frame import Intrinsics
from glaresim.progress import Progress

__all__ = [
    "LOSSES",
    "TARGETS",
    "TrainConfig",
    "TrainResult",
    "augment_item",
    "checkpoint_tensors",
    "hflip_item",
    "pixel_loss",
    "plot_log",
    "pool_and_split",
    "read_log",
    "restore_checkpoint",
    "split_by_scene",
    "train",
    "train_from_directory",
    "without_temporal",
]

log = logging.getLogger("glaresim.drm.train")

TARGETS = ("soft", "binary")
"""Target choices: 'soft' = eq. (3), 'binary' = eq. (2)."""

LOSSES = ("l1", "bce")
"""Loss choices: 'l1' = the paper's eq. (4), 'bce' = binary cross-entropy of R against the target."""

_BCE_EPS = 1e-6
"""R is clamped to [eps, 1 - eps] inside the cross-entropy (R is exactly 0 where depth is invalid)."""

_SPATIAL_KEYS = ("rgb", "depth_m", "delta_depth_m", "reliability_soft", "reliability_binary", "valid")


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters of ``train``."""

    epochs: int = 30
    """Passes over the training split."""
    batch_size: int = 8
    """Items per optimizer step."""
    lr: float = 2e-3
    """Peak AdamW learning rate (cosine decay to ``lr_min_ratio * lr`` over all steps)."""
    lr_min_ratio: float = 0.05
    """Final learning rate as a share of ``lr``."""
    warmup_steps: int = 50
    """Linear learning-rate warm-up from 0 over this many steps (at most a fifth of all steps): without
    normalisation layers the head's logits otherwise run into saturation in the first steps."""
    weight_decay: float = 1e-4
    """AdamW decoupled weight decay."""
    target: str = "soft"
    """'soft' (eq. 3) or 'binary' (eq. 2) targets for the loss."""
    loss: str = "l1"
    """'l1' (the paper's eq. 4) or 'bce' (binary cross-entropy of R against the target, per pixel)."""
    seed: int = 0
    """Seeds initialisation, data order and augmentation."""
    hflip_p: float = 0.5
    """Probability of a horizontal flip of an item (see the module docstring)."""
    brightness: float = 0.1
    """RGB jitter: additive offset uniform in [-brightness, brightness]."""
    contrast: float = 0.2
    """RGB jitter: contrast factor uniform in [1 - contrast, 1 + contrast] about the image mean."""
    gain: float = 0.1
    """RGB jitter: per-channel gain uniform in [1 - gain, 1 + gain]."""
    gamma: float = 0.2
    """RGB jitter: gamma uniform in [1 - gamma, 1 + gamma]."""
    val_fraction: float = 0.2
    """Share of scenes (per glare level) held out for validation by ``split_by_scene``."""
    tau: float = TAU_R_PAPER
    """Reliability threshold for the validation F1 (Table II: tau_R = 0.3)."""
    max_steps: int | None = None
    """Stop after this many optimizer steps in total (None: ``epochs`` full passes)."""
    device: str = "cpu"
    """torch device for training ('cpu' is deterministic; 'cuda' is faster but not bitwise)."""
    model: DRMConfig = field(default_factory=DRMConfig)
    """Architecture (the paper's by default)."""

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            msg = f"TrainConfig.target must be one of {TARGETS}, got {self.target!r}"
            raise ConfigError(msg, key="target")
        if self.loss not in LOSSES:
            msg = f"TrainConfig.loss must be one of {LOSSES}, got {self.loss!r}"
            raise ConfigError(msg, key="loss")
        if self.epochs < 1 or self.batch_size < 1:
            msg = f"TrainConfig needs epochs >= 1 and batch_size >= 1, got {self.epochs} and {self.batch_size}"
            raise ConfigError(msg, key="epochs")
        if not 0.0 <= self.val_fraction < 1.0:
            msg = f"TrainConfig.val_fraction must be in [0, 1), got {self.val_fraction}"
            raise ConfigError(msg, key="val_fraction")

    def to_dict(self) -> dict:
        """JSON-serialisable form."""
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d


@dataclass
class TrainResult:
    """What ``train`` returns."""

    model: DRMNet
    """The trained model (eval mode), as saved to ``out_path``."""
    history: list[dict]
    """One metrics record per epoch (the lines of the log)."""
    out_path: Path
    """The weight file written."""
    steps: int
    """Optimizer steps taken in total (over all runs when resumed)."""


def _scenes_and_levels(dataset: Dataset) -> tuple[list[str], list[str]]:
    """Scene and glare level of every item without decoding frames where the data set allows it.

    Uses ``dataset.item_scenes`` / ``dataset.item_levels`` if present, else the manifest records of a
    ``glaresim.dataset.DRMDataset`` (``dataset.reader.records``), else reads every item.
    """
    n = len(dataset)
    scenes = getattr(dataset, "item_scenes", None)
    levels = getattr(dataset, "item_levels", None)
    if scenes is not None and levels is not None and len(scenes) == len(levels) == n:
        return [str(s) for s in scenes], [str(lv) for lv in levels]
    records = getattr(getattr(dataset, "reader", None), "records", None)
    if records is not None and len(records) == n:
        # A scene is one generated instance: the spec's layout family built with one seed.
        return [f"{r.scene}/seed{r.seed}" for r in records], [str(r.glare_level or "") for r in records]
    items = [dataset[i] for i in range(n)]
    return [str(it["scene"]) for it in items], [str(it.get("glare_level") or "") for it in items]



def pool_and_split(parts: Sequence[Dataset], val_fraction: float,
                   seed: int) -> tuple[Dataset, Subset, Subset, list[str]]:
    """(the pooled dataset, its training and validation subsets, the scene instance of each pooled item):
    ``parts`` (one per dataset folder, each with a ``reader``) concatenated and split by scene instance with
    ``split_by_scene``, each part's scenes and glare levels read from its own records."""
    from torch.utils.data import ConcatDataset

    scenes: list[str] = []
    levels: list[str] = []
    for part in parts:
        s, lv = _scenes_and_levels(part)
        scenes += s
        levels += lv
    pooled = parts[0] if len(parts) == 1 else ConcatDataset(parts)
    train_set, val_set = split_by_scene(pooled, val_fraction, seed, scenes=scenes, levels=levels)
    return pooled, train_set, val_set, scenes

def split_by_scene(
    dataset: Dataset, val_fraction: float = 0.2, seed: int = 0,
    scenes: Sequence[str] | None = None, levels: Sequence[str] | None = None,
) -> tuple[Subset, Subset]:
    """Split item indices so that no scene is in both parts (validation never shares a scene).

    A "scene" is one generated scene instance: for a rendered data set the spec built with one seed
    (``corridor_L2/seed3``), so every frame of that instance stays on one side while other seeds of the
    same spec (different layouts, materials and lights) may sit on the other. Scenes are grouped by glare
    level; within each level ``round(val_fraction * n)`` scenes, at least one when the level has two or
    more, go to validation, chosen with ``seed``.

    Args:
        dataset: items with ``scene`` and ``glare_level`` keys.
        scenes, levels: scene and level of each item (default: from the data set, see
            ``_scenes_and_levels``).
    Returns:
        (train subset, validation subset).
    Raises:
        ConfigError: ``val_fraction`` > 0 but fewer than two scenes.
    """
    if scenes is None or levels is None:
        found_scenes, found_levels = _scenes_and_levels(dataset)
        scenes = list(scenes) if scenes is not None else found_scenes
        levels = list(levels) if levels is not None else found_levels
    scene_level: dict[str, str] = {}
    for s, lv in zip(scenes, levels, strict=True):
        scene_level.setdefault(s, str(lv))
    if val_fraction <= 0:
        return Subset(dataset, list(range(len(scenes)))), Subset(dataset, [])
    if len(scene_level) < 2:
        msg = f"cannot split by scene: the data set has {len(scene_level)} scene(s); use val_fraction 0"
        raise ConfigError(msg, key="val_fraction")
    rng = np.random.default_rng(seed)
    val_scenes: set[str] = set()
    for level in sorted(set(scene_level.values())):
        names = sorted(s for s, lv in scene_level.items() if lv == level)
        k = round(val_fraction * len(names))
        k = max(k, 1) if len(names) >= 2 else 0
        val_scenes.update(rng.permutation(names)[:k].tolist())
    if not val_scenes:  # every level had a single scene: hold out one scene overall
        val_scenes.add(sorted(scene_level)[int(rng.integers(len(scene_level)))])
    train_idx = [i for i, s in enumerate(scenes) if s not in val_scenes]
    val_idx = [i for i, s in enumerate(scenes) if s in val_scenes]
    return Subset(dataset, train_idx), Subset(dataset, val_idx)


def hflip_item(item: Mapping[str, Any]) -> dict[str, Any]:
    """Mirror an item left-right: every (C, H, W) image flips; ``intrinsics`` get cx -> W - 1 - cx."""
    out = dict(item)
    for key in _SPATIAL_KEYS:
        if key in out:
            out[key] = torch.flip(out[key], dims=[-1])
    intr = out.get("intrinsics")
    if isinstance(intr, Intrinsics):
        out["intrinsics"] = replace(intr, cx_px=intr.width - 1 - intr.cx_px)
    return out


def augment_item(item: Mapping[str, Any], config: TrainConfig, gen: torch.Generator) -> dict[str, Any]:
    """Photometric jitter of ``rgb`` and a random horizontal flip (``hflip_item``), drawn from ``gen``."""
    def u(lo: float, hi: float) -> float:
        return float(lo + (hi - lo) * torch.rand((), generator=gen))

    out = dict(item)
    rgb = out["rgb"].float()
    c = u(1 - config.contrast, 1 + config.contrast)
    b = u(-config.brightness, config.brightness)
    g = torch.tensor([u(1 - config.gain, 1 + config.gain) for _ in range(3)]).view(3, 1, 1)
    gamma = u(1 - config.gamma, 1 + config.gamma)
    mean = rgb.mean()
    rgb = ((rgb - mean) * c + mean + b) * g
    out["rgb"] = rgb.clamp(0.0, 1.0).pow(gamma)
    if u(0.0, 1.0) < config.hflip_p:
        out = hflip_item(out)
    return out


def _lr_at(step: int, total: int, config: TrainConfig) -> float:
    """Linear warm-up, then cosine decay from ``lr`` to ``lr_min_ratio * lr`` at step ``total``."""
    warm = min(config.warmup_steps, total // 5)
    if step < warm:
        return config.lr * (step + 1) / (warm + 1)
    t = min((step - warm) / max(total - warm, 1), 1.0)
    return config.lr * (config.lr_min_ratio + (1 - config.lr_min_ratio) * 0.5 * (1 + math.cos(math.pi * t)))


def pixel_loss(pred: torch.Tensor, target: torch.Tensor, loss: str) -> torch.Tensor:
    """Mean over the image domain of the per-pixel loss between R and its target (same shape, in [0, 1]).

    'l1': eq. (4), mean |R - R*|; 'bce': mean -(R* ln R + (1 - R*) ln(1 - R)), R clamped to
    [1e-6, 1 - 1e-6] (invalid pixels have R = R* = 0 and add ~1e-6).
    """
    if loss == "l1":
        return (pred - target).abs().mean()  # paper eq. (4)
    p = pred.clamp(_BCE_EPS, 1.0 - _BCE_EPS)
    return -(target * torch.log(p) + (1.0 - target) * torch.log1p(-p)).mean()


def _batch_loss(model: DRMNet, items: Sequence[Mapping], config: TrainConfig) -> torch.Tensor:
    """Mean over items of the pixel loss (eq. 4 for 'l1') at each item's native resolution."""
    dev = torch.device(config.device)
    c = model.config
    x = torch.cat([
        prepare_input(it["rgb"], it["depth_m"], it["delta_depth_m"], c.norm, c.input_hw) for it in items
    ]).to(dev).contiguous(memory_format=torch.channels_last)
    r = model(x)
    key = "reliability_soft" if config.target == "soft" else "reliability_binary"
    losses = []
    for i, it in enumerate(items):
        target = it[key].to(dev).float()
        pred = to_native(r[i:i + 1], it["depth_m"][None].to(dev), c.norm)[0]
        losses.append(pixel_loss(pred, target, config.loss))
    return torch.stack(losses).mean()


def _validate(model: DRMNet, val_set: Dataset, config: TrainConfig) -> dict[str, Any]:
    model.eval()
    dev = torch.device(config.device)
    losses: list[float] = []

    def predict(it: Mapping) -> torch.Tensor:
        with torch.no_grad():
            c = model.config
            x = prepare_input(it["rgb"], it["depth_m"], it["delta_depth_m"], c.norm, c.input_hw).to(dev)
            r = to_native(model(x), it["depth_m"][None].to(dev), c.norm).cpu()
            key = "reliability_soft" if config.target == "soft" else "reliability_binary"
            losses.append(float(pixel_loss(r[0], it[key].float(), config.loss)))
            return r

    items = (val_set[i] for i in range(len(val_set)))
    report = evaluate_reliability(items, predict, tau=config.tau, baselines=False)
    model.train()
    out: dict[str, Any] = {"val_loss": float(np.mean(losses)) if losses else None}
    if "all" in report:
        out["val_auprc"] = report["all"]["drm"]["auprc_valid"]
        out["val_auprc_all"] = report["all"]["drm"]["auprc_all"]
        out["val_f1"] = report["all"]["drm"]["f1_valid"]
        out["val_levels"] = {
            k: {"auprc": v["drm"]["auprc_valid"], "f1": v["drm"]["f1_valid"], "frames": v["frames"]}
            for k, v in report.items() if k != "all"
        }
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in out.items()}


def _save_checkpoint(path: Path, model: DRMNet, opt: torch.optim.Optimizer, epoch: int, step: int,
                     config: TrainConfig, history: list[dict]) -> None:
    tensors = checkpoint_tensors(model, opt)
    meta = {
        "format": "glaresim-drm-checkpoint-v1",
        "epoch": str(epoch),
        "step": str(step),
        "train_config": json.dumps(config.to_dict(), sort_keys=True),
        "history": json.dumps(history),
    }
    write_tensors(path, tensors, meta)


def _load_checkpoint(path: Path, model: DRMNet, opt: torch.optim.Optimizer,
                     config: TrainConfig) -> tuple[int, int, list[dict]]:
    tensors, meta = read_tensors(path)
    if meta.get("format") != "glaresim-drm-checkpoint-v1":
        msg = f"not a DRM training checkpoint (format {meta.get('format')!r})"
        raise ModelError(msg, path=path, key="format")
    saved = json.loads(meta["train_config"])
    now = config.to_dict()
    for key in ("seed", "batch_size", "target", "lr", "model", "hflip_p"):
        if saved.get(key) != now.get(key):
            msg = f"checkpoint was trained with {key}={saved.get(key)!r}, this run has {now.get(key)!r}"
            raise ConfigError(msg, path=path, key=key)
    restore_checkpoint(tensors, model, opt)
    return int(meta["epoch"]), int(meta["step"]), json.loads(meta["history"])


def checkpoint_tensors(model: torch.nn.Module, opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """A training checkpoint's tensors: ``model.<name>`` and ``optim.<param id>.<state>`` (the step count as a
    (1,) float tensor), for ``write_tensors`` (no pickle)."""
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    for pid, st in opt.state_dict()["state"].items():
        for name, value in st.items():
            tensors[f"optim.{pid}.{name}"] = torch.as_tensor(value).detach().cpu().float().reshape(-1) \
                if name == "step" else value
    return tensors


def restore_checkpoint(tensors: Mapping[str, torch.Tensor], model: torch.nn.Module,
                       opt: torch.optim.Optimizer) -> None:
    """Load ``checkpoint_tensors``'s output back into ``model`` and ``opt``."""
    model.load_state_dict({k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")})
    state = opt.state_dict()
    for pid in range(len(state["param_groups"][0]["params"])):
        names = [k.split(".", 2)[2] for k in tensors if k.startswith(f"optim.{pid}.")]
        if names:
            state["state"][pid] = {
                n: (tensors[f"optim.{pid}.{n}"].reshape(()) if n == "step" else tensors[f"optim.{pid}.{n}"])
                for n in names
            }
    opt.load_state_dict(state)


def _progress(mode: str, total: int, initial: int) -> Progress:
    """tqdm on a TTY, plain log lines every total / 50 steps otherwise, or nothing ('none')."""
    return Progress(total, done=initial, mode=mode, log=log.info, every=max(1, total // 50), unit="step",
                    desc="train DRM-Net", describe=lambda p, label: f"step {p.done}/{p.total} {label}")


def train(
    train_set: Dataset,
    val_set: Dataset | None,
    config: TrainConfig,
    out_path: str | Path,
    *,
    log_path: str | Path | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = True,
    progress: str = "auto",
    info: Mapping[str, Any] | None = None,
    on_epoch: Callable[[dict], None] | None = None,
    init_path: str | Path | None = None,
) -> TrainResult:
    """Train DRM-Net on ``train_set`` (validating on ``val_set`` each epoch) and write the weights.

    Args:
        train_set, val_set: torch Datasets of items (module docstring); ``val_set`` may be None or empty.
        config: hyper-parameters.
        out_path: weight file written at the end (``glaresim.drm.weights`` format; the last epoch's
            weights, with the config, history and ``info`` in the metadata).
        log_path: JSON-lines metrics log (default ``<out_path>.log.jsonl``), rewritten from the
            checkpoint's history on resume.
        checkpoint_dir: where ``last.safetensors`` goes after each epoch (default ``<out_path>.ckpt``).
        resume: continue from ``checkpoint_dir/last.safetensors`` if it exists.
        progress: 'auto' (tqdm on a TTY, log lines otherwise), 'tqdm', 'log' or 'none'.
        info: extra provenance stored in the weight file (data set path, git state...).
        on_epoch: called with each epoch's metrics record.
        init_path: a DRM weight file to start from instead of a random initialisation (fine-tuning; its
            architecture and input normalisation must equal ``config.model``); ignored when resuming,
            since the checkpoint holds the weights. Its path and sha256 go into the metadata.
    Raises:
        ConfigError: empty training split; ``init_path`` with another architecture or normalisation.
        ModelError: ``init_path`` missing or corrupt.
    """
    out_path = Path(out_path)
    log_path = Path(log_path) if log_path is not None else out_path.with_name(out_path.name + ".log.jsonl")
    ckpt_dir = Path(checkpoint_dir) if checkpoint_dir is not None else out_path.with_name(out_path.name + ".ckpt")
    ckpt = ckpt_dir / "last.safetensors"
    if len(train_set) == 0:
        msg = "the training split is empty"
        raise ConfigError(msg, key="train_set")
    prev_det = torch.are_deterministic_algorithms_enabled()
    if torch.device(config.device).type == "cpu":  # CUDA has no deterministic bilinear backward
        torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(config.seed)
        # channels-last: 1.3-1.4x faster forward + backward of this depthwise-separable net on CPU
        # (8 x 5 x 240 x 320, same outputs within 2e-6); the saved weights are contiguous either way.
        model = DRMNet(config.model).to(config.device, memory_format=torch.channels_last)
        opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        steps_per_epoch = math.ceil(len(train_set) / config.batch_size)
        total = steps_per_epoch * config.epochs
        if config.max_steps is not None:
            total = min(total, config.max_steps)
        start_epoch, step, history = 0, 0, []
        init_info = _init_weights(model, init_path, config) if init_path is not None else None
        if init_info is not None:
            info = {**dict(info or {}), "init_weights": init_info}
        if resume and ckpt.exists():
            start_epoch, step, history = _load_checkpoint(ckpt, model, opt, config)
            log.info("resumed from %s at epoch %d, step %d", ckpt, start_epoch, step)
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log_path.write_text("".join(json.dumps(h) + "\n" for h in history))
        bar = _progress(progress, total, step)
        model.train()
        t0 = time.perf_counter()
        try:
            for epoch in range(start_epoch, config.epochs):
                if step >= total:
                    break
                order = torch.randperm(len(train_set), generator=torch.Generator().manual_seed(
                    config.seed * 1_000_003 + epoch)).tolist()
                losses = []
                for b in range(steps_per_epoch):
                    if step >= total:
                        break
                    gen = torch.Generator().manual_seed((config.seed * 1_000_003 + epoch) * 100_003 + b)
                    idx = order[b * config.batch_size:(b + 1) * config.batch_size]
                    items = [augment_item(train_set[i], config, gen) for i in idx]
                    for group in opt.param_groups:
                        group["lr"] = _lr_at(step, total, config)
                    loss = _batch_loss(model, items, config)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    step += 1
                    losses.append(float(loss.detach()))
                    bar.update(label=f"epoch {epoch} loss {losses[-1]:.5f}",
                               postfix={"epoch": epoch, "loss": f"{losses[-1]:.4f}"})
                record: dict[str, Any] = {
                    "epoch": epoch, "step": step, "loss": config.loss, "train_loss": float(np.mean(losses)),
                    "lr": _lr_at(step, total, config), "elapsed_s": round(time.perf_counter() - t0, 3),
                }
                if val_set is not None and len(val_set) > 0:
                    record.update(_validate(model, val_set, config))
                history.append(record)
                with open(log_path, "a") as f:
                    f.write(json.dumps(record) + "\n")
                log.info("epoch %d: %s", epoch, json.dumps(
                    {k: v for k, v in record.items() if k != "val_levels"}))
                _save_checkpoint(ckpt, model, opt, epoch + 1, step, config, history)
                if on_epoch is not None:
                    on_epoch(record)
        finally:
            bar.close()
        model.eval()
        meta = {**dict(info or {}), "train_config": config.to_dict(), "steps": step, "history": history}
        save_model(out_path, model.cpu(), meta)
        return TrainResult(model=model.cpu(), history=history, out_path=out_path, steps=step)
    finally:
        torch.use_deterministic_algorithms(prev_det)


def _init_weights(model: DRMNet, init_path: str | Path, config: TrainConfig) -> dict[str, str]:
    """Copy the weights of ``init_path`` into ``model``; returns their path and sha256 for the metadata."""
    from glaresim.drm.weights import load_model

    init_model, init_info = load_model(init_path)
    if init_info.config != config.model:
        msg = (f"--init weights {init_info.path} have another model config ({init_info.config}) than the one "
               f"being trained ({config.model}); pass matching flags (e.g. --no-temporal)")
        raise ConfigError(msg, key="init")
    model.load_state_dict(init_model.state_dict())
    return {"path": init_info.path.name, "sha256": init_info.sha256}


def without_temporal(config: TrainConfig) -> TrainConfig:
    """``config`` with a network that never sees |delta depth| (its input channel always 0), for datasets
    without consecutive frames (``glaresim train --no-temporal``)."""
    return replace(config, model=replace(config.model, norm=replace(config.model.norm, temporal=False)))


def train_from_directory(
    dataset_dir: str | Path | Sequence[str | Path],
    out_path: str | Path,
    config: TrainConfig,
    *,
    size: tuple[int, int] | None = (320, 240),
    cache: bool = False,
    **kwargs: Any,
) -> TrainResult:
    """Train on rendered data set folders (``glaresim.dataset``), validating on held-out scenes.

    Args:
        dataset_dir: a folder readable by ``glaresim.dataset.DRMDataset``, or several; their frames are
            pooled and split by scene instance (``spec/seedN``) across all of them.
        out_path: weight file to write.
        config: hyper-parameters (``val_fraction`` and ``seed`` drive ``split_by_scene``).
        size: (width, height) the items are read at (default the DRM input, 320x240; the loss is taken at
            that resolution); None = native.
        cache: keep decoded items in memory (``DRMDataset(cache=True)``).
        kwargs: passed to ``train`` (log_path, checkpoint_dir, resume, progress, on_epoch, init_path).
    """
    from glaresim.dataset import DRMDataset

    dirs = [dataset_dir] if isinstance(dataset_dir, (str, Path)) else list(dataset_dir)
    if not dirs:
        msg = "no dataset folder given"
        raise ConfigError(msg, key="dataset")
    parts = [DRMDataset(d, size=size, cache=cache) for d in dirs]
    dataset, train_set, val_set, scenes = pool_and_split(parts, config.val_fraction, config.seed)
    resolved = [dataset_record(d) for d in dirs]  # commands, never this machine's folders
    info = {
        "dataset": resolved[0] if len(resolved) == 1 else resolved,
        "frames": len(dataset),
        "train_frames": len(train_set),
        "val_frames": len(val_set),
        "train_scenes": sorted({scenes[i] for i in train_set.indices}),
        "val_scenes": sorted({scenes[i] for i in val_set.indices}),
        "item_size": list(size) if size is not None else None,
        **dict(kwargs.pop("info", None) or {}),
    }
    return train(train_set, val_set, config, out_path, info=info, **kwargs)


def read_log(log_path: str | Path) -> list[dict]:
    """The records of a JSON-lines metrics log; raises ModelError naming the file and line if malformed."""
    log_path = Path(log_path)
    if not log_path.is_file():
        msg = "metrics log does not exist"
        raise ModelError(msg, path=log_path)
    records = []
    for n, line in enumerate(log_path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as err:
            msg = f"line {n} is not JSON ({err.msg})"
            raise ModelError(msg, path=log_path) from err
    return records


def plot_log(log_path: str | Path, out_png: str | Path) -> Path:
    """Plot a metrics log: losses (left) and validation AUPRC / F1 (right) per epoch, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = read_log(log_path)
    if not records:
        msg = "metrics log has no records"
        raise ModelError(msg, path=log_path)
    ep = [r["epoch"] for r in records]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 4))
    name = {"l1": "L1 (eq. 4)", "bce": "cross-entropy"}.get(records[-1].get("loss", "l1"), "loss")
    a0.plot(ep, [r["train_loss"] for r in records], label=f"train {name}")
    if any(r.get("val_loss") is not None for r in records):
        a0.plot(ep, [r.get("val_loss") for r in records], label=f"val {name}")
    a0.set_xlabel("epoch")
    a0.set_ylabel("loss")
    a0.legend()
    for key, label in (("val_auprc", "val AUPRC (unreliable, valid px)"), ("val_f1", "val F1 at tau")):
        if any(r.get(key) is not None for r in records):
            a1.plot(ep, [r.get(key) for r in records], label=label)
    a1.set_xlabel("epoch")
    a1.set_ylim(0.0, 1.0)
    a1.legend()
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return out_png
