"""Job machinery: shard plan, determinism across backends, resume after SIGKILL, progress lines.

Uses the analytic plane producer of tests/jobs_helpers.py (cheap, deterministic); the real emulator is
exercised in tests/test_jobs_emulator.py.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from jobs_helpers import PLANE_STEP_M, PlaneConfig, plane_depth_m

from glaresim.dataset import open_dataset, verify_dataset
from glaresim.dataset.format import MANIFEST_FILE, SHARDS_DIR, file_sha256, read_manifest
from glaresim.errors import ConfigError, DatasetError
from glaresim.jobs import frame_seed, plan_shards, render_dataset, run_shard

TESTS_DIR = Path(__file__).resolve().parent
PRODUCER = "jobs_helpers:plane_frame"


def _payloads(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every EXR file and manifest under root/shards."""
    out = {}
    for p in sorted((root / SHARDS_DIR).rglob("*")):
        if p.is_file():
            out[str(p.relative_to(root))] = file_sha256(p)[0]
    return out


def test_plan_covers_every_frame_once() -> None:
    shards = plan_shards(["a", "scenes/b.yaml"], frames=10, seed=3, shard_size=4)
    assert [s.shard_id for s in shards] == ["a_s3_000000", "a_s3_000004", "a_s3_000008",
                                            "b_s3_000000", "b_s3_000004", "b_s3_000008"]
    for spec in ("a", "scenes/b.yaml"):
        idx = [i for s in shards if s.spec == spec for i in s.frame_indices]
        assert idx == list(range(10))
    with pytest.raises(ConfigError, match="frames must be >= 1"):
        plan_shards(["a"], frames=0)
    with pytest.raises(ConfigError, match="share the id 'b'"):
        plan_shards(["x/b.yaml", "y/b.yaml"], frames=1)


def test_frame_seed_depends_on_seed_and_index_only() -> None:
    seeds = {frame_seed(s, i) for s in range(3) for i in range(50)}
    assert len(seeds) == 150  # all distinct
    assert frame_seed(7, 12) == frame_seed(7, 12)
    assert frame_seed(7, 12) == int(np.random.SeedSequence([7, 12]).generate_state(1, np.uint32)[0])


def test_same_bytes_inprocess_pool1_pool2(tmp_path: Path) -> None:
    cfg = PlaneConfig()
    roots = {}
    for name, workers in (("inproc", 0), ("pool1", 1), ("pool2", 2)):
        roots[name] = tmp_path / name
        res = render_dataset(["plane", "gloss"], roots[name], 6, cfg, seed=5, shard_size=2, workers=workers,
                             producer=PRODUCER, progress="off")
        assert (res.rendered, res.skipped, res.frames_total) == (12, 0, 12)
    ref = _payloads(roots["inproc"])
    assert len([k for k in ref if k.endswith(".exr")]) == 12
    assert _payloads(roots["pool1"]) == ref
    assert _payloads(roots["pool2"]) == ref
    assert (roots["pool2"] / "dataset.json").read_bytes() == (roots["inproc"] / "dataset.json").read_bytes()
    # content is what the producer's geometry says: the wall at 2.0 + 0.01 i metres
    ds = open_dataset(roots["pool2"])
    for fid in ds.frame_ids:
        rec = ds.record(fid)
        gt = ds.frame(fid).depth_gt_m
        np.testing.assert_allclose(gt, plane_depth_m(rec.frame_index), rtol=0, atol=1e-6)


def test_ray_local_cluster_same_bytes(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'glaresim[cluster]'")
    cfg = PlaneConfig()
    render_dataset(["plane"], tmp_path / "ref", 6, cfg, seed=1, shard_size=2, workers=0, producer=PRODUCER,
                   progress="off")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(TESTS_DIR)}})
    try:
        res = render_dataset(["plane"], tmp_path / "ray", 6, cfg, seed=1, shard_size=2, ray_address="local",
                             producer=PRODUCER, progress="off")
    finally:
        ray.shutdown()
    assert res.backend == "ray" and res.rendered == 6
    assert _payloads(tmp_path / "ray") == _payloads(tmp_path / "ref")
    assert verify_dataset(tmp_path / "ray").ok


