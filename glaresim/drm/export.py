"""ONNX export of DRM-Net, built node by node from the weights (no tracing), so the file is deterministic.

The graph is the network of ``glaresim.drm.model`` with batch norm folded into the convs: input
``input`` (N, 5, H, W) float32 (the output of ``prepare_input``; H, W = the model's ``input_hw``),
output ``reliability`` (N, 1, H, W) float32 in [0, 1]. Upsampling is ONNX ``Resize`` (linear,
half_pixel), which is PyTorch's bilinear with ``align_corners=False``. The file records the weights'
``tensors_sha256`` and the model config in its metadata, so a shipped ONNX file can be checked against
the weights it came from.

``int8_onnx_bytes`` is the same graph quantised by onnxruntime (static, QDQ: 7-bit int8 weights per
output channel, uint8 activations with min/max ranges), built in memory from the weights; its default
calibration inputs are the deterministic toy frames of ``glaresim.drm.toy`` (no data files). On the
revision-3 held-out frames it kept AUPRC within 0.0011 of the float graph at every level, calibrated on
those toy frames or on training frames alike (``benchmarks/bench_drm.py`` times it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from glaresim.drm.model import DRMNet, fused_conv_params
from glaresim.drm.weights import state_sha256

__all__ = [
    "DEFAULT_OPSET",
    "INPUT_NAME",
    "OUTPUT_NAME",
    "export_onnx",
    "int8_calibration_inputs",
    "int8_onnx_bytes",
    "onnx_bytes",
]

DEFAULT_OPSET = 17
"""ONNX opset of exported graphs (Resize with half_pixel linear: opset >= 13)."""
INPUT_NAME = "input"
"""Name of the graph input."""
OUTPUT_NAME = "reliability"
"""Name of the graph output."""


def onnx_bytes(model: DRMNet, opset: int = DEFAULT_OPSET) -> bytes:
    """Serialised ONNX model of ``model`` (same weights, same output within float rounding)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    import glaresim

    in_h, in_w = (int(v) for v in model.config.input_hw)
    fused = fused_conv_params(model)  # batch norm folded into the convs (eval statistics)
    inits: list = []
    nodes: list = []

    def init(name: str, value: torch.Tensor) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(value.cpu().numpy()), name))
        return name

    def conv(x: str, prefix: str, out: str, *, groups: int = 1, stride: int = 1) -> str:
        w, b = fused[prefix]
        k = int(w.shape[-1])
        ins = [x, init(f"{prefix}.weight", w)]
        if b is not None:
            ins.append(init(f"{prefix}.bias", b))
        nodes.append(helper.make_node(
            "Conv", ins, [out], name=out, group=groups, strides=[stride, stride],
            pads=[k // 2] * 4, kernel_shape=[k, k], dilations=[1, 1],
        ))
        return out

    def relu(x: str) -> str:
        out = f"{x}_relu"
        nodes.append(helper.make_node("Relu", [x], [out], name=out))
        return out

    def separable(x: str, prefix: str, stride: int) -> str:
        c_in = int(fused[f"{prefix}.dw"][0].shape[0])
        y = conv(x, f"{prefix}.dw", f"{prefix}.dw", groups=c_in, stride=stride)
        return relu(conv(y, f"{prefix}.pw.conv", f"{prefix}.pw"))

    feats = [relu(conv(INPUT_NAME, "stem.conv", "stem"))]
    for i in range(len(model.encoder)):
        feats.append(separable(feats[-1], f"encoder.{i}", stride=2))
    inits.append(numpy_helper.from_array(np.array([1.0, 1.0, 2.0, 2.0], dtype=np.float32), "scales_x2"))
    y = feats[-1]
    for i, skip in enumerate(feats[-2::-1]):
        up = f"decoder.{i}.up"
        nodes.append(helper.make_node(
            "Resize", [y, "", "scales_x2"], [up], name=up, mode="linear",
            coordinate_transformation_mode="half_pixel",
        ))
        cat = f"decoder.{i}.cat"
        nodes.append(helper.make_node("Concat", [up, skip], [cat], name=cat, axis=1))
        y = separable(cat, f"decoder.{i}.conv", stride=1)
    logits = conv(y, "head", "head")
    nodes.append(helper.make_node("Sigmoid", [logits], [OUTPUT_NAME], name="sigmoid"))

    graph = helper.make_graph(
        nodes, "drm_net",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["N", 5, in_h, in_w])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["N", 1, in_h, in_w])],
        initializer=inits,
    )
    proto = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", opset)], producer_name="glaresim",
        producer_version=glaresim.__version__,
    )
    proto.ir_version = min(proto.ir_version, 8)  # readable by onnxruntime >= 1.14
    helper.set_model_props(proto, {
        "weights_tensors_sha256": state_sha256(model),
        "config": json.dumps(model.config.to_dict(), sort_keys=True),
    })
    onnx.checker.check_model(proto)
    return proto.SerializeToString(deterministic=True)


