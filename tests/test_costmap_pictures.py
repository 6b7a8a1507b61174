"""Costmap pictures explain themselves: the legend's marks are the colours the map uses, the 1 m scale bar is
round(1 / resolution_m * scale) pixels long, the map's own pixels are untouched, and the sizes follow from the
documented layout (glaresim.costmap.output, pipeline.trial_picture, glaresim.sim2real.costmaps)."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # until pyproject's package list includes pipeline*
    sys.path.insert(0, str(REPO))

from glaresim.costmap import fuse_frames, write_fuse_outputs  # noqa: E402
from glaresim.costmap.output import (  # noqa: E402
    COST_COLOURS_BGR,
    COST_LEGEND,
    LEGEND_PAD_PX,
    LEGEND_ROW_PX,
    OVERLAY_COLOURS_BGR,
    RUN_LEGEND,
    SWATCH_H_PX,
    SWATCH_W_PX,
    LegendEntry,
    costs_picture,
    legend_panel,
    map_pixels,
    run_picture,
    scale_bar_px,
    with_legend,
)
from glaresim.errors import ConfigError, GlaresimError  # noqa: E402
from glaresim.frame import Frame, Intrinsics, robot_camera_pose  # noqa: E402
from glaresim.grid import FREE, INSCRIBED, LETHAL, UNKNOWN, GridSpec  # noqa: E402
from pipeline.trial_picture import TRIAL_LEGEND, RunPicture, write_trial_picture  # noqa: E402

PAD, ROW = LEGEND_PAD_PX, LEGEND_ROW_PX


def legend_height(n_entries: int) -> int:
    """The documented layout by hand: pad, the rows, 4 px, the 3 px bar, its 14 px label line, pad."""
    return 6 + 16 * n_entries + 4 + 3 + 14 + 6


def mark_box(panel: np.ndarray, k: int, frame: int = 0) -> np.ndarray:
    """The inside of row k's mark (SWATCH_W x SWATCH_H at x = pad, centred in the row), ``frame`` px wider."""
    y = PAD + k * ROW + (ROW - SWATCH_H_PX) // 2
    return panel[y - frame:y + SWATCH_H_PX + frame, PAD - frame:PAD + SWATCH_W_PX + frame]


def bar_row(panel: np.ndarray, n_entries: int) -> np.ndarray:
    return panel[PAD + n_entries * ROW + 4]


