"""Per-frame DRM inference: ``Reliability`` turns a ``Frame`` into R_t in [0, 1] at native resolution.

Algorithm 1, line 1 of the paper: R_t = DRM(I_t, D_t, |D_t - D_{t-1}|). Two backends run the same
network: onnxruntime (the default on CPU when it is installed) and eager PyTorch (the fallback). Both
get the same input (``frame_input``, NumPy/OpenCV, equal to ``prepare_input``) and the same output
handling (``native_reliability``: bilinear to the native resolution, R = 0 where the depth is invalid,
equal to ``to_native``), so they agree within float rounding. A weight file may carry a fitted
``NativeRefinement`` (``glaresim.drm.refine``), applied after that on both backends alike, and a
``ReliabilityCalibration`` (``glaresim.drm.calibrate``), the monotone map to P(reliable) applied last.
On onnxruntime the network can also run quantised to int8 (``precision='int8'``, ``int8_onnx_bytes``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import torch

from glaresim.dataset.torch_dataset import delta_depth_m
from glaresim.drm.calibrate import ReliabilityCalibration
from glaresim.drm.export import INPUT_NAME, int8_onnx_bytes, onnx_bytes
from glaresim.drm.model import DRMNet, InputNorm, prepare_input, to_native
from glaresim.drm.refine import NativeRefinement
from glaresim.drm.weights import WeightInfo, load_model, state_sha256
from glaresim.errors import ModelError
from glaresim.frame import Frame

__all__ = [
    "BACKENDS",
    "PRECISIONS",
    "REFINE_MODES",
    "Reliability",
    "delta_depth_m",
    "frame_input",
    "frame_tensors",
    "native_reliability",
]

BACKENDS = ("auto", "onnxruntime", "torch")
"""Accepted ``backend`` values: 'auto' = onnxruntime if importable, else torch."""
PRECISIONS = ("float", "int8")
"""Accepted ``precision`` values: 'float' = float32 on any backend; 'int8' = onnxruntime only."""
REFINE_MODES: dict[str, bool | str] = {"auto": "auto", "scaled": "scaled", "always": True, "never": False}
"""Names of the ``refine`` settings (``glaresim drm eval`` / ``glaresim validate --refine NAME``) -> the
``refine`` argument of ``Reliability``: 'always' = True, 'never' = False."""


def frame_tensors(frame: Frame, previous: Frame | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(rgb (1, 3, H, W) in [0, 1], depth_m (1, 1, H, W), delta_depth_m (1, 1, H, W)) of a frame.

    A frame without RGB (some real recordings) gets a black image: the model then relies on the depth
    channels alone (it was trained with RGB, so expect lower quality on such frames).
    """
    h, w = frame.shape
    if frame.rgb is None:
        rgb = torch.zeros(1, 3, h, w)
    else:
        rgb = torch.from_numpy(np.ascontiguousarray(frame.rgb.transpose(2, 0, 1))).float().div_(255.0)[None]
    prev = None if previous is None else previous.depth_m
    delta = delta_depth_m(frame.depth_m, prev)  # the dataset's definition: 0 where either is invalid
    depth = torch.from_numpy(np.ascontiguousarray(frame.depth_m))[None, None]
    return rgb, depth, torch.from_numpy(delta)[None, None]