def export_onnx(model: DRMNet, out_path: str | Path, opset: int = DEFAULT_OPSET) -> Path:
    """Write ``onnx_bytes(model, opset)`` to ``out_path`` atomically; returns the path."""
    import os

    out_path = Path(out_path)
    data = onnx_bytes(model, opset)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.tmp{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, out_path)
    return out_path


def int8_calibration_inputs(model: DRMNet, n_frames: int = 6) -> np.ndarray:
    """(n_frames, 5, h, w) float32 network inputs of ``glaresim.drm.toy`` frames (seed 0, L0/L1/L2 in turn)
    at the model's input size: the default calibration set of ``int8_onnx_bytes``."""
    from glaresim.drm.model import prepare_input
    from glaresim.drm.toy import ToyGlareDataset

    h, w = (int(v) for v in model.config.input_hw)
    toy = ToyGlareDataset(n_frames=n_frames, height=h, width=w, seed=0)
    c = model.config
    xs = [prepare_input(it["rgb"][None], it["depth_m"][None], it["delta_depth_m"][None], c.norm, c.input_hw)
          for it in (toy[i] for i in range(len(toy)))]
    return torch.cat(xs).numpy()


def int8_onnx_bytes(model: DRMNet, calibration: np.ndarray | None = None, opset: int = DEFAULT_OPSET) -> bytes:
    """``onnx_bytes(model, opset)`` quantised to int8 by ``onnxruntime.quantization.quantize_static``.

    QDQ format, int8 weights per output channel, uint8 activations with min/max ranges over the
    ``calibration`` inputs ((N, 5, h, w) float32 as ``prepare_input`` gives; None:
    ``int8_calibration_inputs(model)``). Weights use 7 bits (``reduce_range``): x86 CPUs without VNNI
    multiply uint8 by int8 in pairs summed into int16, which 8-bit weights can saturate; on the held-out
    frames 7 bits cost no AUPRC (within 0.0011 of float either way). Deterministic for the same weights
    and inputs; the metadata (``weights_tensors_sha256``, config) is kept. The quantiser works on files, so
    it runs in a temporary folder that is removed afterwards.
    """
    import tempfile

    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    x = int8_calibration_inputs(model) if calibration is None else np.asarray(calibration, dtype=np.float32)
    if x.ndim != 4 or x.shape[1] != 5 or len(x) == 0:
        msg = f"calibration must have shape (N, 5, H, W) with N >= 1, got {x.shape}"
        raise ValueError(msg)

    class _Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._items = iter([{INPUT_NAME: np.ascontiguousarray(x[i:i + 1])} for i in range(len(x))])

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self._items, None)

    with tempfile.TemporaryDirectory(prefix="glaresim-drm-int8-") as tmp:
        float_path, pre_path, int8_path = (Path(tmp) / f"{n}.onnx" for n in ("float", "pre", "int8"))
        float_path.write_bytes(onnx_bytes(model, opset))
        quant_pre_process(float_path, pre_path, skip_symbolic_shape=True)  # shape inference for the quantiser
        quantize_static(
            pre_path, int8_path, _Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, reduce_range=True,
            calibrate_method=CalibrationMethod.MinMax,
        )
        return int8_path.read_bytes()