def test_rerun_skips_complete_and_redoes_damaged(tmp_path: Path) -> None:
    cfg = PlaneConfig()
    root = tmp_path / "ds"
    render_dataset(["plane"], root, 5, cfg, shard_size=5, workers=0, producer=PRODUCER, progress="off")
    ref = _payloads(root)
    shard_dir = root / SHARDS_DIR / "plane_s0_000000"
    victim = shard_dir / "plane_s0_000003.exr"
    victim.write_bytes(victim.read_bytes()[:1000])  # a partial frame
    (shard_dir / ".plane_s0_000004.exr.tmp-deadbeef").write_bytes(b"half")  # a killed write
    res = render_dataset(["plane"], root, 5, cfg, shard_size=5, workers=0, producer=PRODUCER, progress="off")
    assert (res.rendered, res.skipped) == (1, 4)
    assert _payloads(root) == ref
    assert verify_dataset(root).ok
    res = render_dataset(["plane"], root, 5, cfg, shard_size=5, workers=0, producer=PRODUCER, progress="off")
    assert (res.rendered, res.skipped) == (0, 5)


def test_rerun_with_other_config_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    render_dataset(["plane"], root, 2, PlaneConfig(), workers=0, producer=PRODUCER, progress="off")
    with pytest.raises(DatasetError, match=r"dataset\.json: this folder holds a dataset made with another job"):
        render_dataset(["plane"], root, 2, PlaneConfig(noise_m=0.0), workers=0, producer=PRODUCER,
                       progress="off")


def test_bad_producer_reference() -> None:
    with pytest.raises(ConfigError, match="cannot load frame producer 'jobs_helpers:nope'"):
        render_dataset(["plane"], "unused", 1, PlaneConfig(), producer="jobs_helpers:nope")


def test_progress_log_lines(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="glaresim.jobs"):
        render_dataset(["plane"], tmp_path / "ds", 3, PlaneConfig(), workers=0, producer=PRODUCER,
                       progress="log")
    last = [r.getMessage() for r in caplog.records if r.name == "glaresim.jobs"][-1]
    assert last.startswith("3/3 frames, ") and "frames/s, ETA 0 s" in last


