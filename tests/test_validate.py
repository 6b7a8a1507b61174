"""The sim-to-real report (glaresim.sim2real): figures with known answers, a synthetic TUM recording,
and the shared real recordings (ClearGrasp, librealsense bag) when ../shared is there."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from real_helpers import write_exr

from glaresim.cli import main
from glaresim.errors import ConfigError, ModelError
from glaresim.frame import Frame, Intrinsics, robot_camera_pose
from glaresim.labels import compute_labels
from glaresim.sim2real import (
    PoseConvention,
    SyntheticConfig,
    ValidateConfig,
    drm_source,
    floor_pose,
    validate_recordings,
)
from glaresim.sim2real.reliability import ReliabilityAccumulator
from glaresim.sim2real.sensor import SensorAccumulator, surface_masks
from glaresim.sim2real.validate import emulated_colour_valid

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"

# -- the analytic scene of the synthetic recording: floor + wall seen by a pitched camera -------------------
INTR = Intrinsics(40.0, 40.0, 31.5, 23.5, 64, 48)
HEIGHT_M, PITCH_DEG, WALL_X_M = 0.5, 30.0, 3.0
HOLES = (slice(40, 44), slice(10, 30))  # 80 pixels that read 0 in every frame
SPIKE_SCALE = 0.7  # spiked pixels read 30 % short: on the floor that is a point 0.15 m up, a false obstacle
N_FRAMES = 5


def scene_depth() -> np.ndarray:
    """(48, 64) z-depth of the floor (z = 0) and a wall at x = WALL_X_M, from geometry."""
    T = robot_camera_pose(0.0, 0.0, HEIGHT_M, PITCH_DEG)
    rays_w = INTR.ray_directions().astype(np.float64) @ T[:3, :3].T  # z-depth 1 along each ray
    t_floor = np.where(rays_w[..., 2] < 0, -HEIGHT_M / np.minimum(rays_w[..., 2], -1e-12), np.inf)
    t_wall = np.where(rays_w[..., 0] > 0, WALL_X_M / np.maximum(rays_w[..., 0], 1e-12), np.inf)
    return np.minimum(t_floor, t_wall).astype(np.float32)


def spike_block(k: int) -> tuple[slice, slice]:
    """Frame k's 30 spiked pixels (a different block each frame: the temporal median removes them)."""
    return slice(4 + 6 * k, 7 + 6 * k), slice(40, 50)


def frame_depth(k: int) -> np.ndarray:
    """Frame k as written (metres, quantised like the TUM PNG: 1/5000 m)."""
    d = scene_depth().copy()
    d[spike_block(k)] *= SPIKE_SCALE
    d[HOLES] = 0.0
    return np.round(d * 5000.0) / 5000.0


def write_tum(root: Path) -> Path:
    (root / "depth").mkdir(parents=True)
    lines = ["# depth maps"]
    for k in range(N_FRAMES):
        t = 10.0 + k / 30.0
        cv2.imwrite(str(root / "depth" / f"{t:.6f}.png"), np.round(frame_depth(k) * 5000.0).astype(np.uint16))
        lines.append(f"{t:.6f} depth/{t:.6f}.png")
    (root / "depth.txt").write_text("\n".join(lines) + "\n")
    i = INTR
    (root / "camera_intrinsics.yaml").write_text(
        f"fx: {i.fx_px}\nfy: {i.fy_px}\ncx: {i.cx_px}\ncy: {i.cy_px}\nwidth: {i.width}\nheight: {i.height}\n")
    return root


SPIKE_ROWS = (slice(30, 36), slice(20, 44))  # 144 floor pixels of the ClearGrasp-layout view that read short


