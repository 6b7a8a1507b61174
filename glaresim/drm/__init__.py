"""DRM-Net: per-pixel depth reliability maps (paper Sec. III, Table I, eqs. 2-4).

- ``DRMNet`` / ``DRMConfig`` / ``prepare_input`` / ``to_native``: the network and its input/output handling;
- ``train`` / ``TrainConfig``: L1 training (eq. 4) on any torch Dataset of ``glaresim.dataset``-style items;
- ``Reliability``: the costmap's reliability source, Frame -> (H, W) R in [0, 1] (onnxruntime or torch);
- ``load_model`` / ``save_model``: safetensors weight files with a checksum; ``export_onnx``;
  ``int8_onnx_bytes``: the graph quantised to int8 by onnxruntime (``Reliability(precision='int8')``);
- ``evaluate_reliability``: AUPRC / F1 at tau per glare level against validity, depth-variance
  and depth-residual baselines, and the expected calibration error of R;
- ``ReliabilityCalibration`` / ``fit_calibration``: the isotonic map from the final R to P(reliable) (eq. 2),
  stored in the weight file and applied by ``Reliability``; ``expected_calibration_error``,
  ``reliability_diagram``, ``plot_reliability_diagram``.
"""

from glaresim.drm.calibrate import (
    ReliabilityCalibration,
    expected_calibration_error,
    fit_calibration,
    plot_reliability_diagram,
    reliability_diagram,
)
from glaresim.drm.evaluate import (
    evaluate_directory,
    evaluate_reliability,
    local_depth_residual_reliability,
    local_depth_variance_reliability,
)
from glaresim.drm.export import export_onnx, int8_onnx_bytes, onnx_bytes
from glaresim.drm.infer import Reliability, delta_depth_m
from glaresim.drm.model import INPUT_HW, DRMConfig, DRMNet, InputNorm, prepare_input, to_native
from glaresim.drm.train import TrainConfig, plot_log, split_by_scene, train, train_from_directory
from glaresim.drm.weights import default_model_path, load_model, save_model, set_calibration

__all__ = [
    "INPUT_HW",
    "DRMConfig",
    "DRMNet",
    "InputNorm",
    "Reliability",
    "ReliabilityCalibration",
    "TrainConfig",
    "default_model_path",
    "delta_depth_m",
    "evaluate_directory",
    "evaluate_reliability",
    "expected_calibration_error",
    "export_onnx",
    "fit_calibration",
    "int8_onnx_bytes",
    "load_model",
    "local_depth_residual_reliability",
    "local_depth_variance_reliability",
    "onnx_bytes",
    "plot_log",
    "plot_reliability_diagram",
    "prepare_input",
    "reliability_diagram",
    "save_model",
    "set_calibration",
    "split_by_scene",
    "to_native",
    "train",
    "train_from_directory",
]