def _cli(args: list[str], env: dict[str, str], **kw: object) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "glaresim.cli", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def test_sigkill_midway_then_rerun_is_complete(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    frames = 16
    args = ["render", "plane", "--frames", str(frames), "--out", str(root), "--width", "64", "--height", "48",
            "--workers", "2", "--shard-size", "4", "--producer", PRODUCER,
            "--config-factory", "jobs_helpers:plane_config"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")])}
    slow = {**env, "GLARESIM_TEST_FRAME_DELAY_S": "0.3"}
    proc = _cli(args, slow, start_new_session=True)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if len(list(root.glob(f"{SHARDS_DIR}/*/*.exr"))) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail(f"render exited early: {proc.communicate()}")
            time.sleep(0.05)
        else:
            pytest.fail("no frames appeared within 60 s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the parent and its pool workers, like a lost node
        proc.communicate()
    done_before = sum(len(read_manifest(p)) for p in root.glob(f"{SHARDS_DIR}/*/{MANIFEST_FILE}"))
    assert 0 < done_before < frames
    assert not verify_dataset(root).ok

    rerun = _cli(args, env)
    out, err = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, err
    assert f"of {frames} in" in out
    report = verify_dataset(root)
    assert report.ok, report.lines()
    assert report.frames_ok == frames
    ds = open_dataset(root)
    assert sorted(ds.record(f).frame_index for f in ds.frame_ids) == list(range(frames))
    assert len(list(root.glob(f"{SHARDS_DIR}/*/*.exr"))) == frames
    # the interrupted-and-resumed dataset equals an uninterrupted one, byte for byte
    clean = tmp_path / "clean"
    render_dataset(["plane"], clean, frames, PlaneConfig(), shard_size=4, workers=0, producer=PRODUCER,
                   progress="off")
    assert _payloads(root) == _payloads(clean)
    verify = subprocess.run([sys.executable, "-m", "glaresim.cli", "dataset", "verify", str(root)],
                            capture_output=True, text=True, env=env, check=False)
    assert verify.returncode == 0 and f"{frames}/{frames} frames ok" in verify.stdout


def _pool_workers_of(pid: int) -> list[int]:
    """Pids of the processes whose parent is ``pid`` and whose command line is a multiprocessing spawn."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == pid and b"spawn_main" in cmdline:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers die with their parent via Linux's "
                    "PR_SET_PDEATHSIG")
def test_a_killed_render_takes_its_pool_workers_with_it(tmp_path: Path) -> None:
    """SIGKILL to the job's process alone (no cleanup runs): its two workers stop within seconds instead of
    rendering on into the folder, as they did before (found when a killed pipeline.model left two behind)."""
    root = tmp_path / "ds"
    args = ["render", "plane", "--frames", "40", "--out", str(root), "--width", "64", "--height", "48",
            "--workers", "2", "--shard-size", "4", "--producer", PRODUCER,
            "--config-factory", "jobs_helpers:plane_config"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")]),
           "GLARESIM_TEST_FRAME_DELAY_S": "0.3"}
    proc = _cli(args, env, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline and not (len(workers) == 2 and list(root.glob(f"{SHARDS_DIR}/*/*.exr"))):
            if proc.poll() is not None:
                pytest.fail(f"render exited early: {proc.communicate()}")
            workers = _pool_workers_of(proc.pid)
            time.sleep(0.05)
        assert len(workers) == 2, f"expected 2 pool workers of {proc.pid}, found {workers}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)  # not communicate(): a surviving worker holds the pipes open
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers), "pool workers outlived the killed job"
        done = len(list(root.glob(f"{SHARDS_DIR}/*/*.exr")))
        time.sleep(1.0)
        assert len(list(root.glob(f"{SHARDS_DIR}/*/*.exr"))) == done  # nothing writes on
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.communicate()


def test_run_shard_rejects_non_frames(tmp_path: Path) -> None:
    shard = plan_shards(["plane"], 1)[0]
    with pytest.raises(DatasetError, match="producer returned dict, not a glaresim Frame"):
        run_shard(tmp_path, shard, None, lambda spec, seed, i, cfg: {})


def test_cli_render_then_conflicting_rerun(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from glaresim.cli import main

    base = ["render", "plane", "--frames", "3", "--out", str(tmp_path / "ds"), "--workers", "0",
            "--producer", PRODUCER, "--config-factory", "jobs_helpers:plane_config", "--progress", "off"]
    assert main([*base, "--width", "40", "--height", "30"]) == 0
    assert "rendered 3 frames (0 already done) of 3" in capsys.readouterr().out
    assert open_dataset(tmp_path / "ds")[2].shape == (30, 40)
    assert main([*base, "--width", "40", "--height", "30"]) == 0
    assert "rendered 0 frames (3 already done) of 3" in capsys.readouterr().out
    assert main([*base, "--width", "32", "--height", "24"]) == 2
    assert "made with another job" in capsys.readouterr().err


def test_several_seeds_and_a_pose_stride(tmp_path: Path) -> None:
    """Each (spec, seed) is a scene; frame k is trajectory pose k * stride; verify expects exactly those."""
    from glaresim.jobs import plan_shards

    shards = plan_shards(["a", "b"], frames=5, seed=[3, 7], shard_size=2, stride=10)
    assert [s.shard_id for s in shards if s.spec == "a"] == [
        "a_s3_000000", "a_s3_000020", "a_s3_000040", "a_s7_000000", "a_s7_000020", "a_s7_000040"]
    assert [list(s.frame_indices) for s in shards[:3]] == [[0, 10], [20, 30], [40]]
    assert sum(len(s.frame_indices) for s in shards) == 2 * 2 * 5
    with pytest.raises(ConfigError, match="seeds must be distinct"):
        plan_shards(["a"], 2, seed=[1, 1])


def test_render_with_seeds_and_stride_verifies_clean(tmp_path: Path) -> None:
    cfg = PlaneConfig(width=16, height=12)
    res = render_dataset(["plane"], tmp_path, 3, cfg, seed=[0, 1], shard_size=2, stride=4, workers=0,
                         producer=PRODUCER, progress="off")
    assert (res.rendered, res.frames_total) == (6, 6)
    ds = open_dataset(tmp_path)
    assert sorted(r.frame_id for r in ds.records) == [
        f"plane_s{s}_{i:06d}" for s in (0, 1) for i in (0, 4, 8)]
    assert verify_dataset(tmp_path).ok


def test_burst_renders_consecutive_pairs_with_a_previous_frame(tmp_path: Path) -> None:
    """--burst 2: each sampled pose k * stride also renders pose k * stride + 1, whose previous frame is then
    in the dataset (DRM-Net's |delta depth| input); the plan, verify and a resume all know the extra frames."""
    from glaresim.dataset.torch_dataset import DRMDataset

    shards = plan_shards(["a"], frames=3, seed=0, shard_size=2, stride=4, burst=2)
    assert [list(s.frame_indices) for s in shards] == [[0, 1, 4, 5], [8, 9]]
    with pytest.raises(ConfigError, match=r"burst must be in 1..stride \(4\)"):
        plan_shards(["a"], frames=3, stride=4, burst=5)
    with pytest.raises(ConfigError, match="burst must be in"):
        plan_shards(["a"], frames=3, burst=2)  # stride 1: bursts would overlap

    cfg = PlaneConfig(width=16, height=12)
    res = render_dataset(["plane"], tmp_path / "b", 3, cfg, shard_size=2, stride=4, burst=2, workers=0,
                         producer=PRODUCER, progress="off")
    assert (res.rendered, res.frames_total) == (6, 6)
    ds = open_dataset(tmp_path / "b")
    assert [ds.record(f).frame_index for f in ds.frame_ids] == [0, 1, 4, 5, 8, 9]
    assert ds.previous("plane_s0_000005") == "plane_s0_000004"
    assert ds.previous("plane_s0_000004") is None
    assert verify_dataset(tmp_path / "b").ok
    info = (tmp_path / "b" / "dataset.json").read_text()
    assert '"burst":2' in info
    # the second frame of a pair sees the wall move by the producer's step between consecutive poses
    items = DRMDataset(ds, size=None)
    second = items[ds.frame_ids.index("plane_s0_000005")]
    delta = second["delta_depth_m"][second["delta_depth_m"] > 0]
    assert delta.numel() > 0.5 * second["depth_m"].numel()
    assert float(delta.median()) == pytest.approx(PLANE_STEP_M, abs=0.004)  # |noise difference| ~ 0.0057 m
    first = items[ds.frame_ids.index("plane_s0_000004")]
    assert float(first["delta_depth_m"].abs().max()) == 0.0
    again = render_dataset(["plane"], tmp_path / "b", 3, cfg, shard_size=2, stride=4, burst=2, workers=0,
                           producer=PRODUCER, progress="off")
    assert (again.rendered, again.skipped) == (0, 6)

    # without --burst the dataset.json has no burst key (older folders resume unchanged)
    render_dataset(["plane"], tmp_path / "s", 1, cfg, stride=4, workers=0, producer=PRODUCER, progress="off")
    assert "burst" not in (tmp_path / "s" / "dataset.json").read_text()


def test_emulator_revision_is_part_of_the_job(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Frames of another emulator revision (e.g. before a matcher recalibration) are never resumed into."""
    from glaresim import jobs

    cfg = PlaneConfig(width=16, height=12)
    render_dataset(["plane"], tmp_path, 2, cfg, workers=0, producer=PRODUCER, progress="off")
    rec = open_dataset(tmp_path).records[0]
    assert rec.emulator.endswith(f" r{jobs.EMULATOR_REVISION}")
    # the job's config hash is computed in glaresim.jobs.runner, which holds its own reference to the constant
    monkeypatch.setattr(jobs.runner, "EMULATOR_REVISION", jobs.EMULATOR_REVISION + 1)
    with pytest.raises(DatasetError, match="made with another job"):
        render_dataset(["plane"], tmp_path, 2, cfg, workers=0, producer=PRODUCER, progress="off")