def frame_input(frame: Frame, previous: Frame | None, norm: InputNorm, input_hw: tuple[int, int]) -> np.ndarray:
    """The (1, 5, h, w) float32 network input of a frame, with NumPy and OpenCV only (no torch threads).

    The same numbers as ``prepare_input(*frame_tensors(frame, previous), norm, input_hw)`` to float
    rounding (same resizing as the dataset items, same channel formulas),
    computed without torch so the onnxruntime path does not pay for torch's thread pool on a shared CPU,
    and with the per-pixel work at the network's size where it commutes with the resize.

    Raises:
        ValueError: ``previous`` has another shape.
    """
    import cv2

    h, w = frame.shape
    wh = (int(input_hw[1]), int(input_hw[0]))
    f32 = np.float32
    if frame.rgb is None:
        rgb = np.zeros((*wh[::-1], 3), np.float32)
    else:
        rgb = frame.rgb.astype(np.float32)
        if (w, h) != wh:
            shrink = wh[0] <= w and wh[1] <= h
            rgb = cv2.resize(rgb, wh, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        # scaled to [0, 1] after the (linear) resize, on 6x fewer values at 848x480: the same as scaling
        # first to float rounding (~1e-7)
        rgb *= f32(1.0 / 255.0)
    depth, prev = frame.depth_m, None if previous is None else previous.depth_m
    if prev is not None and prev.shape != depth.shape:
        msg = f"previous depth must have shape {depth.shape}, got {prev.shape}"
        raise ValueError(msg)
    if (w, h) != wh:
        # nearest sampling picks pixels, so |D_t - D_t-1| of the picked pixels is that of the full frames
        depth = cv2.resize(depth, wh, interpolation=cv2.INTER_NEAREST_EXACT)
        if prev is not None:
            prev = cv2.resize(np.ascontiguousarray(prev, np.float32), wh, interpolation=cv2.INTER_NEAREST_EXACT)
    valid = (depth >= f32(norm.depth_min_m)) & (depth <= f32(norm.depth_max_m))
    x = np.zeros((1, 5, *wh[::-1]), np.float32)
    x[0, :3] = ((np.clip(rgb, 0.0, 1.0) - f32(norm.rgb_mean)) / f32(norm.rgb_std)).transpose(2, 0, 1)
    x[0, 3] = np.where(valid, f32(norm.valid_offset) + f32(1.0 - norm.valid_offset) * depth / f32(norm.depth_max_m),
                       f32(0.0))
    if norm.temporal and prev is not None:
        x[0, 4] = np.tanh(np.abs(delta_depth_m(depth, prev)) / f32(norm.delta_scale_m))
    return x


def native_reliability(r_small: np.ndarray, depth_m: np.ndarray, norm: InputNorm) -> np.ndarray:
    """``to_native`` with OpenCV: (h, w) R -> (H, W) float32, bilinear (half-pixel), 0 where no depth."""
    import cv2

    h, w = depth_m.shape
    r = r_small if r_small.shape == (h, w) else cv2.resize(r_small, (w, h), interpolation=cv2.INTER_LINEAR)
    valid = (depth_m >= np.float32(norm.depth_min_m)) & (depth_m <= np.float32(norm.depth_max_m))
    return np.where(valid, np.clip(r, 0.0, 1.0), np.float32(0.0)).astype(np.float32)


class Reliability:
    """The DRM reliability source: ``Reliability()(frame, previous=None) -> (H, W) float32 R in [0, 1]``.

    Args:
        model_path: a DRM weight file; None = the shipped ``models/drm.safetensors``.
        backend: 'auto' (onnxruntime if installed, else torch), 'onnxruntime' or 'torch'.
        threads: intra-op threads of the backend, None = 2 for onnxruntime (a 2-core budget, see
            benchmarks/bench_drm.py) and torch's current setting; for torch a value is applied with
            ``torch.set_num_threads`` (process-wide) before each pass.
        model: an in-memory ``DRMNet`` to use instead of a file (tests, training-time evaluation); it is
            put in eval mode.
        onnx_path: an exported ONNX file to run instead of exporting in memory; it must come from the
            same weights (checked by the checksum in its metadata).
        max_previous_gap_s: a ``previous`` frame more than this many seconds older than the current one (or
            newer) is ignored, as if there were none: |D_t - D_{t-1}| is learnt from consecutive
            30 fps frames (``glaresim render --burst 2``), and a gap of several frames (a costmap fed every
            12th frame, a subsampled recording) shows motion the model never saw. None: always use it.
        refine: what to do with the weight file's ``NativeRefinement`` (fusion with native log-depth
            residuals, ``glaresim.drm.refine``), if it has one: 'scaled' (default, see below); 'auto' = apply
            it only to frames of the size it
            was fitted at (its ``fit['native_size']``; its windows are in pixels, and on real 1280x720
            ClearGrasp depth, resampled to the colour camera, it lowered AUPRC), the network's R alone
            otherwise; 'scaled' = apply it at every size with its windows scaled to the frame's width
            (``NativeRefinement.scaled_to_width``: the same field of view per window; on revision-3 held-out
            frames at 848x480 and on the real ClearGrasp frames it beats 'auto': models/card-notes.md);
            True = apply it at any size with the fitted windows; False = never. A ``NativeRefinement`` is
            applied as given.
        calibrate: what to do with the weight file's ``ReliabilityCalibration`` (R -> P(reliable), fitted on
            R after the refinement, ``glaresim.drm.calibrate``): 'auto' or True = apply it last, at every
            frame size, with the map fitted at the frame's width where it has one (``by_width``), else its
            general map; False = never. A ``ReliabilityCalibration`` is applied as given (the same way).
        precision: 'float' (default) or 'int8': the graph exported in memory is quantised by onnxruntime at
            load time (``int8_onnx_bytes``, calibrated on toy frames; about 1 s more to construct). On the
            revision-3 held-out frames AUPRC moved by at most 0.0011 at every level; R moved by 0.004 in
            the mean (99th percentile 0.04, single pixels up to 0.2 where the calibration's steep steps
            amplify a small change). The network pass took 0.85-0.89x the float time and the whole call
            0.88-0.95x, on 2 loaded cores (benchmarks/bench_drm.py). onnxruntime backend only, not with
            ``onnx_path``.
    Raises:
        ModelError: weights missing/corrupt, unknown backend or precision, int8 without onnxruntime or with
            ``onnx_path``, or an ONNX file from other weights.
    """

    def __init__(
        self,
        model_path: str | Path | None = None,
        backend: str = "auto",
        *,
        threads: int | None = None,
        model: DRMNet | None = None,
        onnx_path: str | Path | None = None,
        max_previous_gap_s: float | None = 0.07,
        refine: bool | str | NativeRefinement = "scaled",
        calibrate: bool | str | ReliabilityCalibration = "auto",
        precision: str = "float",
    ) -> None:
        if backend not in BACKENDS:
            msg = f"unknown DRM backend {backend!r}; choose one of {', '.join(BACKENDS)}"
            raise ModelError(msg, key="backend")
        if precision not in PRECISIONS:
            msg = f"unknown DRM precision {precision!r}; choose one of {', '.join(PRECISIONS)}"
            raise ModelError(msg, key="precision")
        if model is not None:
            self.model = model.eval()
            self.info: WeightInfo | None = None
        else:
            self.model, self.info = load_model(model_path)
        if backend == "auto":
            backend = "onnxruntime" if importlib.util.find_spec("onnxruntime") is not None else "torch"
        self.backend = backend
        if precision == "int8" and backend != "onnxruntime":
            msg = f"precision 'int8' runs on onnxruntime only, not on backend {backend!r}"
            raise ModelError(msg, key="precision")
        if precision == "int8" and onnx_path is not None:
            msg = "precision 'int8' quantises the graph exported in memory; an onnx_path file runs as it is"
            raise ModelError(msg, key="precision")
        self.precision = precision
        if not (isinstance(refine, (bool, NativeRefinement)) or refine in ("auto", "scaled")):
            msg = f"refine must be 'auto', 'scaled', True, False or a NativeRefinement, got {refine!r}"
            raise ModelError(msg, key="refine")
        if isinstance(refine, NativeRefinement):
            self.refinement: NativeRefinement | None = refine
        else:
            self.refinement = self.info.refinement if refine and self.info is not None else None
        size = None if self.refinement is None else self.refinement.fit.get("native_size")
        self._refine_size = tuple(size) if refine == "auto" and size else None
        self._refine_scaled = refine == "scaled"
        self._scaled: dict[int, NativeRefinement] = {}
        if not (isinstance(calibrate, (bool, ReliabilityCalibration)) or calibrate == "auto"):
            msg = f"calibrate must be 'auto', True, False or a ReliabilityCalibration, got {calibrate!r}"
            raise ModelError(msg, key="calibrate")
        if isinstance(calibrate, ReliabilityCalibration):
            self.calibration: ReliabilityCalibration | None = calibrate
        else:
            self.calibration = self.info.calibration if calibrate and self.info is not None else None
        self.threads = threads
        self.max_previous_gap_s = max_previous_gap_s
        self._session = None
        if backend == "onnxruntime":
            self._session = self._make_session(onnx_path)

    def _make_session(self, onnx_path: str | Path | None):
        try:
            import onnxruntime as ort
        except ImportError as err:
            msg = "backend 'onnxruntime' requested but onnxruntime is not installed (pip install onnxruntime)"
            raise ModelError(msg, key="backend") from err
        if onnx_path is not None:
            import onnx
            from google.protobuf.message import DecodeError

            onnx_path = Path(onnx_path)
            try:
                proto = onnx.load_from_string(onnx_path.read_bytes())
            except (OSError, DecodeError) as err:
                msg = f"cannot read the ONNX file ({err})"
                raise ModelError(msg, path=onnx_path) from err
            props = {p.key: p.value for p in proto.metadata_props}
            want = state_sha256(self.model)
            if props.get("weights_tensors_sha256") != want:
                msg = "ONNX file was not exported from these weights (weights_tensors_sha256 differs)"
                raise ModelError(msg, path=onnx_path, key="weights_tensors_sha256")
            data = proto.SerializeToString()
        elif self.precision == "int8":
            data = int8_onnx_bytes(self.model)
        else:
            data = onnx_bytes(self.model)
        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.intra_op_num_threads = self.threads if self.threads is not None else 2
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        # no busy-waiting between ops: on a CPU shared with the costmap and other nodes spinning threads
        # cost more than they save (benchmarks/bench_drm.py measures both)
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        return ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])

    def predict_input(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 5, 240, 320) prepared input -> (N, 1, 240, 320) float32 R at the network resolution."""
        if self._session is not None:
            out = self._session.run(None, {INPUT_NAME: x.numpy()})[0]
            return torch.from_numpy(out)
        with torch.inference_mode():
            if self.threads is not None:
                torch.set_num_threads(self.threads)
            return self.model(x)

    def predict(self, rgb: torch.Tensor, depth_m: torch.Tensor, delta: torch.Tensor, *,
                refine: bool = True) -> torch.Tensor:
        """Physical inputs (N, 3|1|1, H, W) -> (N, 1, H, W) R in [0, 1] at native resolution (0 = no depth),
        as ``__call__`` gives; ``refine=False``: the network's R alone (no refinement, no calibration)."""
        norm = self.model.config.norm
        x = prepare_input(rgb, depth_m, delta, norm, self.model.config.input_hw)
        r = to_native(self.predict_input(x), depth_m, norm)
        return self.refine_native(r, depth_m) if refine else r

    def refine_native(self, r: torch.Tensor, depth_m: torch.Tensor, *, calibrate: bool = True) -> torch.Tensor:
        """(N, 1, H, W) network R at native resolution -> final R: this source's refinement (skipped when it
        has none, or under 'auto' for another frame size), then its calibration (``calibrate=False``: not);
        ``depth_m`` the (N, 1, H, W) native depth."""
        if self.refines(r.shape[-2], r.shape[-1]):
            d = torch.as_tensor(depth_m).reshape(r.shape)
            out = [self._refined(r[i, 0].numpy(), d[i, 0].numpy()) for i in range(r.shape[0])]
            r = torch.from_numpy(np.stack(out))[:, None]
        return self.calibrate_native(r) if calibrate else r

    def calibrate_native(self, r: torch.Tensor) -> torch.Tensor:
        """R after the refinement -> this source's calibrated R (unchanged without a calibration)."""
        if self.calibration is None:
            return r
        return torch.from_numpy(self.calibration.apply_native(torch.as_tensor(r).numpy()))

    def refines(self, height: int, width: int) -> bool:
        """Whether R of a (height, width) frame gets the native refinement."""
        if self.refinement is None:
            return False
        return self._refine_size is None or tuple(self._refine_size) == (int(width), int(height))

    def _refined(self, r_native: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        norm = self.model.config.norm
        d = np.nan_to_num(depth_m.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        valid = (d >= np.float32(norm.depth_min_m)) & (d <= np.float32(norm.depth_max_m))
        refinement = self.refinement
        if self._refine_scaled:
            width = int(r_native.shape[1])
            if width not in self._scaled:
                self._scaled[width] = refinement.scaled_to_width(width)
            refinement = self._scaled[width]
        return refinement.apply(r_native, d, valid)

    def __call__(self, frame: Frame, previous: Frame | None = None) -> np.ndarray:
        """R_t of ``frame`` ((H, W) float32 in [0, 1]); ``previous`` supplies |D_t - D_{t-1}| (else 0; also
        when it is more than ``max_previous_gap_s`` older)."""
        if previous is not None and previous.shape != frame.shape:
            msg = f"previous frame has shape {previous.shape}, current {frame.shape}: cannot form |D_t - D_t-1|"
            raise ValueError(msg)
        if previous is not None and self.max_previous_gap_s is not None:
            gap_s = float(frame.timestamp_s) - float(previous.timestamp_s)
            if not 0.0 <= gap_s <= self.max_previous_gap_s:  # equal stamps: frames without times, kept
                previous = None
        c = self.model.config
        x = frame_input(frame, previous, c.norm, c.input_hw)
        if self._session is not None:
            r = self._session.run(None, {INPUT_NAME: x})[0]
        else:
            r = self.predict_input(torch.from_numpy(x)).numpy()
        r_native = native_reliability(np.ascontiguousarray(r[0, 0]), frame.depth_m, c.norm)
        if self.refines(*r_native.shape):
            r_native = self._refined(r_native, frame.depth_m)
        return r_native if self.calibration is None else self.calibration.apply_native(r_native)