def test_costs_picture_of_a_hand_map():
    costs = np.array([[FREE, 100, INSCRIBED], [LETHAL, UNKNOWN, 1]], np.uint8)  # rows along x, columns along y
    pic = costs_picture(costs, 3)
    assert pic.shape == (6, 9, 3) and pic.dtype == np.uint8
    top = pic[::3, ::3]  # x up the image, y to the left: cell (0, 0) is the bottom right pixel
    shade100 = 255 - 100 * 200 // 252  # 176
    shade1 = 255 - 200 // 252  # 255
    expected = np.array([[(shade1 // 3, shade1 // 2 + 60, 255), COST_COLOURS_BGR[UNKNOWN], COST_COLOURS_BGR[LETHAL]],
                         [COST_COLOURS_BGR[INSCRIBED], (shade100 // 3, shade100 // 2 + 60, 255),
                          COST_COLOURS_BGR[FREE]]], np.uint8)
    np.testing.assert_array_equal(top, expected)
    np.testing.assert_array_equal(pic, np.repeat(np.repeat(expected, 3, 0), 3, 1))


def test_with_legend_keeps_the_map_and_has_the_documented_size():
    rng = np.random.default_rng(4)
    costs = rng.integers(0, 256, (20, 30)).astype(np.uint8)
    pic = costs_picture(costs, 2)
    out = with_legend(pic, 0.05, 2)
    labels = [e.label for e in COST_LEGEND]
    widest = max(cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)[0][0] for t in labels)
    assert out.shape == (max(40, legend_height(5)), 60 + 6 + 20 + 6 + widest + 6, 3)
    np.testing.assert_array_equal(out[:40, :60], pic)  # the map's pixels are those of costs_picture
    assert np.all(out[40:, :60] == 255)  # white below the map where the legend is taller
    tall = with_legend(costs_picture(costs, 8), 0.05, 8)  # a map taller than its legend: the legend at the top
    assert tall.shape[0] == 160
    assert np.all(tall[legend_height(5):, 240:] == 255)


def test_legend_swatches_are_the_colours_the_map_uses():
    panel = legend_panel(COST_LEGEND, 0.05, 2)
    for k, (entry, value) in enumerate(zip(COST_LEGEND, (LETHAL, INSCRIBED, None, FREE, UNKNOWN), strict=True)):
        box = mark_box(panel, k)
        if value is None:  # the ramp: every column one of the inflated costs' colours, 252 on the left
            assert entry.mark == "ramp"
            inflated = costs_picture(np.arange(1, 253, dtype=np.uint8)[None], 1)[0]
            ramp = costs_picture(np.array([[252], [1]], np.uint8), 1)[:, 0]
            for col in box.transpose(1, 0, 2):
                assert np.all(col == col[0]) and np.any(np.all(inflated == col[0], axis=-1))
            np.testing.assert_array_equal(box[0, [0, -1]], ramp[::-1])
        else:
            assert np.all(box == costs_picture(np.array([[value]], np.uint8), 1)[0, 0]), entry.label
    # the swatches' frames keep the white 'free' one visible against the white margin
    y = PAD + 3 * ROW + (ROW - SWATCH_H_PX) // 2
    assert np.all(panel[y - 1, PAD - 1:PAD + SWATCH_W_PX + 1] == (90, 90, 90))


@pytest.mark.parametrize(("resolution_m", "scale", "length"), [(0.05, 2, 40), (0.05, 1, 20), (0.1, 3, 30),
                                                              (0.05, 200 / 130, 31), (0.02, 4, 200)])
def test_scale_bar_is_one_metre_long(resolution_m, scale, length):
    assert scale_bar_px(resolution_m, scale) == length
    panel = legend_panel(COST_LEGEND, resolution_m, scale)
    black = np.all(bar_row(panel, len(COST_LEGEND)) == 0, axis=-1)
    assert black.sum() == length and np.all(black[PAD:PAD + length])
    assert panel.shape[1] >= PAD + length + PAD  # a long bar widens the margin


def test_bad_legend_input_is_a_clear_error():
    with pytest.raises(ConfigError, match="resolution_m > 0"):
        scale_bar_px(0.0, 2)
    with pytest.raises(ConfigError, match=r"scale > 0, got 0.05 and -1"):
        legend_panel(COST_LEGEND, 0.05, -1)
    with pytest.raises(ConfigError, match=r"\(H, W, 3\) uint8 picture, got \(4, 4\) uint8"):
        with_legend(np.zeros((4, 4), np.uint8), 0.05, 1)
    with pytest.raises(ConfigError, match="legend entry 'x' has an unknown mark 'star'"):
        legend_panel([LegendEntry("x", (0, 0, 0), "star")], 0.05, 1)
    with pytest.raises(GlaresimError, match=r"legend entry 'y' \(line\) needs a colour"):
        legend_panel([LegendEntry("y", None, "line")], 0.05, 1)


def _trial_runs():
    grid = GridSpec((0.0, -1.0), (40, 40), 0.05)  # 2 m square
    occupied = np.zeros(grid.shape, bool)
    occupied[20:24, 18:22] = True  # a box 1.0-1.2 m ahead, on the centre line
    occupied[5:7, 2:6] = True  # another ground-truth obstacle the map never marks
    costs = np.zeros((3, *grid.shape), np.uint8)
    costs[0] = UNKNOWN
    costs[1:, 20:24, 18:22] = LETHAL
    xy = np.array([[0.2, 0.0], [0.5, 0.1], [0.8, 0.3]])
    run = RunPicture(grid, costs, xy, xy, occupied, occupied & (np.arange(40)[:, None] >= 20))
    return grid, run, occupied


def test_trial_picture_legend_matches_its_marks(tmp_path):
    _, run, occupied = _trial_runs()
    path = write_trial_picture(tmp_path / "t.png", [("naive", run, run.path_xy_m, "goal"),
                                                    ("gt", run, run.path_xy_m, "goal")],
                               occupied, run.obstacle, (1.5, 0.0), 0.2, 0.22, columns=3, tile_px=80)
    img = cv2.imread(str(path))
    panel_w = legend_panel(TRIAL_LEGEND, 0.05, 2.0).shape[1]
    assert img.shape == (max(2 * 80, legend_height(len(TRIAL_LEGEND))), 3 * 80 + panel_w, 3)
    tiles, panel = img[:160, :240], img[:, 240:]
    for k, entry in enumerate(TRIAL_LEGEND):
        box = mark_box(panel, k, frame=0 if entry.mark == "swatch" else 1)
        if entry.mark == "ramp":
            continue
        colour = np.asarray(entry.colour_bgr, np.uint8)
        in_mark = np.all(box == colour, axis=-1)
        if entry.mark == "swatch":
            assert in_mark.all(), entry.label
        else:  # outline, line, circle, cross: drawn in the colour itself
            assert in_mark.sum() >= 8, entry.label
    # the overlays in the tiles use exactly the legend's colours
    for key in ("missed", "obstacle", "goal"):
        assert np.all(tiles == OVERLAY_COLOURS_BGR[key], axis=-1).sum() > 0, key
    # 2 m window in 80 px: 40 px per metre
    black = np.all(bar_row(panel, len(TRIAL_LEGEND)) == 0, axis=-1)
    assert black.sum() == scale_bar_px(0.05, 80 / 40) == 40
    again = write_trial_picture(tmp_path / "u.png", [("naive", run, run.path_xy_m, "goal"),
                                                     ("gt", run, run.path_xy_m, "goal")],
                                occupied, run.obstacle, (1.5, 0.0), 0.2, 0.22, columns=3, tile_px=80)
    assert again.read_bytes() == path.read_bytes()  # deterministic


def _wall_frames(n: int = 10) -> list[Frame]:
    """A camera 0.3 m up looking along +x at a wall 2 m ahead (z-depth of a ray = 2 m / its forward share)."""
    intr = Intrinsics.from_hfov(64, 48, 87.0)
    T = robot_camera_pose(0.0, 0.0, 0.3, 0.0)
    rays = intr.backproject_image(np.ones((48, 64), np.float32))  # z = 1 along each ray
    R = T[:3, :3]
    x_per_z = (rays.reshape(-1, 3) @ R.T)[:, 0].reshape(48, 64)  # world forward per metre of optical z
    depth = np.where(x_per_z > 1e-6, 2.0 / np.maximum(x_per_z, 1e-6), 0.0).astype(np.float32)
    return [Frame(depth_m=depth, intrinsics=intr, T_world_from_camera=T, timestamp_s=k / 30.0) for k in range(n)]


def test_fuse_outputs_carry_the_legend_and_are_deterministic(tmp_path):
    result = fuse_frames(_wall_frames(), "naive", snapshot_every=5)
    a, b = tmp_path / "a", tmp_path / "b"
    write_fuse_outputs(result, a)
    write_fuse_outputs(result, b)
    for name in ("costmap.png", "timeline.png"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    img = cv2.imread(str(a / "costmap.png"))
    pic = costs_picture(result.costs, 2)
    h, w = pic.shape[:2]
    assert img.shape == (max(h, legend_height(5)), w + legend_panel(COST_LEGEND, result.spec.resolution_m, 2).shape[1],
                         3)
    np.testing.assert_array_equal(img[:h, :w], pic)
    assert (result.costs == LETHAL).sum() > 0  # the wall is in the map the legend explains
    black = np.all(bar_row(img[:, w:], 5) == 0, axis=-1)
    assert black.sum() == round(1.0 / result.spec.resolution_m * 2)
    timeline = cv2.imread(str(a / "timeline.png"))
    n = len(result.snapshots)
    assert timeline.shape[1] == min(4, n) * result.spec.shape[1] + legend_panel(COST_LEGEND, 0.05, 1).shape[1]


def test_validate_tiles_carry_the_legend():
    from glaresim.config import CostmapConfig
    from glaresim.sim2real.costmaps import _tile_pictures

    costs = np.full((100, 100), UNKNOWN, np.uint8)
    costs[40:60, 30:50] = FREE
    costs[50, 30:50] = LETHAL
    spec = GridSpec((0.0, 0.0), (100, 100), 0.05)
    pics = {"reference": costs_picture(costs, 1), "naive": costs_picture(costs, 1)}
    tiled = _tile_pictures(pics, spec, CostmapConfig())
    # the known box is 20 x 20 cells + 10 each side = 40 cells: scale min(4, 240 // 40) = 4 px per cell
    tile_w = 40 * 4 + 4
    assert tiled.shape[1] == 2 * tile_w + legend_panel(COST_LEGEND, 0.05, 4).shape[1]
    panel = tiled[:, 2 * tile_w:]
    black = np.all(bar_row(panel, 5) == 0, axis=-1)
    assert black.sum() == 80 and np.all(black[PAD:PAD + 80])  # 1 m = 20 cells x 4 px


def test_run_picture_draws_ground_truth_path_and_robot_where_they_are():
    spec = GridSpec((1.0, -2.0), (40, 80), 0.05)  # x 1-3 m, y -2..2 m
    costs = np.zeros(spec.shape, np.uint8)
    costs[20:22, 10:30] = LETHAL  # a wall the map found, x 2.0-2.1 m
    occupied = np.zeros(spec.shape, bool)
    occupied[20:22, 10:30] = True
    occupied[30, 50:60] = True  # one it did not: x 2.5 m, y 0.5-1.0 m
    path = np.array([[1.025, 0.025], [1.525, 0.025]])  # cell centres: (0, 40) and (10, 40)
    img = run_picture(costs, spec, 2, occupied=occupied, path_xy_m=path, robot_radius_m=0.2)
    base = costs_picture(costs, 2)
    missed = np.all(img[:80, :160] == OVERLAY_COLOURS_BGR["missed"], axis=-1)
    # cell (30, 50..59) -> image rows (40 - 1 - 30) * 2 = 18, 19; columns (80 - 1 - 59) * 2 = 40 to (80 - 50) * 2 - 1
    expected = np.zeros((80, 160), bool)
    expected[18:20, 40:60] = True
    np.testing.assert_array_equal(missed, expected)
    np.testing.assert_array_equal(map_pixels(spec, 2, path), [[79, 79], [79, 59]])  # (column, row)
    near = img[70, 77:82].astype(int)  # the anti-aliased line between the two points: green at column 79 +- 1
    green = near[:, 1] - near[:, [0, 2]].max(axis=1)
    assert green[1:4].max() >= 60 and green[[0, 4]].max() <= 0
    robot = np.all(img[:80, :160] == OVERLAY_COLOURS_BGR["robot"], axis=-1)
    rows, cols = np.nonzero(robot)  # the footprint: 0.2 m = 8 px around (79, 59)
    assert rows.min() >= 59 - 9 and rows.max() <= 59 + 9 and cols.min() >= 79 - 9 and cols.max() <= 79 + 9
    changed = np.any(img[:80, :160] != base, axis=-1)
    assert not changed[:, :30].any() and not changed[:40, 100:].any()  # far from the overlays, the map as is
    entries = [e.label for e in RUN_LEGEND]
    assert img.shape[1] == 160 + legend_panel(RUN_LEGEND, 0.05, 2).shape[1]
    assert img.shape[0] == max(80, legend_height(len(entries)))
    bare = run_picture(costs, spec, 2)  # nothing drawn over the map: the costs' legend only
    np.testing.assert_array_equal(bare, with_legend(base, 0.05, 2))
    with pytest.raises(ConfigError, match=r"costs must have the grid's shape \(40, 80\), got \(80, 40\)"):
        run_picture(costs.T, spec)
    with pytest.raises(ConfigError, match=r"world points must have shape \(n, 2\), got \(1, 3\)"):
        map_pixels(spec, 2, [1.0, 2.0, 3.0])
