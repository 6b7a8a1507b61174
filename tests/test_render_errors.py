"""Bad arguments to glaresim.render's functions raise glaresim.errors.ConfigError (still a ValueError, which
callers catch), naming the argument and what was wrong."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.errors import ConfigError


def _is_config_error_on(info: pytest.ExceptionInfo, key: str) -> bool:
    return isinstance(info.value, ValueError) and info.value.key == key


def test_setup_mitsuba_rejects_an_unknown_mode():
    from glaresim.render.backend import setup_mitsuba

    with pytest.raises(ConfigError, match=r"key 'mode': mode must be 'mono' or 'rgb', got 'ir'") as info:
        setup_mitsuba("ir")
    assert _is_config_error_on(info, "mode")


def test_builtin_scenes_reject_an_unknown_mode_and_normal():
    from glaresim.render.builtin_scenes import builtin_scene, rectangle_to_world

    with pytest.raises(ConfigError, match=r"mode must be 'mono' or 'rgb', got 'visible'") as info:
        builtin_scene("wall").mitsuba_dict("visible")
    assert _is_config_error_on(info, "mode")
    with pytest.raises(ConfigError, match=r"normal must be '-x' or '\+z', got '\+y'") as info:
        rectangle_to_world((0.0, 0.0, 0.0), "+y", 1.0, 1.0)
    assert _is_config_error_on(info, "normal")


def test_digitize_and_pattern_statistics_name_the_shape_they_got():
    from glaresim.render.ir_sensor import IRSensorConfig, digitize
    from glaresim.render.pattern import pattern_statistics

    with pytest.raises(ConfigError, match=r"radiance must have shape \(H, W\), got \(4, 6, 3\)") as info:
        digitize(np.zeros((4, 6, 3)), 1.0, np.random.default_rng(0), IRSensorConfig())
    assert _is_config_error_on(info, "radiance")
    with pytest.raises(ConfigError, match=r"image must have shape \(H, W\), got \(5,\)") as info:
        pattern_statistics(np.zeros(5, np.uint8), 80.0)
    assert _is_config_error_on(info, "image")


def test_scene_export_rejects_an_unknown_mode_and_glass():
    from glaresim.render.scene_export import scene_to_mitsuba
    from glaresim.scene import build, load_spec

    scene = build(load_spec("plane"), 0)
    with pytest.raises(ConfigError, match=r"mode must be 'mono' or 'rgb', got 'nir'") as info:
        scene_to_mitsuba(scene, "nir")
    assert _is_config_error_on(info, "mode")
    with pytest.raises(ConfigError, match=r"glass must be one of \('thin', 'solid'\), got 'thick'") as info:
        scene_to_mitsuba(scene, "mono", glass="thick")
    assert _is_config_error_on(info, "glass")