def write_grasp(root: Path) -> Path:
    """One ClearGrasp-layout view of the scene: the spike block (its 'object_mask') reads 30 % short in the
    'transparent' depth; the 'opaque' depth is the exact scene (the reference)."""
    root.mkdir(parents=True)
    true = scene_depth()
    depth = true.copy()
    depth[SPIKE_ROWS] *= SPIKE_SCALE
    depth[HOLES] = 0.0
    write_exr(root / "000000001-transparent-depth-img.exr", depth)
    write_exr(root / "000000001-opaque-depth-img.exr", true)
    cv2.imwrite(str(root / "000000001-transparent-rgb-img.jpg"), np.full((*INTR.shape, 3), 128, np.uint8))
    mask = np.zeros(INTR.shape, np.uint8)
    mask[SPIKE_ROWS] = 255
    cv2.imwrite(str(root / "000000001-mask.png"), mask)
    i = INTR
    (root / "camera_intrinsics.yaml").write_text(
        f"fx: {i.fx_px}\nfy: {i.fy_px}\ncx: {i.cx_px}\ncy: {i.cy_px}\nxres: {i.width}\nyres: {i.height}\n")
    return root


def oracle(frame: Frame, previous: Frame | None = None) -> np.ndarray:
    """A perfect reliability: 1 exactly where the depth is within eq. 2's tolerance of the true depth (the
    written depths differ from it by their file quantisation only, << 2 %, or by the 30 % spikes)."""
    true = scene_depth()
    d = frame.depth_m
    return ((d > 0) & (np.abs(d - true) < 0.02 * true)).astype(np.float32)


TINY_SYNTHETIC = SyntheticConfig(scenes=("builtin:wall_1m",), frames=1, width=106, height=60, spp=1)


# -- known answers --------------------------------------------------------------------------------------------
def _labelled(depth: np.ndarray, ref: np.ndarray, **extras: np.ndarray) -> Frame:
    h, w = depth.shape
    return Frame(depth.astype(np.float32), Intrinsics(50.0, 50.0, (w - 1) / 2, (h - 1) / 2, w, h),
                 depth_gt_m=ref.astype(np.float32), labels=compute_labels(depth, ref), extras=extras)


def test_reliability_known_answer_perfect_one_validity_base_rate() -> None:
    ref = np.full((10, 20), 2.0, np.float32)
    depth = ref.copy()
    depth[0:2, :] = 0.0  # 40 holes: unreliable, but only among "all" pixels
    depth[5:8, 0:10] = 3.0  # 30 spikes: unreliable pixels that have depth
    frame = _labelled(depth, ref)
    perfect = frame.labels.reliability_binary.copy()
    acc = ReliabilityAccumulator(("perfect", "validity"), tau=0.3)
    acc.add(frame, {"perfect": perfect, "validity": (depth > 0).astype(np.float32)})
    r = acc.result()
    assert r["positive_class"] == "unreliable"
    assert r["auprc"]["perfect"] == 1.0
    assert r["auprc_all"]["perfect"] == 1.0
    assert r["f1"]["perfect"] == 1.0
    # validity scores every valid pixel alike: its AP among pixels with depth is the base rate 30 / 160
    assert r["unreliable_rate"] == pytest.approx(30 / 160)
    assert r["auprc"]["validity"] == pytest.approx(30 / 160)
    # over all pixels: the 40 holes come first (precision 1, recall 40/70), then everything (70/200)
    assert r["auprc_all"]["validity"] == pytest.approx(40 / 70 * 1.0 + 30 / 70 * 70 / 200)
    assert r["f1"]["validity"] == 0.0  # R = 1 > tau on every valid pixel: no spike is flagged
    assert r["f1_all"]["validity"] == pytest.approx(2 * 40 / (2 * 40 + 0 + 30))


def test_reliability_ignores_pixels_without_reference() -> None:
    ref = np.full((4, 5), 1.0, np.float32)
    ref[0, :] = 0.0  # no reference: no target
    depth = np.full((4, 5), 1.0, np.float32)
    frame = _labelled(depth, ref)
    acc = ReliabilityAccumulator(("validity",))
    acc.add(frame, {"validity": np.ones((4, 5), np.float32)})
    r = acc.result()
    assert r["pixels_all"] == 15 and r["pixels_valid"] == 15
    assert math.isnan(r["auprc"]["validity"])  # no unreliable pixel among the ones with a reference


