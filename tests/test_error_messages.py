"""Every error message of scene/generator (and its modules), mapio, config and cli, triggered and matched.

As rosbags does it: each message has a test that makes the one thing wrong (a spec value, a byte of a
small file in ``tmp_path``, a command-line flag) and matches the message, including where it is (file,
key) when the error says so.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from glaresim.cli import main
from glaresim.config import CostmapConfig, SensorConfig
from glaresim.errors import ConfigError, ReaderError, SceneError
from glaresim.grid import GridSpec
from glaresim.mapio import (
    OccupancyGrid,
    occupancy_from_costs,
    occupancy_from_state,
    read_map,
    read_pgm,
    write_map,
    write_pgm,
)
from glaresim.scene import build
from glaresim.scene.geometry import box_mesh, wall_with_holes
from glaresim.scene.spec import SCENES_DIR

TESTS_DIR = Path(__file__).resolve().parent


# -- scene generator -----------------------------------------------------------------------------------------
def test_scene_mesh_unknown_name() -> None:
    with pytest.raises(SceneError, match=r"key 'nope': no mesh named 'nope' \(meshes: wall\)"):
        build("plane", 0).mesh("nope")


def test_box_with_a_non_positive_extent() -> None:
    with pytest.raises(SceneError, match=re.escape("key 'lid': box has a non-positive extent [1.0, 0.0, 1.0]")):
        box_mesh("lid", (0.0, 0.0, 0.0), (1.0, 0.0, 1.0))


def test_opening_off_its_wall() -> None:
    msg = r"key 'side': opening at 9.5 m \(width 2 m\) overlaps another opening or leaves the wall \[0, 10\] m"
    with pytest.raises(SceneError, match=msg):
        wall_with_holes("side", "x", 1.0, 1.1, 0.0, 10.0, 3.0, [(9.5, 2.0, 0.0, 2.0)])


def test_negative_seed_names_the_spec_file() -> None:
    with pytest.raises(SceneError, match=rf"{re.escape(str(SCENES_DIR / 'plane.yaml'))}: seed must be a "
                                         r"non-negative integer, got -1"):
        build("plane", -1)


def test_build_errors_name_the_spec_file_they_came_from(tmp_path: Path) -> None:
    spec = tmp_path / "my_mirror.yaml"
    spec.write_text((SCENES_DIR / "mirror_floor.yaml").read_text())
    with pytest.raises(SceneError, match="'mirror_floor' needs a near-mirror floor") as info:
        build(str(spec), 0, {"floor.roughness": 0.5})
    assert info.value.path == spec and info.value.key == "floor.roughness"


def test_mirror_floor_needs_a_near_mirror() -> None:
    with pytest.raises(SceneError, match=r"key 'floor.roughness': 'mirror_floor' needs a near-mirror floor "
                                         r"\(specular > 0, roughness <= 0.05\), got specular 1, roughness 0.5"):
        build("mirror_floor", 0, {"floor.roughness": 0.5})


def test_sun_direction_zero() -> None:
    with pytest.raises(SceneError, match=r"key 'sun.direction': sun direction must not be zero"):
        build("sunlit_atrium", 0, {"sun.direction": [0, 0, 0]})


def test_corridor_too_short_for_the_camera() -> None:
    with pytest.raises(SceneError, match=r"key 'camera.start_x_m': the corridor \(\d+\.\d\d m\) is too short for "
                                         r"start_x_m \+ stop_margin_m"):
        build("corridor_L0", 0, {"camera.start_x_m": 100})


def test_trajectory_past_the_end_wall() -> None:
    with pytest.raises(SceneError, match=r"key 'camera.frames': 100000 frames at 0.5 m/s drive past the end wall"):
        build("corridor_L0", 0, {"camera.frames": 100000})


def test_pane_behind_the_camera() -> None:
    with pytest.raises(SceneError, match=r"key 'target.pane_gap_m': the pane \(-\d+\.\d{3} m\) would be behind or "
                                         r"at the camera \(0.000 m\)"):
        build("glass_pane", 0, {"target.pane_gap_m": 50})


# -- mapio ---------------------------------------------------------------------------------------------------
SPEC = GridSpec((0.0, 0.0), (4, 3), 0.05)


def _map(tmp_path: Path) -> tuple[Path, Path]:
    """A valid 3 x 4 trinary map pair (YAML, PGM)."""
    data = np.array([[0, 100, -1], [0, 0, 100], [-1, -1, 0], [100, 0, 0]], dtype=np.int8).T
    yaml_path = tmp_path / "m.yaml"
    image = write_map(yaml_path, OccupancyGrid(np.ascontiguousarray(data), 0.05, (0.0, 0.0, 0.0)))
    return yaml_path, image


def test_costs_of_the_wrong_dtype_or_shape() -> None:
    with pytest.raises(ValueError, match=re.escape("costs must be uint8 of shape (4, 3), got int64 (4, 3)")):
        occupancy_from_costs(np.zeros((4, 3), np.int64), SPEC)


def test_state_of_the_wrong_shape() -> None:
    with pytest.raises(ValueError, match=re.escape("occupied and known must have shape (4, 3), got (3, 4), (4, 3)")):
        occupancy_from_state(np.zeros((3, 4)), np.zeros((4, 3)), SPEC)


def test_pgm_image_must_be_2d_uint8(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=re.escape("image must be (rows, cols) uint8, got float64 (2, 2)")):
        write_pgm(tmp_path / "x.pgm", np.zeros((2, 2)))


def test_pgm_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ReaderError, match=r"nope\.pgm: cannot read the map image \(No such file or directory\)"):
        read_pgm(tmp_path / "nope.pgm")


def test_pgm_truncated_header(tmp_path: Path) -> None:
    (tmp_path / "x.pgm").write_bytes(b"P5\n4 ")
    with pytest.raises(ReaderError, match=r"x\.pgm: truncated PGM header"):
        read_pgm(tmp_path / "x.pgm")


def test_pgm_wrong_magic(tmp_path: Path) -> None:
    _, image = _map(tmp_path)
    raw = bytearray(image.read_bytes())
    raw[1] = ord("2")
    image.write_bytes(bytes(raw))
    with pytest.raises(ReaderError, match=r"m\.pgm: not a binary PGM: magic b'P2', expected b'P5'"):
        read_pgm(image)


def test_pgm_header_values_not_numbers(tmp_path: Path) -> None:
    _, image = _map(tmp_path)
    image.write_bytes(image.read_bytes().replace(b"\n4 3\n", b"\nx 3\n", 1))
    with pytest.raises(ReaderError, match=re.escape("m.pgm: bad PGM header values [b'x', b'3', b'255']")):
        read_pgm(image)


def test_pgm_bad_size_or_maxval(tmp_path: Path) -> None:
    _, image = _map(tmp_path)
    image.write_bytes(image.read_bytes().replace(b"\n4 3\n", b"\n0 3\n", 1))
    with pytest.raises(ReaderError, match=r"m\.pgm: bad PGM size 0x3 or maxval 255"):
        read_pgm(image)


def test_pgm_pixels_truncated(tmp_path: Path) -> None:
    _, image = _map(tmp_path)
    image.write_bytes(image.read_bytes()[:-1])
    with pytest.raises(ReaderError, match=r"m\.pgm: PGM pixel data truncated: 11 bytes, need 12 for 4x3"):
        read_pgm(image)


def test_write_map_mode(tmp_path: Path) -> None:
    grid = occupancy_from_state(np.zeros((4, 3)), np.ones((4, 3)), SPEC)
    with pytest.raises(ConfigError, match=r"m\.yaml: key 'mode': write_map mode must be 'trinary' or 'raw' "
                                          r"\(scale needs an alpha channel\), got 'scale'"):
        write_map(tmp_path / "m.yaml", grid, mode="scale")


def test_write_map_thresholds(tmp_path: Path) -> None:
    grid = occupancy_from_state(np.zeros((4, 3)), np.ones((4, 3)), SPEC)
    with pytest.raises(ConfigError, match=r"m\.yaml: key 'free_thresh': need 0 <= free_thresh < occupied_thresh "
                                          r"<= 1, got 0\.7, 0\.65"):
        write_map(tmp_path / "m.yaml", grid, free_thresh=0.7)


def _edit_yaml(yaml_path: Path, old: str, new: str) -> None:
    text = yaml_path.read_text()
    assert old in text
    yaml_path.write_text(text.replace(old, new, 1))


def test_map_yaml_missing_key(tmp_path: Path) -> None:
    yaml_path, _ = _map(tmp_path)
    _edit_yaml(yaml_path, "image: m.pgm\n", "")
    with pytest.raises(ReaderError, match=r"m\.yaml: key 'image': map YAML has no 'image'"):
        read_map(yaml_path)


def test_map_yaml_bad_value(tmp_path: Path) -> None:
    yaml_path, _ = _map(tmp_path)
    _edit_yaml(yaml_path, "resolution: 0.05", "resolution: fine")
    with pytest.raises(ReaderError, match=r"m\.yaml: key 'resolution': map YAML 'resolution' has a bad value 'fine'"):
        read_map(yaml_path)


def test_map_yaml_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ReaderError, match=r"nope\.yaml: cannot read the map YAML \(No such file or directory\)"):
        read_map(tmp_path / "nope.yaml")


def test_map_yaml_does_not_parse(tmp_path: Path) -> None:
    yaml_path, _ = _map(tmp_path)
    _edit_yaml(yaml_path, "mode: trinary", "mode: [trinary")
    with pytest.raises(ReaderError, match=r"m\.yaml: map YAML does not parse: "):
        read_map(yaml_path)


def test_map_yaml_not_a_mapping(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text("- image\n- m.pgm\n")
    with pytest.raises(ReaderError, match=r"m\.yaml: map YAML is not a mapping"):
        read_map(tmp_path / "m.yaml")


def test_map_yaml_unknown_mode(tmp_path: Path) -> None:
    yaml_path, _ = _map(tmp_path)
    _edit_yaml(yaml_path, "mode: trinary", "mode: fancy")
    with pytest.raises(ReaderError, match=r"m\.yaml: key 'mode': map YAML mode 'fancy' is not one of trinary, "
                                          r"scale, raw"):
        read_map(yaml_path)


def test_map_yaml_bad_negate(tmp_path: Path) -> None:
    yaml_path, _ = _map(tmp_path)
    _edit_yaml(yaml_path, "negate: 0", "negate: 2")
    with pytest.raises(ReaderError, match=r"m\.yaml: key 'negate': map YAML 'negate' must be 0/1 or a bool, got 2"):
        read_map(yaml_path)


def test_map_yaml_resolution_not_positive(tmp_path: Path) -> None:
    yaml_path, _ = _map(tmp_path)
    _edit_yaml(yaml_path, "resolution: 0.05", "resolution: -0.05")
    with pytest.raises(ReaderError, match=r"m\.yaml: key 'resolution': map YAML resolution must be positive, "
                                          r"got -0.05"):
        read_map(yaml_path)


# -- config --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("make", "match"), [
    (lambda: SensorConfig(width=0), r"key 'width': SensorConfig width/height must be positive, got 0x480"),
    (lambda: SensorConfig(depth_min_m=11.0),
     r"key 'depth_min_m': SensorConfig needs 0 < depth_min_m < depth_max_m, got 11.0, 10.0"),
    (lambda: SensorConfig(hfov_deg=180.0), r"key 'hfov_deg': SensorConfig hfov_deg must be in \(0, 180\), got 180.0"),
    (lambda: CostmapConfig(resolution_m=0.0),
     r"key 'resolution_m': CostmapConfig resolution_m and size_m must be positive, got 0.0, 12.0"),
    (lambda: CostmapConfig(z_min_m=2.0), r"key 'z_min_m': CostmapConfig needs z_min_m < z_max_m, got 2.0, 2.0"),
    (lambda: CostmapConfig(t_off=0.8), r"key 't_on': CostmapConfig needs 0 <= t_off <= t_on <= 1, got 0.8, 0.7"),
    (lambda: CostmapConfig(forgetting=1.0),
     r"key 'forgetting': CostmapConfig forgetting \(lambda\) must be in \[0, 1\), got 1.0"),
    (lambda: CostmapConfig(inscribed_radius_m=1.0),
     r"key 'inscribed_radius_m': CostmapConfig inscribed_radius_m must not exceed inflation_radius_m"),
    (lambda: CostmapConfig(confirm_frames=0),
     r"key 'confirm_frames': CostmapConfig confirm_frames must be >= 1, got 0"),
    (lambda: CostmapConfig(update_rule="bayes"),
     r"key 'update_rule': CostmapConfig update_rule must be 'rate', 'eq1' or 'gate', got 'bayes'"),
    (lambda: CostmapConfig(forgetting_period_s=0.0),
     r"key 'forgetting_period_s': CostmapConfig forgetting_period_s must be positive or None, got 0.0"),
    (lambda: CostmapConfig(max_gap_s=-1.0), r"key 'max_gap_s': CostmapConfig max_gap_s must be positive, got -1.0"),
])
def test_config_errors(make, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        make()
    assert isinstance(info.value, ValueError)  # callers that caught the old ValueError still do


def test_sensor_config_depth_max_inside_the_check() -> None:
    with pytest.raises(ConfigError, match=r"got 0.17, 0.1"):
        SensorConfig(depth_max_m=0.1)


# -- cli -----------------------------------------------------------------------------------------------------
def _fails(argv: list[str], capsys: pytest.CaptureFixture[str], match: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err


def _usage_fails(argv: list[str], capsys: pytest.CaptureFixture[str], match: str) -> None:
    """A value the argument's parser (glaresim.cliargs) refuses: argparse's usage error, exit status 2."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err


