"""OccupancyGrid translation and map_server YAML + PGM round trips (nav2_map_server map_io rules)."""

from __future__ import annotations

import numpy as np
import pytest

from glaresim.errors import ReaderError
from glaresim.grid import GridSpec
from glaresim.mapio import (
    OccupancyGrid,
    costs_translation_table,
    occupancy_from_costs,
    occupancy_from_state,
    read_map,
    read_pgm,
    write_map,
    write_pgm,
)

SPEC = GridSpec((-1.5, 2.25), (7, 5), 0.05)  # 7 cells along x, 5 along y


def test_translation_table_is_nav2s():
    t = costs_translation_table()
    assert (t[0], t[253], t[254], t[255]) == (0, 99, 100, -1)
    assert t[1] == 1 and t[252] == 1 + (97 * 251) // 251 == 98
    assert t[127] == 1 + (97 * 126) // 251 == 49  # integer division as in costmap_2d_publisher
    assert t.dtype == np.int8


def test_occupancy_grid_is_row_major_with_x_along_columns():
    costs = np.zeros(SPEC.shape, np.uint8)
    costs[6, 0] = 254  # largest x, smallest y
    costs[0, 4] = 253  # smallest x, largest y
    costs[2, 1] = 255
    og = occupancy_from_costs(costs, SPEC)
    assert (og.width, og.height) == (7, 5)
    assert og.data[0, 6] == 100 and og.data[4, 0] == 99 and og.data[1, 2] == -1
    flat = og.flat()
    assert flat[6 + 0 * 7] == 100 and flat[0 + 4 * 7] == 99  # index x + y * width
    assert og.origin == (-1.5, 2.25, 0.0)
    np.testing.assert_array_equal(og.to_grid(), costs_translation_table()[costs])


def _random_trinary(seed: int) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    occ = rng.random(SPEC.shape) < 0.3
    known = occ | (rng.random(SPEC.shape) < 0.6)
    return occupancy_from_state(occ, known, SPEC)


def test_trinary_round_trip_is_exact(tmp_path):
    og = _random_trinary(0)
    assert set(np.unique(og.data).tolist()) == {-1, 0, 100}
    image = write_map(tmp_path / "map.yaml", og)
    back = read_map(tmp_path / "map.yaml")
    np.testing.assert_array_equal(back.data, og.data)
    assert back.resolution_m == og.resolution_m and back.origin == og.origin
    # image row 0 is the top (largest y), column 0 the smallest x
    pixels = read_pgm(image)
    assert pixels.shape == (5, 7)
    expected_top = np.where(og.data[4] == 100, 0, np.where(og.data[4] == 0, 254, 205))
    np.testing.assert_array_equal(pixels[0], expected_top)


def test_raw_round_trip_keeps_every_value(tmp_path):
    costs = np.arange(35, dtype=np.uint8).reshape(SPEC.shape) * 7
    costs[0, 0], costs[1, 1], costs[2, 2] = 253, 254, 255
    og = occupancy_from_costs(costs, SPEC)
    write_map(tmp_path / "raw.yaml", og, mode="raw")
    np.testing.assert_array_equal(read_map(tmp_path / "raw.yaml").data, og.data)


def test_nav2_default_free_thresh_reads_unknown_grey_as_free(tmp_path):
    og = _random_trinary(1)
    write_map(tmp_path / "m.yaml", og, free_thresh=0.25)
    back = read_map(tmp_path / "m.yaml").data
    # 205 -> occ = 50 / 255 = 0.196 < 0.25 -> free: unknown becomes free (map_io's rule)
    np.testing.assert_array_equal(back, np.where(og.data == -1, 0, og.data))


def test_reader_follows_map_io_thresholds_negate_and_scale(tmp_path):
    pixels = np.array([[0, 89, 90, 100, 191, 192, 254, 255]], np.uint8)
    write_pgm(tmp_path / "p.pgm", pixels)
    base = "image: p.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.5]\noccupied_thresh: 0.65\nfree_thresh: 0.25\n"
    (tmp_path / "t.yaml").write_text(base + "mode: trinary\nnegate: 0\n")
    occ = 1 - pixels[0] / 255.0
    want = np.where(occ > 0.65, 100, np.where(occ < 0.25, 0, -1))
    got = read_map(tmp_path / "t.yaml")
    np.testing.assert_array_equal(got.data[0], want)
    assert got.origin == (1.0, 2.0, 0.5)
    (tmp_path / "n.yaml").write_text(base + "mode: trinary\nnegate: 1\n")
    occ_n = pixels[0] / 255.0
    np.testing.assert_array_equal(read_map(tmp_path / "n.yaml").data[0],
                                  np.where(occ_n > 0.65, 100, np.where(occ_n < 0.25, 0, -1)))
    (tmp_path / "s.yaml").write_text(base + "mode: scale\nnegate: 0\n")
    want_s = np.where(occ > 0.65, 100, np.where(occ < 0.25, 0, np.rint((occ - 0.25) / 0.4 * 100)))
    np.testing.assert_array_equal(read_map(tmp_path / "s.yaml").data[0], want_s)


def test_bad_files_raise_reader_errors_naming_the_file(tmp_path):
    og = _random_trinary(2)
    image = write_map(tmp_path / "m.yaml", og)
    raw = bytearray(image.read_bytes())
    raw[1] = ord("2")  # P5 -> P2
    image.write_bytes(bytes(raw))
    with pytest.raises(ReaderError, match=r"m\.pgm: not a binary PGM"):
        read_map(tmp_path / "m.yaml")
    write_map(tmp_path / "m.yaml", og)
    image.write_bytes(image.read_bytes()[:-3])
    with pytest.raises(ReaderError, match=r"m\.pgm: PGM pixel data truncated"):
        read_map(tmp_path / "m.yaml")
    write_map(tmp_path / "m.yaml", og)
    text = (tmp_path / "m.yaml").read_text()
    (tmp_path / "m.yaml").write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("resolution")))
    with pytest.raises(ReaderError, match=r"m\.yaml: key 'resolution': map YAML has no 'resolution'"):
        read_map(tmp_path / "m.yaml")
    (tmp_path / "m.yaml").write_text(text.replace("mode: trinary", "mode: fancy"))
    with pytest.raises(ReaderError, match=r"key 'mode'"):
        read_map(tmp_path / "m.yaml")
    (tmp_path / "m.yaml").write_text(text.replace("origin:", "origin: [1, 2]\nx:"))
    with pytest.raises(ReaderError, match=r"key 'origin'"):
        read_map(tmp_path / "m.yaml")