def test_surface_masks_material_ids_and_object_mask() -> None:
    material = np.array([[0, 1, 2], [3, 4, 5]], np.int32)
    f = Frame(np.ones((2, 3), np.float32), Intrinsics(1, 1, 1, 0.5, 3, 2), extras={"material_id": material})
    m = surface_masks(f)
    assert m["transparent"].tolist() == [[False, False, False], [False, True, False]]
    assert m["mirror"].tolist() == [[False, False, False], [True, False, False]]
    assert m["other"].tolist() == [[False, True, True], [False, False, True]]
    obj = np.array([[True, False, False], [False, False, False]])
    g = Frame(np.ones((2, 3), np.float32), Intrinsics(1, 1, 1, 0.5, 3, 2), extras={"object_mask": obj})
    mg = surface_masks(g)
    assert sorted(mg) == ["all", "other", "transparent"]
    assert (mg["transparent"] == obj).all() and (mg["other"] == ~obj).all()


def test_sensor_accumulator_by_surface_and_range() -> None:
    ref = np.concatenate([np.full((10, 10), 0.8, np.float32), np.full((10, 10), 3.0, np.float32)], axis=1)
    depth = ref.copy()
    depth[0:5, 0:10] = 0.0  # 50 holes at 0.8 m
    depth[0:2, 10:20] = 3.3  # 20 spikes at 3 m (+10 %)
    depth[2:10, 10:20] = 3.03  # the other 80 pixels at 3 m read +1 %
    obj = np.zeros((10, 20), bool)
    obj[:, 10:] = True
    acc = SensorAccumulator()
    acc.add(_labelled(depth, ref, object_mask=obj))
    r = acc.result()
    allf = r["by_surface"]["all"]
    assert allf["hole_rate"] == pytest.approx(50 / 200)
    assert allf["spike_rate"] == pytest.approx(20 / 150)
    t = r["by_surface"]["transparent"]
    assert t["hole_rate"] == 0.0 and t["spike_rate"] == pytest.approx(20 / 100)
    assert t["median_abs_rel_error"] == pytest.approx(0.01, rel=0.02)  # 80 of 100 pixels at 1 %
    assert r["by_surface"]["other"]["hole_rate"] == pytest.approx(0.5)
    rows = {tuple(row["range_m"]): row for row in r["by_range"]["all"]}
    assert rows[(0.5, 1.0)]["hole_rate"] == pytest.approx(0.5) and rows[(0.5, 1.0)]["pixels"] == 100
    assert rows[(2.0, 4.0)]["spike_rate"] == pytest.approx(0.2)
    assert rows[(1.0, 2.0)]["pixels"] == 0 and math.isnan(rows[(1.0, 2.0)]["hole_rate"])


def test_floor_pose_recovers_height_and_pitch() -> None:
    T_true = robot_camera_pose(0.0, 0.0, HEIGHT_M, PITCH_DEG)
    T, info = floor_pose(scene_depth(), INTR)
    assert T is not None
    assert info["camera_height_m"] == pytest.approx(HEIGHT_M, abs=1e-4)
    assert info["pitch_down_deg"] == pytest.approx(PITCH_DEG, abs=0.01)
    np.testing.assert_allclose(T, T_true, atol=1e-4)


def test_pose_convention_needs_height_and_pitch_together() -> None:
    with pytest.raises(ConfigError, match="both camera_height_m and pitch_down_deg"):
        PoseConvention(camera_height_m=0.5)


def test_floor_pose_rejects_a_wall() -> None:
    depth = np.full(INTR.shape, 2.0, np.float32)  # a fronto-parallel wall: normal along -z, not up
    T, info = floor_pose(depth, INTR)
    assert T is None and "up-alignment" in info["reason"]


