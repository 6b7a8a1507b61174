"""DRM-Net: per-pixel depth reliability maps (paper Sec. III, Table I, eqs. 2-4).

- ``DRMNet`` / ``DRMConfig`` / ``prepare_input`` / ``to_native``: the network and its input/output handling;
- ``train`` / ``TrainConfig``: L1 training (eq. 4) on any torch Dataset of ``glaresim.dataset``-style items;
- ``Reliability``: the costmap's reliability source, Frame -> (H, W) R in [0, 1] (onnxruntime or torch);
- ``load_model`` / ``save_model``: safetensors weight files with a checksum; ``export_onnx``;
- ``evaluate_reliability``: AUPRC / F1 at tau per glare level against validity, depth-variance
  and depth-residual baselines.
"""

from glaresim.drm.evaluate import (
    evaluate_directory,
    evaluate_reliability,
    local_depth_residual_reliability,
    local_depth_variance_reliability,
)
from glaresim.drm.export import export_onnx, onnx_bytes
from glaresim.drm.infer import Reliability, delta_depth_m
from glaresim.drm.model import INPUT_HW, DRMConfig, DRMNet, InputNorm, prepare_input, to_native
from glaresim.drm.train import TrainConfig, plot_log, split_by_scene, train, train_from_directory
from glaresim.drm.weights import default_model_path, load_model, save_model

__all__ = [
    "INPUT_HW",
    "DRMConfig",
    "DRMNet",
    "InputNorm",
    "Reliability",
    "TrainConfig",
    "default_model_path",
    "delta_depth_m",
    "evaluate_directory",
    "evaluate_reliability",
    "export_onnx",
    "load_model",
    "local_depth_residual_reliability",
    "local_depth_variance_reliability",
    "onnx_bytes",
    "plot_log",
    "prepare_input",
    "save_model",
    "split_by_scene",
    "to_native",
    "train",
    "train_from_directory",
]
