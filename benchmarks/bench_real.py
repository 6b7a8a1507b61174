"""Real-reader throughput and memory: a long synthetic ROS 2 (.mcap) recording read back as Frames.

Writes N depth frames (848x480 16UC1) and N colour frames (640x480 rgb8, on a separate camera with
/tf_static extrinsics) to a temporary mcap bag, then prints:
- frames/s of ``RosBagReader`` (decode + pairing + colour alignment, bilinear and nearest) against the
  baseline of bare ``rosbags`` iteration + deserialisation of the same messages (the ratio is the
  reader's overhead);
- the process RSS at 10 %, 50 % and 100 % of the frames read (flat = streaming, constant memory);
- ms per frame of ``with_reference`` (temporal median, radius 5) in static and pose-compensated mode.

    .venv/bin/python benchmarks/bench_real.py              # 300 frames
    .venv/bin/python benchmarks/bench_real.py --frames 60
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from glaresim.frame import Frame, Intrinsics
from glaresim.real import ReferenceConfig, RosBagReader, with_reference

DEPTH = Intrinsics(430.14, 430.14, 423.5, 239.5, 848, 480)
COLOR = Intrinsics(610.0, 610.0, 319.5, 239.5, 640, 480)


def _rss_mb() -> float:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def write_recording(path: Path, frames: int) -> Path:
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    rng = np.random.default_rng(0)

    def header(ns: int, frame_id: str):
        return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id=frame_id)

    def info(intr: Intrinsics):
        k = np.array([intr.fx_px, 0, intr.cx_px, 0, intr.fy_px, intr.cy_px, 0, 0, 1], float)
        roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return t["sensor_msgs/msg/CameraInfo"](header=header(0, ""), height=intr.height, width=intr.width,
                                               distortion_model="plumb_bob", d=np.zeros(5), k=k, r=np.zeros(9),
                                               p=np.zeros(12), binning_x=0, binning_y=0, roi=roi)

    def tf(parent: str, child: str, x: float):
        tr = t["geometry_msgs/msg/Transform"](translation=t["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=0.0),
                                              rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        return t["geometry_msgs/msg/TransformStamped"](header=header(0, parent), child_frame_id=child, transform=tr)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        def conn(topic: str, msgtype: str):
            return writer.add_connection(topic, msgtype, typestore=store)

        c_di, c_ci = conn("/camera/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo"), conn(
            "/camera/camera/color/camera_info", "sensor_msgs/msg/CameraInfo")
        c_tf = conn("/tf_static", "tf2_msgs/msg/TFMessage")
        c_d = conn("/camera/camera/depth/image_rect_raw", "sensor_msgs/msg/Image")
        c_c = conn("/camera/camera/color/image_raw", "sensor_msgs/msg/Image")
        writer.write(c_di, 1, store.serialize_cdr(info(DEPTH), "sensor_msgs/msg/CameraInfo"))
        writer.write(c_ci, 1, store.serialize_cdr(info(COLOR), "sensor_msgs/msg/CameraInfo"))
        msg = t["tf2_msgs/msg/TFMessage"](transforms=[tf("link", "depth", 0.0), tf("link", "color", 0.015)])
        writer.write(c_tf, 1, store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
        for k in range(frames):
            ns = 10**9 + k * 33_333_333
            depth = (2000 + rng.integers(-20, 20, (480, 848))).astype(np.uint16)
            img = t["sensor_msgs/msg/Image"](header=header(ns, "depth"), height=480, width=848, encoding="16UC1",
                                             is_bigendian=0, step=848 * 2, data=depth.view(np.uint8).ravel())
            writer.write(c_d, ns, store.serialize_cdr(img, "sensor_msgs/msg/Image"))
            rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
            img = t["sensor_msgs/msg/Image"](header=header(ns + 2_000_000, "color"), height=480, width=640,
                                             encoding="rgb8", is_bigendian=0, step=640 * 3, data=rgb.ravel())
            writer.write(c_c, ns + 2_000_000, store.serialize_cdr(img, "sensor_msgs/msg/Image"))
    return next(path.glob("*.mcap"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_recording(Path(tmp) / "bag", args.frames)
        print(f"recording: {args.frames} depth 848x480 + colour 640x480 frames, {path.stat().st_size / 1e6:.0f} MB")

        start = time.perf_counter()
        with AnyReader([path]) as reader:
            count = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None)
        base_s = time.perf_counter() - start
        print(f"baseline (rosbags iterate + deserialise {count} messages): {args.frames / base_s:.1f} depth frames/s")

        for interpolation in ("bilinear", "nearest"):
            marks = {max(1, args.frames // 10): "10 %", max(1, args.frames // 2): "50 %", args.frames: "100 %"}
            rss = []
            start = time.perf_counter()
            with RosBagReader(path, interpolation=interpolation) as source:
                for n, frame in enumerate(source, start=1):
                    if frame.rgb is None:
                        print("unexpected: a frame without colour")
                    if n in marks:
                        rss.append(f"{marks[n]} {_rss_mb():.0f} MB")
            reader_s = time.perf_counter() - start
            print(f"RosBagReader ({interpolation}): {args.frames / reader_s:.1f} frames/s, "
                  f"{reader_s / base_s:.2f}x baseline time; RSS {', '.join(rss)}")
        print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")

    frames = []
    for k in range(12):
        T = np.eye(4)
        T[:3, 3] = [0.01 * k, 0.0, 0.0]
        frames.append(Frame(np.full(DEPTH.shape, 2.0, np.float32), DEPTH, T_world_from_camera=T))
    for mode, use_poses in (("static", False), ("pose-compensated", True)):
        start = time.perf_counter()
        out = list(with_reference(frames, mode="temporal", config=ReferenceConfig(radius=5, use_poses=use_poses)))
        per_ms = (time.perf_counter() - start) / len(out) * 1e3
        print(f"with_reference radius 5 ({mode}) at 848x480: {per_ms:.0f} ms/frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