# -- the report on a synthetic TUM recording ------------------------------------------------------------------
def test_validate_tum_recording_known_figures(tmp_path: Path) -> None:
    rec = write_tum(tmp_path / "tum_floor")
    grasp = write_grasp(tmp_path / "grasp_floor")
    out = tmp_path / "report"
    config = ValidateConfig(synthetic=TINY_SYNTHETIC)
    report = validate_recordings([rec, grasp], out, oracle, config, model_info={"path": "oracle"})
    loaded = _strict_json(out / "report.json")
    r = loaded["recordings"]["tum_floor"]
    n = INTR.width * INTR.height
    hole_px, spike_px = 80, 30
    allf = r["sensor"]["by_surface"]["all"]
    assert r["frames"] == N_FRAMES and r["reference"] == ["temporal-median"]
    assert allf["hole_rate"] == pytest.approx(hole_px / n)
    assert allf["spike_rate"] == pytest.approx(spike_px / (n - hole_px))
    true = np.round(scene_depth() * 5000.0) / 5000.0
    sq = sum(float(np.sum((frame_depth(k)[spike_block(k)] - true[spike_block(k)]) ** 2)) for k in range(N_FRAMES))
    assert allf["rmse_m"] == pytest.approx(math.sqrt(sq / (N_FRAMES * (n - hole_px))), rel=1e-5)
    # positive class: unreliable; the oracle is perfect, validity gives the base rate
    assert r["auprc"]["drm"] == 1.0 and r["f1"]["drm"] == 1.0
    assert r["unreliable_rate"] == pytest.approx(spike_px / (n - hole_px))
    assert r["auprc"]["validity"] == pytest.approx(r["unreliable_rate"])
    assert set(r["auprc"]) == {"drm", "validity", "local_variance"}
    assert loaded["overall"]["auprc"]["drm"] == 1.0
    # the costmap: floor-plane pose, every method, FOR/FSR against the reference-depth map
    seq = r["costmap"]["sequences"][0]
    assert seq["pose"] == "floor-plane fit"
    assert seq["camera_height_m"] == pytest.approx(HEIGHT_M, abs=2e-3)
    assert seq["pitch_down_deg"] == pytest.approx(PITCH_DEG, abs=0.5)
    assert set(seq["methods"]) == {"naive", "gating", "median", "temporal", "rs-filters", "drm"}
    assert seq["reference_map"]["occupied_cells"] > 0 and seq["reference_map"]["free_cells"] > 0
    for m, row in seq["methods"].items():
        assert 0.0 <= row["for"] <= 1.0 and 0.0 <= row["fsr"] <= 1.0, m
    # the ClearGrasp-layout view: its spikes persist (one view held for min_frames), so they mark obstacles
    g = loaded["recordings"]["grasp_floor"]
    assert g["reference"] == ["opaque"]
    assert g["sensor"]["by_surface"]["transparent"]["spike_rate"] == 1.0
    assert g["sensor"]["by_surface"]["other"]["spike_rate"] == 0.0
    gseq = g["costmap"]["sequences"][0]
    assert gseq["pose"] == "floor-plane fit" and gseq["looped"] and gseq["frames_used"] == 10
    assert gseq["methods"]["naive"]["for"] > 0.02  # the short readings 0.15 m above the floor: false obstacles
    assert gseq["methods"]["drm"]["for"] == 0.0  # the oracle gates every spike
    assert gseq["methods"]["drm"]["fsr"] > gseq["methods"]["naive"]["fsr"]
    assert g["auprc"]["drm"] == 1.0
    assert g["auprc"]["validity"] == pytest.approx(144 / (INTR.width * INTR.height - 80))
    # inside the 'transparent' mask every pixel with depth is a spike; outside none is
    glass = g["reliability_by_surface"]["transparent"]
    assert glass["unreliable_rate"] == 1.0 and glass["pixels_valid"] == 144
    assert glass["auprc"]["drm"] == 1.0 and glass["auprc"]["validity"] == 1.0  # all positives: AP 1 for any score
    assert g["reliability_by_surface"]["other"]["unreliable_rate"] == 0.0
    assert g["reliability_by_surface"]["other"]["auprc"]["drm"] is None  # no positive: null in strict JSON
    assert loaded["overall"]["reliability_by_surface"]["transparent"]["pixels_valid"] == 144
    # pooled over both recordings: positives and pixels add up
    pooled = (spike_px * N_FRAMES + 144) / ((n - hole_px) * N_FRAMES + (n - hole_px))
    assert loaded["overall"]["unreliable_rate"] == pytest.approx(pooled)
    # the synthetic side: the emulator's wall, computed the same way
    syn = loaded["synthetic"]["builtin:wall_1m"]
    assert set(syn["by_surface"]) == {"all", "other"}
    assert 0.0 <= syn["by_surface"]["all"]["hole_rate"] <= 1.0
    assert list((out / "synthetic_cache").glob("*.npz"))
    assert report["recordings"]["tum_floor"]["frames"] == N_FRAMES
    _check_html(out)