def test_cli_seed_list(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as info:
        main(["render", "plane", "--frames", "1", "--out", str(tmp_path), "--seed", "a-b"])
    assert info.value.code == 2
    assert "argument --seed: expected seeds like 3, 0-9 or 0,4,7, got 'a-b'" in capsys.readouterr().err


def test_cli_reproduce_without_the_pipeline_package(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pipeline", None)  # import pipeline -> ImportError
    _fails(["reproduce", "--tiny", "--out", str(tmp_path)], capsys,
           r"glaresim: error: key 'pipeline': the 'pipeline' package \(repository top level\) cannot be imported "
           r"\(.*\); run from the repository root")


def test_cli_reproduce_resolution(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["reproduce", "--tiny", "--resolution", "212by120", "--out", str(tmp_path)], capsys,
                 r"argument --resolution: expected a size WxH like 424x240, got '212by120'")


def test_cli_drm_refine_windows(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["drm", "refine", str(tmp_path), "--windows", "5,x", "--out", str(tmp_path / "w.safetensors")],
                 capsys, r"argument --windows: expected comma-separated integers, got '5,x'")


def test_cli_drm_refine_table_features(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["drm", "refine", str(tmp_path), "--tables", "8", "--table-features", "1,d", "--out",
                  str(tmp_path / "w.safetensors")], capsys,
                 r"argument --table-features: expected comma-separated integers, got '1,d'")


def test_cli_drm_refine_every(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["drm", "refine", str(tmp_path), "--every", "0", "--out", str(tmp_path / "w.safetensors")], capsys,
                 r"argument --every: expected an integer >= 1, got '0'")


def test_cli_drm_refine_fit_error_names_the_windows(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(TESTS_DIR))
    from jobs_helpers import PlaneConfig

    from glaresim.jobs import render_dataset

    render_dataset(["plane"], tmp_path / "ds", 2, PlaneConfig(), workers=0, producer="jobs_helpers:plane_frame",
                   progress="off")
    out = tmp_path / "w.safetensors"
    _fails(["drm", "refine", str(tmp_path / "ds"), "--windows", "4", "--out", str(out)], capsys,
           r"glaresim: error: key 'windows': .*odd")
    assert not out.exists()


def test_cli_drm_card_unreadable_report(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    report = tmp_path / "eval.json"
    report.write_text("{not json")
    _fails(["drm", "card", "--eval", str(report), "--out", str(tmp_path / "card.md")], capsys,
           r"eval\.json: cannot read eval\.json \(Expecting property name")


def test_cli_validate_size(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["validate", str(tmp_path), "--synthetic-size", "64", "--out", str(tmp_path / "r")], capsys,
                 r"argument --synthetic-size: expected a size WxH like 424x240, got '64'")


def test_cli_calibrate_knob(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["calibrate", str(tmp_path), "--scene", "builtin:wall_1m", "--out", str(tmp_path / "c"),
                  "--knob", "projector.power=a,b"], capsys,
                 r"argument --knob: expected NAME=V1,V2,\.\.\. like projector.power=0.5,1,2, got 'projector.power=a,b'")


def test_cli_calibrate_knob_without_values_names_the_knob(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _fails(["calibrate", str(tmp_path), "--scene", "builtin:wall_1m", "--out", str(tmp_path / "c"),
            "--knob", "projector.power="], capsys,
           r"key 'projector.power': Knob 'projector.power' needs finite candidate values, got \(\)")


def test_cli_calibrate_weights(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _usage_fails(["calibrate", str(tmp_path), "--scene", "builtin:wall_1m", "--out", str(tmp_path / "c"),
                  "--weights", "1,x,1"], capsys,
                 r"argument --weights: expected comma-separated numbers, got '1,x,1'")
