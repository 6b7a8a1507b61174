"""Procedural surface textures (glaresim.scene.texture), their metric UVs and the AE's firefly clamp."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from glaresim.errors import SceneError
from glaresim.render.ir_sensor import despeckle
from glaresim.render.scene_export import planar_texcoords
from glaresim.scene.texture import TextureSpec, albedo_modulation


def test_grain_has_the_requested_contrast_and_is_seeded() -> None:
    spec = TextureSpec(kind="grain", contrast=0.2, seed=3, size=256)
    m = albedo_modulation(spec)
    assert m.shape == (256, 256)
    assert abs(float(m.mean()) - 1.0) < 0.01
    assert abs(float(m.std()) - 0.2) < 0.01  # clipping at 0.05 is 4 sigma away
    assert np.array_equal(m, albedo_modulation(TextureSpec(kind="grain", contrast=0.2, seed=3, size=256)))
    assert not np.array_equal(m, albedo_modulation(TextureSpec(kind="grain", contrast=0.2, seed=4, size=256)))


def test_tiles_put_grout_lines_every_tile() -> None:
    spec = TextureSpec(kind="tiles", contrast=0.0, tile_m=0.5, period_m=2.0, grout_m=0.02, grout_albedo=0.5,
                       tile_contrast=0.0, size=400)
    m = albedo_modulation(spec)  # texel 5 mm: grout covers texels within 10 mm of multiples of 0.5 m
    coord = (np.arange(400) + 0.5) * 0.005
    on_grout = np.abs(coord / 0.5 - np.rint(coord / 0.5)) * 0.5 < 0.01
    assert on_grout.sum() == 4 * 4  # 4 lines in the period, 4 texels each (2 on either side)
    row = m[200]  # texel row 200 lies at v = 1.0025 m, 2.5 mm from the grout line at 1.0 m
    assert np.allclose(m[~on_grout][:, ~on_grout], 1.0)
    assert np.allclose(row, 0.5)


def test_texture_spec_rejects_bad_values() -> None:
    with pytest.raises(SceneError, match="texture kind"):
        TextureSpec(kind="marble")
    with pytest.raises(SceneError, match="contrasts"):
        TextureSpec(kind="grain", contrast=1.5)


def test_planar_texcoords_are_metric_on_each_box_face() -> None:
    box = trimesh.creation.box(extents=(2.0, 1.0, 0.5))
    v, f, uv = planar_texcoords(box.vertices, box.faces, period_m=0.25)
    assert v.shape == (3 * len(box.faces), 3) and f.shape == box.faces.shape and uv.shape == (len(v), 2)
    tri = v[f]  # (F, 3, 3)
    normal = np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    for axis, (a, b) in enumerate(((1, 2), (0, 2), (0, 1))):
        faces = np.argmax(normal, axis=1) == axis
        idx = f[faces].ravel()
        np.testing.assert_allclose(uv[idx], v[idx][:, [a, b]] / 0.25, atol=1e-6)


def test_despeckle_clips_a_single_pixel_firefly_but_keeps_a_dot() -> None:
    img = np.full((20, 20), 1.0, np.float32)
    img[5, 5] = 500.0  # firefly: one pixel
    img[12:14, 12:14] = 50.0  # a dot over 2x2 pixels
    out = despeckle(img)
    assert out[5, 5] == pytest.approx(1.0)
    assert np.all(out[12:14, 12:14] == 50.0)
    assert np.percentile(out, 99.5) < 60.0 < np.max(img)