def _strict_json(path: Path) -> dict:
    """Parse as strict JSON (a browser's JSON.parse rejects NaN and Infinity)."""

    def reject(name: str) -> None:
        raise AssertionError(f"{path} holds {name}: not strict JSON")

    return json.loads(path.read_text(), parse_constant=reject)


def _check_html(out: Path) -> None:
    page = (out / "index.html").read_text()
    srcs = re.findall(r"src='([^']+)'", page)
    assert srcs, "the page shows no figure"
    for src in srcs:
        assert not src.startswith(("/", "http")), src
        assert (out / src).is_file(), src
    assert "<script" not in page and "<link" not in page and "http" not in page


def test_validate_cli_missing_model_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rec = write_tum(tmp_path / "tum_floor")
    missing = tmp_path / "nope.safetensors"
    code = main(["validate", str(rec), "--out", str(tmp_path / "r"), "--model", str(missing)])
    assert code == 2
    assert str(missing) in capsys.readouterr().err


# -- colour statistics (issue 41 item 4) ----------------------------------------------------------------------
COLOUR_SIGMA, COLOUR_BASE = 6.0, (70.0, 120.0, 170.0)
COLOUR_BLACK_COLUMNS = 64  # the left columns read (0, 0, 0), as colour aligned to depth does outside its view


def write_noisy_colour_tum(root: Path, frames: int = 2) -> Path:
    """A 640x480 TUM folder: a flat wall 2 m away; lossless colour PNGs of Gaussian noise COLOUR_SIGMA around
    COLOUR_BASE (R, G, B), black in the first COLOUR_BLACK_COLUMNS columns."""
    intr = Intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
    (root / "depth").mkdir(parents=True)
    (root / "rgb").mkdir()
    rng = np.random.default_rng(21)
    depth_lines, rgb_lines = ["# depth"], ["# rgb"]
    for k in range(frames):
        t = f"{20.0 + k / 30.0:.6f}"
        cv2.imwrite(str(root / "depth" / f"{t}.png"), np.full(intr.shape, 2.0 * 5000, np.uint16))
        rgb = np.clip(np.rint(np.array(COLOUR_BASE) + rng.normal(0.0, COLOUR_SIGMA, (*intr.shape, 3))), 0, 255)
        rgb[:, :COLOUR_BLACK_COLUMNS] = 0
        cv2.imwrite(str(root / "rgb" / f"{t}.png"), rgb.astype(np.uint8)[:, :, ::-1])
        depth_lines.append(f"{t} depth/{t}.png")
        rgb_lines.append(f"{t} rgb/{t}.png")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "camera_intrinsics.yaml").write_text(
        f"fx: {intr.fx_px}\nfy: {intr.fy_px}\ncx: {intr.cx_px}\ncy: {intr.cy_px}\nwidth: 640\nheight: 480\n")
    return root


