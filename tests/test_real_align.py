"""Depth-to-colour alignment on a plane with a known extrinsic, stream pairing, message decoding."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from real_helpers import COLOR_INTR, DEPTH_INTR, T_COLOR_FROM_DEPTH, WALL_M, color_rgb, expected_color_uv

from glaresim.errors import ReaderError
from glaresim.real import align_color_to_depth, color_coordinates
from glaresim.real.messages import decode_depth, decode_image, matrix_from_transform
from glaresim.real.sync import Stamped, pair_nearest


def wall() -> np.ndarray:
    depth = np.full(DEPTH_INTR.shape, WALL_M, np.float32)
    depth[0, :5] = 0.0  # holes
    return depth


def test_color_coordinates_match_hand_projection() -> None:
    uv, valid = color_coordinates(wall(), DEPTH_INTR, COLOR_INTR, T_COLOR_FROM_DEPTH)
    u, v = expected_color_uv(T_COLOR_FROM_DEPTH)
    assert not valid[0, :5].any() and valid[1:].all()
    np.testing.assert_allclose(uv[..., 0][valid], u[valid], atol=1e-9)
    np.testing.assert_allclose(uv[..., 1][valid], v[valid], atol=1e-9)


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
def test_align_plane_known_extrinsic(interpolation: str) -> None:
    out = align_color_to_depth(color_rgb(), COLOR_INTR, wall(), DEPTH_INTR, T_COLOR_FROM_DEPTH, interpolation)
    u, v = expected_color_uv(T_COLOR_FROM_DEPTH)
    inside = (u >= -0.5) & (u < COLOR_INTR.width - 0.5) & (v >= -0.5) & (v < COLOR_INTR.height - 0.5)
    inside[0, :5] = False
    assert out.shape == (*DEPTH_INTR.shape, 3) and out.dtype == np.uint8
    np.testing.assert_array_equal(out[..., 2], np.where(inside, 200, 0))  # zero outside and in holes
    if interpolation == "nearest":
        np.testing.assert_array_equal(out[..., 0][inside], np.floor(u[inside] + 0.5) + 50)
    else:  # bilinear on R = u + 50 is exact up to the uint8 rounding
        assert np.max(np.abs(out[..., 0][inside] - (np.clip(u, 0, 79)[inside] + 50))) <= 0.5 + 1e-9


def test_align_identity_is_a_copy_and_shift_moves_columns() -> None:
    same = align_color_to_depth(color_rgb(), DEPTH_INTR, wall(), DEPTH_INTR, np.eye(4))
    expected = color_rgb().copy()
    expected[0, :5] = 0
    np.testing.assert_array_equal(same, expected)
    # colour camera 0.25 m to the left of the depth camera (p_c = p_d + (0.25, 0, 0)) at 2 m, fx 80:
    # every depth pixel maps 80 * 0.25 / 2 = 10 columns to the right
    T = np.eye(4)
    T[0, 3] = 0.25
    shifted = align_color_to_depth(color_rgb(), DEPTH_INTR, wall(), DEPTH_INTR, T)
    np.testing.assert_array_equal(shifted[1:, :70], color_rgb()[1:, 10:])
    assert not shifted[:, 70:].any()


def test_align_input_checks() -> None:
    with pytest.raises(ValueError, match=r"rgb must be uint8 of shape \(60, 80, 3\)"):
        align_color_to_depth(np.zeros((60, 80, 3), np.float32), COLOR_INTR, wall(), DEPTH_INTR, np.eye(4))
    with pytest.raises(ValueError, match=r"interpolation must be one of"):
        align_color_to_depth(color_rgb(), COLOR_INTR, wall(), DEPTH_INTR, np.eye(4), "cubic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"T_color_from_depth is not rigid"):
        align_color_to_depth(color_rgb(), COLOR_INTR, wall(), DEPTH_INTR, np.diag([2.0, 1, 1, 1]))


def test_pair_nearest_tolerance_and_reuse() -> None:
    ms = 1_000_000
    items = [
        Stamped("rgb", 0 * ms, "c0"),
        Stamped("depth", 10 * ms, "d0"),
        Stamped("depth", 40 * ms, "d1"),
        Stamped("rgb", 45 * ms, "c1"),
        Stamped("depth", 70 * ms, "d2"),
        Stamped("depth", 200 * ms, "d3"),
        Stamped("other", 201 * ms, "x"),
    ]
    paired = pair_nearest(items, "depth", ["rgb"], 30 * ms)
    pairs = [(d.payload, m["rgb"].payload if m["rgb"] else None) for d, m in paired]
    assert pairs == [("d0", "c0"), ("d1", "c1"), ("d2", "c1"), ("d3", None)]  # c1 serves two depth frames


def test_pair_nearest_keeps_memory_bounded() -> None:
    def stream():  # 10000 depth frames, colour only at the start: pending depth must not pile up
        yield Stamped("rgb", 0, 0)
        for k in range(10_000):
            yield Stamped("depth", k * 33_000_000, k)

    gen = pair_nearest(stream(), "depth", ["rgb"], 50_000_000)
    first = [next(gen) for _ in range(3)]
    assert [m["rgb"] is not None for _, m in first] == [True, True, False]
    assert sum(1 for _ in gen) == 9_997


def test_decode_image_byte_order_and_errors() -> None:
    big = np.array([[1, 2, 513]], ">u2")
    msg = SimpleNamespace(encoding="16UC1", height=1, width=3, step=6, is_bigendian=1, data=big.view(np.uint8).ravel())
    np.testing.assert_array_equal(decode_image(msg, path="f.bag", topic="/d"), [[1, 2, 513]])
    np.testing.assert_allclose(decode_depth(msg, units_m=0.001, path="f.bag", topic="/d"), [[0.001, 0.002, 0.513]])
    msg.encoding = "yuv422"
    with pytest.raises(ReaderError, match=r"f\.bag: key '/d': frame 3: Unsupported image encoding 'yuv422'"):
        decode_image(msg, path="f.bag", topic="/d", frame=3)


def test_matrix_from_transform() -> None:
    T = matrix_from_transform((1.0, 2.0, 3.0), (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)))
    np.testing.assert_allclose(T[:3, :3] @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)  # 90 deg about z
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    with pytest.raises(ValueError, match="cannot be normalised"):
        matrix_from_transform((0, 0, 0), (0, 0, 0, 0))
