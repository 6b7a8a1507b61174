"""DRM-Net: the compact depthwise-separable U-Net of the paper's Table I, and its input normalisation.

Layout (``DRMConfig()``, input 5 x 240 x 320):

=========  ==========================================================  ==========  ===========
block      layers                                                      out (C,H,W)  weights
=========  ==========================================================  ==========  ===========
stem       conv3x3 5->16                                               16,240,320   720
enc1..4    DW3x3 stride 2 + PW1x1: 16->32->64->96->128                 .., 15, 20   22,864
dec0..3    upsample x2 (bilinear) + concat skip + DW3x3 + PW1x1:       16,240,320   40,336
           (128+96)->96, (96+64)->64, (64+32)->32, (32+16)->16
head       conv1x1 16->1 + sigmoid                                     1,240,320    16
=========  ==========================================================  ==========  ===========

The stem conv and every pointwise conv are followed by batch normalisation and ReLU (the depthwise convs
are linear; the head is a conv with a bias, then the sigmoid). Batch norm keeps the net out of the
sigmoid saturation trap of an L1 loss (without it, training stalled at R = 1 on the toy problem); for
inference it
folds into the preceding conv (``fused_conv_params``), which then carries a bias: the deployed network
has 63,936 conv weights + 545 biases = 64,481 parameters (training form: 63,936 + 1,088 BN affine + 1).
Table I's conv weights are reproduced exactly for the stem (720), Enc1-4 (22,864) and the head (16);
this decoder has 40,336 weights where Table I lists 38,336 (``models/MODEL_CARD.md`` compares the
blocks); its cost at 320x240 is 0.3444 GMAC against Table I's 0.344 GMAC, which is why we kept it.

The network predicts at 320x240; ``to_native`` brings R back to the native depth resolution
bilinearly, as the paper does, and sets R = 0 where the native depth is invalid (the target there).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from glaresim.errors import ConfigError

__all__ = [
    "INPUT_HW",
    "DRMConfig",
    "DRMNet",
    "InputNorm",
    "block_parameter_counts",
    "fused_conv_params",
    "init_convs",
    "prepare_input",
    "to_native",
    "unet_features",
    "upsample_to",
]

INPUT_HW: tuple[int, int] = (240, 320)
"""(H, W) of the network input (paper: 320x240)."""


@dataclass(frozen=True)
class InputNorm:
    """How physical inputs become the 5 network channels (RGB, depth, |delta depth|).

    Channels: 0-2 ``(rgb - 0.5) / 0.25``; 3 depth: 0 where invalid, else
    ``valid_offset + (1 - valid_offset) * min(depth_m, depth_max_m) / depth_max_m``; 4
    ``tanh(|delta depth| / delta_scale_m)``. Validity is cued by the depth channel itself: a valid pixel
    reads at least ``valid_offset``, an invalid one exactly 0, so no sixth channel is needed.
    """

    depth_min_m: float = 0.17
    """Depths below this count as invalid (Table II range, metres)."""
    depth_max_m: float = 10.0
    """Depths above this count as invalid; valid depth is scaled by it (Table II range, metres)."""
    valid_offset: float = 0.2
    """Depth-channel value of a valid pixel at 0 m: the gap between invalid (0) and any valid reading."""
    delta_scale_m: float = 0.5
    """Scale of the temporal-difference channel, metres (tanh(|dD| / scale))."""
    temporal: bool = True
    """Feed the temporal-difference channel (the paper's optional input); False: channel 4 is always 0,
    for a model trained on frames without predecessors (a dataset rendered with a pose stride has no
    consecutive frames, so it never saw a nonzero difference and must not be shown one)."""
    rgb_mean: float = 0.5
    """Subtracted from RGB in [0, 1]."""
    rgb_std: float = 0.25
    """RGB is divided by this after the mean is subtracted."""


@dataclass(frozen=True)
class DRMConfig:
    """Architecture of DRM-Net; the defaults are the paper's Table I."""

    in_channels: int = 5
    """Input channels: RGB, depth, |delta depth| (Table I)."""
    stem_channels: int = 16
    """Stem conv3x3 output channels (Table I)."""
    encoder_channels: tuple[int, ...] = (32, 64, 96, 128)
    """Output channels of Enc1..Enc4, each at half the previous resolution (Table I: 32-128)."""
    decoder_channels: tuple[int, ...] = (96, 64, 32, 16)
    """Output channels of Dec0..Dec3, each at twice the previous resolution (Table I: 96-16)."""
    batch_norm: bool = True
    """Batch norm after the stem and every pointwise conv (folded away for inference); False: those
    convs carry a bias instead."""
    input_hw: tuple[int, int] = INPUT_HW
    """(H, W) the inputs are resized to (paper: 240x320; both divisible by 16)."""
    norm: InputNorm = field(default_factory=InputNorm)
    """Input normalisation (part of the model: stored with the weights)."""

    def __post_init__(self) -> None:
        if len(self.decoder_channels) != len(self.encoder_channels):
            msg = (f"DRMConfig needs one decoder block per encoder block, got {len(self.encoder_channels)} "
                   f"encoder and {len(self.decoder_channels)} decoder channels")
            raise ConfigError(msg, key="decoder_channels")
        if len(self.input_hw) != 2 or self.input_hw[0] % 16 or self.input_hw[1] % 16 or min(self.input_hw) < 16:
            msg = f"DRMConfig.input_hw must be two positive multiples of 16, got {self.input_hw}"
            raise ConfigError(msg, key="input_hw")
        if self.in_channels != 5:
            msg = f"DRMConfig.in_channels must be 5 (RGB, depth, |delta depth|), got {self.in_channels}"
            raise ConfigError(msg, key="in_channels")

    def to_dict(self) -> dict:
        """JSON-serialisable form (stored in the weight file)."""
        d = asdict(self)
        d["encoder_channels"] = list(self.encoder_channels)
        d["decoder_channels"] = list(self.decoder_channels)
        d["input_hw"] = list(self.input_hw)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> DRMConfig:
        """Inverse of ``to_dict``; raises KeyError/TypeError/ValueError on a malformed dict."""
        d = dict(d)
        d["encoder_channels"] = tuple(int(c) for c in d["encoder_channels"])
        d["decoder_channels"] = tuple(int(c) for c in d["decoder_channels"])
        d["input_hw"] = tuple(int(c) for c in d.get("input_hw", INPUT_HW))
        d["norm"] = InputNorm(**d["norm"])
        return cls(**d)


class ConvNorm(nn.Module):
    """A conv, then batch norm (or the conv's own bias when ``batch_norm`` is False)."""

    def __init__(self, conv: nn.Conv2d, batch_norm: bool) -> None:
        super().__init__()
        self.conv = conv
        self.bn = nn.BatchNorm2d(conv.out_channels) if batch_norm else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(x)
        return self.bn(y) if self.bn is not None else y


def _conv_norm(c_in: int, c_out: int, k: int, batch_norm: bool, *, stride: int = 1) -> ConvNorm:
    return ConvNorm(nn.Conv2d(c_in, c_out, k, stride=stride, padding=k // 2, bias=not batch_norm), batch_norm)


class SeparableBlock(nn.Module):
    """Depthwise 3x3 (optionally strided), pointwise 1x1 (+ batch norm) and ReLU."""

    def __init__(self, c_in: int, c_out: int, stride: int, batch_norm: bool) -> None:
        super().__init__()
        self.dw = nn.Conv2d(c_in, c_in, 3, stride=stride, padding=1, groups=c_in, bias=False)
        self.pw = _conv_norm(c_in, c_out, 1, batch_norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.pw(self.dw(x)))


class DecoderBlock(nn.Module):
    """Upsample x2 bilinearly, concatenate the skip, then a ``SeparableBlock``."""

    def __init__(self, c_in: int, c_skip: int, c_out: int, batch_norm: bool) -> None:
        super().__init__()
        self.conv = SeparableBlock(c_in + c_skip, c_out, stride=1, batch_norm=batch_norm)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.conv(torch.cat([x, skip], dim=1))




def unet_features(x: torch.Tensor, stem: nn.Module, encoder: Sequence[nn.Module],
                  decoder: Sequence[nn.Module]) -> torch.Tensor:
    """The U-Net pass of DRM-Net and the glass head: ReLU(stem(x)), the encoder blocks in turn, then each
    decoder block with the encoder feature of its scale as the skip. (N, C, H, W) -> the last decoder
    block's features."""
    feats = [F.relu(stem(x))]
    for block in encoder:
        feats.append(block(feats[-1]))
    y = feats[-1]
    for block, skip in zip(decoder, feats[-2::-1], strict=True):
        y = block(y, skip)
    return y

def init_convs(module: nn.Module) -> None:
    """Kaiming-normal weights (ReLU gain) and zero biases for every Conv2d in ``module``, in module order (the
    order fixes what a seed draws)."""
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)

class DRMNet(nn.Module):
    """DRM-Net (paper Table I). ``forward`` maps (N, 5, 240, 320) inputs to (N, 1, 240, 320) R in [0, 1].

    Any input size divisible by 16 works; the paper's is 320x240 (``INPUT_HW``).
    """

    def __init__(self, config: DRMConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else DRMConfig()
        c = self.config
        self.stem = _conv_norm(c.in_channels, c.stem_channels, 3, c.batch_norm)
        chans = [c.stem_channels, *c.encoder_channels]
        self.encoder = nn.ModuleList(
            SeparableBlock(chans[i], chans[i + 1], stride=2, batch_norm=c.batch_norm)
            for i in range(len(c.encoder_channels))
        )
        skips = chans[:-1][::-1]  # Enc3, Enc2, Enc1, stem outputs
        dec_in = [chans[-1], *c.decoder_channels[:-1]]
        self.decoder = nn.ModuleList(
            DecoderBlock(dec_in[i], skips[i], c.decoder_channels[i], batch_norm=c.batch_norm)
            for i in range(len(c.decoder_channels))
        )
        self.head = nn.Conv2d(c.decoder_channels[-1], 1, 1, bias=True)
        self._init_weights()

    def _init_weights(self) -> None:
        init_convs(self)
        nn.init.normal_(self.head.weight, std=0.01)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 5, H, W) normalised input -> (N, 1, H, W) pre-sigmoid scores."""
        if x.ndim != 4 or x.shape[1] != self.config.in_channels:
            msg = f"DRMNet input must have shape (N, {self.config.in_channels}, H, W), got {tuple(x.shape)}"
            raise ValueError(msg)
        div = 2 ** len(self.encoder)
        if x.shape[2] % div or x.shape[3] % div:
            msg = f"DRMNet input height and width must be divisible by {div}, got {tuple(x.shape[2:])}"
            raise ValueError(msg)
        return self.head(unet_features(x, self.stem, self.encoder, self.decoder))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 5, H, W) normalised input -> (N, 1, H, W) reliability R in [0, 1]."""
        return torch.sigmoid(self.logits(x))


def block_parameter_counts(model: DRMNet) -> dict[str, dict[str, int]]:
    """Parameters per Table I block.

    Returns:
        {'Stem'|'Enc1-4'|'Dec0-3'|'Head': {'weights': conv weights, 'biases': conv biases,
        'bn': batch-norm affine parameters, 'deployed': weights + one bias per output channel of a
        conv that has a bias or a batch norm (the BN-folded inference network)}}.
    """
    groups = {"Stem": model.stem, "Enc1-4": model.encoder, "Dec0-3": model.decoder, "Head": model.head}
    out = {}
    for name, module in groups.items():
        convs = [m for m in module.modules() if isinstance(m, nn.Conv2d)]
        bns = [m for m in module.modules() if isinstance(m, nn.BatchNorm2d)]
        w = sum(m.weight.numel() for m in convs)
        b = sum(m.bias.numel() for m in convs if m.bias is not None)
        bn = sum(m.weight.numel() + m.bias.numel() for m in bns)
        out[name] = {"weights": w, "biases": b, "bn": bn, "deployed": w + b + bn // 2}
    return out


def fused_conv_params(model: DRMNet) -> dict[str, tuple[torch.Tensor, torch.Tensor | None]]:
    """Every conv's (weight, bias) with its batch norm (eval statistics) folded in, by module name.

    W' = W * gamma / sqrt(var + eps), b' = beta + (b - mean) * gamma / sqrt(var + eps). Names are those
    of the ``nn.Conv2d`` modules (e.g. 'stem.conv', 'encoder.0.dw', 'encoder.0.pw.conv', 'head').
    """
    out: dict[str, tuple[torch.Tensor, torch.Tensor | None]] = {}
    modules = dict(model.named_modules())
    for name, m in modules.items():
        if not isinstance(m, nn.Conv2d):
            continue
        w = m.weight.detach().float()
        b = m.bias.detach().float() if m.bias is not None else None
        parent = modules.get(name.rsplit(".", 1)[0]) if name.endswith(".conv") else None
        if isinstance(parent, ConvNorm) and parent.bn is not None:
            bn = parent.bn
            scale = bn.weight.detach().float() / torch.sqrt(bn.running_var.float() + bn.eps)
            b0 = b if b is not None else torch.zeros_like(scale)
            b = bn.bias.detach().float() + (b0 - bn.running_mean.float()) * scale
            w = w * scale.view(-1, 1, 1, 1)
        out[name] = (w, b)
    return out


def _as_nchw(x: torch.Tensor | np.ndarray, channels: int, name: str) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).to(torch.float32)
    if t.ndim == 3:
        t = t.unsqueeze(0)
    if t.ndim != 4 or t.shape[1] != channels:
        msg = f"{name} must have shape ({channels}, H, W) or (N, {channels}, H, W), got {tuple(t.shape)}"
        raise ValueError(msg)
    return t


def _resize_like_dataset(
    rgb: torch.Tensor, depth_m: torch.Tensor, delta_m: torch.Tensor, size_hw: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Resize (N, C, H, W) inputs as ``glaresim.dataset.torch_dataset`` resizes its items (OpenCV)."""
    import cv2

    h, w = rgb.shape[-2:]
    shrink = size_hw[1] <= w and size_hw[0] <= h
    wh = (size_hw[1], size_hw[0])
    rgb_out, d_out, dd_out = [], [], []
    for i in range(rgb.shape[0]):
        img = np.ascontiguousarray(rgb[i].permute(1, 2, 0).numpy())
        img = cv2.resize(img, wh, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        rgb_out.append(torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1))))
        for src, dst in ((depth_m, d_out), (delta_m, dd_out)):
            plane = cv2.resize(np.ascontiguousarray(src[i, 0].numpy()), wh, interpolation=cv2.INTER_NEAREST_EXACT)
            dst.append(torch.from_numpy(plane)[None])
    return torch.stack(rgb_out), torch.stack(d_out), torch.stack(dd_out)


def prepare_input(
    rgb: torch.Tensor | np.ndarray,
    depth_m: torch.Tensor | np.ndarray,
    delta_depth_m: torch.Tensor | np.ndarray,
    norm: InputNorm | None = None,
    input_hw: tuple[int, int] = INPUT_HW,
) -> torch.Tensor:
    """Normalise and resize physical inputs to the (N, 5, 240, 320) float32 network input.

    Args:
        rgb: (N, 3, H, W) or (3, H, W) float in [0, 1].
        depth_m: (N, 1, H, W) or (1, H, W) z-depth, metres, 0 = invalid (outside
            [depth_min_m, depth_max_m] also counts as invalid).
        delta_depth_m: (N, 1, H, W) or (1, H, W) |D_t - D_{t-1}|, metres (0 where unknown).
        norm: the normalisation (``InputNorm()`` if None); see ``InputNorm`` for the channel formulas.
        input_hw: network input (H, W) (a model's ``config.input_hw``; the paper's 240x320 by default).
    Returns:
        (N, 5, *input_hw) float32. Resizing is the one ``glaresim.dataset.DRMDataset`` uses for its
        items (so training and inference inputs match): RGB by area averaging when shrinking, bilinear
        when enlarging; depth and delta depth by centred nearest-neighbour sampling, so that no depth is
        invented across hole borders and the 0 = invalid cue stays exact.
    """
    norm = norm if norm is not None else InputNorm()
    rgb_t = _as_nchw(rgb, 3, "rgb")
    d = _as_nchw(depth_m, 1, "depth_m")
    dd = _as_nchw(delta_depth_m, 1, "delta_depth_m")
    if not (rgb_t.shape[0] == d.shape[0] == dd.shape[0] and rgb_t.shape[2:] == d.shape[2:] == dd.shape[2:]):
        msg = (f"rgb, depth_m and delta_depth_m must agree in N, H and W, got {tuple(rgb_t.shape)}, "
               f"{tuple(d.shape)} and {tuple(dd.shape)}")
        raise ValueError(msg)
    d = torch.nan_to_num(d, nan=0.0, posinf=0.0, neginf=0.0)
    dd = torch.nan_to_num(dd, nan=0.0, posinf=0.0, neginf=0.0).abs()
    size = (int(input_hw[0]), int(input_hw[1]))
    if tuple(d.shape[2:]) != size:
        rgb_t, d, dd = _resize_like_dataset(rgb_t, d, dd, size)
    valid = (d >= norm.depth_min_m) & (d <= norm.depth_max_m)
    depth_ch = torch.where(
        valid, norm.valid_offset + (1.0 - norm.valid_offset) * d / norm.depth_max_m, torch.zeros_like(d)
    )
    delta_ch = torch.tanh(dd / norm.delta_scale_m) if norm.temporal else torch.zeros_like(dd)
    rgb_ch = (rgb_t.clamp(0.0, 1.0) - norm.rgb_mean) / norm.rgb_std
    return torch.cat([rgb_ch, depth_ch, delta_ch], dim=1).contiguous()


def upsample_to(reliability: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(N, 1, h, w) R -> (N, 1, height, width), bilinear (half-pixel centres), clamped to [0, 1]."""
    if reliability.ndim != 4 or reliability.shape[1] != 1:
        msg = f"reliability must have shape (N, 1, h, w), got {tuple(reliability.shape)}"
        raise ValueError(msg)
    if tuple(reliability.shape[2:]) == (height, width):
        return reliability
    out = F.interpolate(reliability, size=(height, width), mode="bilinear", align_corners=False)
    return out.clamp(0.0, 1.0)


def to_native(reliability: torch.Tensor, depth_m: torch.Tensor, norm: InputNorm | None = None) -> torch.Tensor:
    """R at the native depth resolution: bilinear upsampling, then R = 0 where the depth is invalid.

    Eqs. (2)-(3) give an invalid pixel the target 0, and a pixel without depth carries no point to the
    costmap, so the exact native validity mask replaces what the 320x240 network could only resolve
    coarsely (isolated holes vanish in the downsampled input).

    Args:
        reliability: (N, 1, h, w) network output in [0, 1].
        depth_m: (N, 1, H, W) native z-depth, metres, 0 = invalid (outside the ``norm`` range: invalid).
    Returns:
        (N, 1, H, W) float32 R in [0, 1].
    """
    norm = norm if norm is not None else InputNorm()
    if depth_m.ndim != 4 or depth_m.shape[1] != 1 or depth_m.shape[0] != reliability.shape[0]:
        msg = f"depth_m must have shape ({reliability.shape[0]}, 1, H, W), got {tuple(depth_m.shape)}"
        raise ValueError(msg)
    r = upsample_to(reliability, int(depth_m.shape[-2]), int(depth_m.shape[-1]))
    valid = (depth_m >= norm.depth_min_m) & (depth_m <= norm.depth_max_m)
    return torch.where(valid.to(r.device), r, torch.zeros_like(r))