def test_validate_colour_statistics_known_noise(tmp_path: Path) -> None:
    rec = write_noisy_colour_tum(tmp_path / "noisy")
    grasp = write_grasp(tmp_path / "grasp_floor")  # a flat grey (128) jpg: no noise
    out = tmp_path / "report"
    # subsample 4: the depth is read at 160x120, the colour statistics still at full resolution
    config = ValidateConfig(synthetic=TINY_SYNTHETIC, subsample=4, methods=("naive",))
    validate_recordings([rec, grasp], out, None, config)
    report = _strict_json(out / "report.json")
    c = report["recordings"]["noisy"]["colour"]
    # 640x480 -> 320x240 averages 2x2: sigma halves (plus the 8-bit quantisation's 1/12 level^2)
    assert c["frames"] == 2
    assert c["immerkaer_sigma"] == pytest.approx(math.sqrt(COLOUR_SIGMA**2 + 1 / 12) / 2, rel=0.03)
    np.testing.assert_allclose(c["mean_rgb"], np.array(COLOUR_BASE) + 1 / 8, atol=0.1)  # cv2's rounding: +1/8
    assert all(r["pixels"] == (320 - COLOUR_BLACK_COLUMNS // 2) * 240 for r in c["per_frame"])  # black left out
    g = report["recordings"]["grasp_floor"]["colour"]
    assert g["frames"] == 1 and g["immerkaer_sigma"] == pytest.approx(0.0, abs=1e-9)
    assert g["mean_level"] == pytest.approx(128.0, abs=0.5)
    emu = report["synthetic"]["builtin:wall_1m"]["colour"]
    assert emu["frames"] == 1 and 0 < emu["mean_level"] < 255
    assert c["emulator"] == {"builtin:wall_1m": emu}
    o = report["overall"]["colour"]
    assert o["frames"] == 3 and o["emulator"] == c["emulator"]
    assert o["immerkaer_sigma"] == pytest.approx((c["immerkaer_sigma"] * 2 + g["immerkaer_sigma"]) / 3)
    page = (out / "index.html").read_text()
    assert page.count("<h3>Colour") == 3 and "emulator builtin:wall_1m" in page
    # a second run reads the emulator's colour from its cache: the same figures
    validate_recordings([grasp], tmp_path / "report", None, config)
    assert _strict_json(out / "report.json")["synthetic"]["builtin:wall_1m"]["colour"] == emu
    # without colour: no colour keys
    plain = validate_recordings([grasp], tmp_path / "plain", None,
                                dataclasses.replace(config, colour=False, synthetic=SyntheticConfig(scenes=())))
    assert "colour" not in plain["recordings"]["grasp_floor"] and "colour" not in plain["overall"]


def test_emulated_colour_valid_is_the_colour_cameras_field() -> None:
    from glaresim.render.emulator import EmulatorConfig, with_resolution

    cfg = with_resolution(EmulatorConfig(), 424, 240)
    s = cfg.sensor
    far = np.full((240, 424), 1e4, np.float32)  # the 15 mm offset is negligible at 10 km
    valid = emulated_colour_valid(cfg, far)
    # the columns of the middle row the colour camera sees: |x - cx| <= fx tan(rgb_hfov / 2), from geometry
    depth = Intrinsics.from_hfov(s.width, s.height, s.hfov_deg)
    half_width_px = depth.fx_px * math.tan(math.radians(s.rgb_hfov_deg) / 2)
    assert valid[120].sum() == pytest.approx(2 * half_width_px, abs=3)
    assert not valid[:, 0].any() and valid[120, 212]


def test_shipped_model_absent_is_a_clear_model_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import glaresim.drm.weights as weights

    monkeypatch.setattr(weights, "default_model_path", lambda: tmp_path / "models" / "drm.safetensors")
    with pytest.raises(ModelError, match="no shipped DRM weights"):
        drm_source(None)


# -- the shared real recordings --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    from glaresim.drm import DRMNet, save_model

    torch.manual_seed(0)
    return save_model(tmp_path_factory.mktemp("model") / "tiny.safetensors", DRMNet(), {"note": "random init"})


def test_validate_shared_recordings(tmp_path: Path, tiny_model: Path, capsys: pytest.CaptureFixture) -> None:
    if not SHARED.is_dir():
        pytest.skip(f"shared real data absent ({SHARED})")
    from glaresim.metrics import hole_rate
    from glaresim.real import open_recording

    grasp = SHARED / "cleargrasp-d435"
    bag = SHARED / "librealsense-d435-bag" / "single_depth_color_640x480.bag"
    out = tmp_path / "report"
    code = main(["validate", str(grasp), str(bag), "--model", str(tiny_model), "--backend", "torch",
                 "--out", str(out), "--subsample", "4", "--synthetic", "builtin:glass_pane",
                 "--synthetic-frames", "1", "--synthetic-size", "106x60", "--methods", "naive,gating,drm"])
    assert code == 0, capsys.readouterr().err
    report = _strict_json(out / "report.json")
    g = report["recordings"]["cleargrasp-d435"]
    assert g["reference"] == ["opaque"] and g["shape"] == [180, 320]
    # HR of the raw depth, recomputed here from the files (every 4th pixel)
    with open_recording(grasp) as src:
        holes = [hole_rate(f.depth_m[::4, ::4]) for f in src]
    assert g["sensor"]["by_surface"]["all"]["hole_rate"] == pytest.approx(np.mean(holes))
    t = g["sensor"]["by_surface"]["transparent"]
    assert t["hole_rate"] > g["sensor"]["by_surface"]["other"]["hole_rate"]  # glass: more holes (README)
    assert set(g["comparison"]["builtin:glass_pane"]) == {"all", "other", "transparent"}
    for key in ("auprc", "auprc_all", "f1", "f1_all"):
        assert set(g[key]) == {"drm", "validity", "local_variance"}
        assert set(report["overall"][key]) == {"drm", "validity", "local_variance"}
    assert g["auprc"]["validity"] == pytest.approx(g["unreliable_rate"])
    glass = g["reliability_by_surface"]["transparent"]
    assert set(glass["auprc"]) == {"drm", "validity", "local_variance"}
    assert glass["unreliable_rate"] > g["unreliable_rate"]  # glass pixels with depth are mostly wrong
    seqs = g["costmap"]["sequences"]
    assert len(seqs) == 3 and all(s["pose"] == "floor-plane fit" and "methods" in s for s in seqs)
    assert all(0.35 < s["camera_height_m"] < 0.6 for s in seqs)  # camera ~0.4-0.5 m above the table
    b = report["recordings"]["single_depth_color_640x480.bag"]
    assert b["format"] == "realsense-bag" and b["reference_min_observations"] == 2
    assert "skipped" in b["costmap"]["sequences"][0]  # no floor in view: no meaningful pose
    assert report["model"]["path"] == str(tiny_model)
    # colour: the transparent jpgs' statistics at full resolution (despite --subsample 4), recomputed from the
    # files; the issue quotes Immerkaer sigma 1.3-2.0 and mean levels 99-131 for them
    from glaresim.metrics import colour_stats
    from glaresim.real.folders import read_rgb

    files = [colour_stats(read_rgb(p)) for p in sorted(grasp.glob("*-transparent-rgb-img.jpg"))]
    gc = g["colour"]
    assert gc["frames"] == 3
    assert gc["immerkaer_sigma"] == pytest.approx(np.mean([f.immerkaer_sigma for f in files]))
    assert gc["mean_level"] == pytest.approx(np.mean([f.mean_level for f in files]))
    assert 1.3 <= min(gc["immerkaer_sigma_range"]) and max(gc["immerkaer_sigma_range"]) <= 2.0
    assert b["colour"]["frames"] == 1  # two depth frames, one colour frame
    assert set(gc["emulator"]) == {"builtin:glass_pane"} and gc["emulator"]["builtin:glass_pane"]["frames"] == 1
    _check_html(out)
