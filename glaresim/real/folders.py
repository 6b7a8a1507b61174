"""Folders of frame images: the TUM RGB-D layout and the ClearGrasp real-data layout.

TUM RGB-D (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats): ``rgb/`` and ``depth/`` PNGs
listed with their timestamps in ``rgb.txt`` and ``depth.txt`` ("timestamp filename", '#' comments),
optionally an associations file ("t_rgb rgb/x.png t_depth depth/y.png", as associate.py writes) and
``groundtruth.txt`` ("timestamp tx ty tz qx qy qz qw", camera pose in the world). Depth PNGs are uint16
divided by a depth factor (TUM 5000 per metre; RealSense tools save millimetres, factor 1000). TUM depth
is registered to the colour camera, so rgb and depth share pixels; intrinsics default to TUM's "ROS
default" (fx = fy = 525, cx 319.5, cy 239.5 at 640x480) unless given or found in the folder's
``camera_intrinsics.yaml`` / ``intrinsics.yaml`` (keys fx, fy, cx, cy and width/height or xres/yres).

ClearGrasp real data (Sajjan et al. 2020; ``<id>-transparent-depth-img.exr`` and ``-rgb-img.jpg``, the
opaque-stand-in scene ``<id>-opaque-depth-img.exr``, ``<id>-mask.png``, ``camera_intrinsics.yaml``): depth
EXR in metres (float16, three identical channels, 0 = hole), already aligned to the RGB image. The opaque
depth is the recording's own reference D*: it fills ``Frame.depth_gt_m`` with ``meta['reference'] =
'opaque'``; the mask becomes ``extras['object_mask']``.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import OpenEXR
import yaml
from scipy.spatial.transform import Rotation, Slerp

from glaresim.errors import ReaderError
from glaresim.frame import Frame, Intrinsics, sanitize_depth
from glaresim.real.base import OpenCloseSource
from glaresim.real.messages import matrix_from_transform

__all__ = [
    "TUM_DEFAULT_INTRINSICS",
    "ClearGraspReader",
    "TumFolderReader",
    "is_cleargrasp_folder",
    "is_tum_folder",
    "read_depth_exr",
    "read_depth_png",
    "read_intrinsics_yaml",
    "read_rgb",
]

TUM_DEFAULT_INTRINSICS = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
"""TUM RGB-D's recommended intrinsics of the registered depth/colour images ("ROS default")."""

_INTRINSICS_FILES = ("camera_intrinsics.yaml", "intrinsics.yaml")
_ASSOCIATION_FILES = ("associations.txt", "associate.txt", "association.txt")
_CLEARGRASP_DEPTH = "-transparent-depth-img.exr"


def is_tum_folder(path: Path) -> bool:
    """True for a folder with a TUM ``depth.txt`` list."""
    return path.is_dir() and (path / "depth.txt").is_file()


def is_cleargrasp_folder(path: Path) -> bool:
    """True for a folder with ClearGrasp ``*-transparent-depth-img.exr`` files."""
    return path.is_dir() and any(path.glob(f"*{_CLEARGRASP_DEPTH}"))


# -- image files ---------------------------------------------------------------------------------------
def read_depth_png(path: Path, *, depth_factor: float, frame: int | None = None) -> np.ndarray:
    """(H, W) float32 metres from a uint16 depth PNG (value / depth_factor; 0 = invalid)."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.is_file() else None
    if image is None:
        msg = "Depth image is missing or cannot be decoded."
        raise ReaderError(msg, path=path, frame=frame)
    if image.ndim != 2 or image.dtype != np.uint16:
        msg = f"Depth PNG must be 16-bit single-channel, got {image.dtype} with shape {image.shape}."
        raise ReaderError(msg, path=path, frame=frame)
    return sanitize_depth(image, units_m=1.0 / depth_factor)


def read_depth_exr(path: Path, *, frame: int | None = None) -> np.ndarray:
    """(H, W) float32 metres from a depth EXR (one channel, or the first of R/G/B or Y/Z; 0 = hole)."""
    if not path.is_file():
        msg = "Depth EXR is missing."
        raise ReaderError(msg, path=path, frame=frame)
    try:
        channels = OpenEXR.File(str(path)).channels()
    except (RuntimeError, ValueError, OSError) as err:
        msg = f"Depth EXR cannot be read ({type(err).__name__}: {err})."
        raise ReaderError(msg, path=path, frame=frame) from err
    for name in ("Z", "depth", "Y", "R", "RGB"):
        if name in channels:
            pixels = np.asarray(channels[name].pixels)
            break
    else:
        if len(channels) != 1:
            msg = f"Depth EXR has channels {sorted(channels)}; expected one depth channel (Z, Y, R or RGB)."
            raise ReaderError(msg, path=path, frame=frame)
        pixels = np.asarray(next(iter(channels.values())).pixels)
    if pixels.ndim == 3:
        pixels = pixels[:, :, 0]
    return sanitize_depth(pixels, name=f"depth in {path.name}")


def read_rgb(path: Path, *, frame: int | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB from a JPEG/PNG colour image."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if image is None:
        msg = "Colour image is missing or cannot be decoded."
        raise ReaderError(msg, path=path, frame=frame)
    return np.ascontiguousarray(image[:, :, ::-1])


def read_intrinsics_yaml(path: Path) -> Intrinsics:
    """Intrinsics from a YAML file with fx, fy, cx, cy and width/height (or ClearGrasp's xres/yres)."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        msg = f"Intrinsics file cannot be read ({type(err).__name__}: {err})."
        raise ReaderError(msg, path=path) from err
    if not isinstance(data, dict):
        msg = "Intrinsics file must be a YAML mapping with fx, fy, cx, cy, width/xres, height/yres."
        raise ReaderError(msg, path=path)
    values: dict[str, float] = {}
    for key, aliases in (("fx", ()), ("fy", ()), ("cx", ()), ("cy", ()), ("width", ("xres",)), ("height", ("yres",))):
        found = next((data[k] for k in (key, *aliases) if k in data), None)
        if not isinstance(found, (int, float)) or isinstance(found, bool):
            msg = f"Intrinsics file needs a number for {key!r}, got {found!r}."
            raise ReaderError(msg, path=path, key=key)
        values[key] = float(found)
    try:
        return Intrinsics(
            values["fx"], values["fy"], values["cx"], values["cy"], int(values["width"]), int(values["height"])
        )
    except ValueError as err:
        raise ReaderError(f"Intrinsics are invalid: {err}.", path=path) from err


def _check_shape(image: np.ndarray, intrinsics: Intrinsics, path: Path, frame: int, what: str) -> None:
    if image.shape[:2] != intrinsics.shape:
        h, w = image.shape[:2]
        msg = f"{what} is {w}x{h} but the intrinsics are {intrinsics.width}x{intrinsics.height} (size mismatch)."
        raise ReaderError(msg, path=path, frame=frame)


class _FolderSource(OpenCloseSource):
    """Plumbing shared by the folder readers (they hold no open handles: frames are read one at a time)."""

    path: Path

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()  # type: ignore[attr-defined]


# -- TUM -----------------------------------------------------------------------------------------------
def _read_list(path: Path, columns: int) -> list[list[str]]:
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        parts = text.split()
        if len(parts) < columns:
            msg = f"Line {number} has {len(parts)} fields, expected {columns}: {text!r}."
            raise ReaderError(msg, path=path, key=f"line {number}")
        rows.append([*parts[:columns], str(number)])
    return rows


def _stamp_ns(text: str, path: Path, line: str) -> int:
    try:
        seconds, _, fraction = text.partition(".")
        return int(seconds) * 1_000_000_000 + int((fraction + "000000000")[:9])
    except ValueError as err:
        msg = f"Timestamp {text!r} is not a number of seconds."
        raise ReaderError(msg, path=path, key=f"line {line}") from err


class TumFolderReader(_FolderSource):
    """Frames of a TUM RGB-D style folder; a context manager that reads one frame at a time.

    Args:
        path: the folder (with ``depth.txt``; ``rgb.txt``, an associations file, ``groundtruth.txt``).
        depth_factor: raw PNG value per metre (TUM 5000; RealSense millimetre PNGs 1000).
        intrinsics: of the (registered) depth images; None = the folder's intrinsics YAML or TUM's default.
        rgb: pair colour frames (from the associations file, else nearest in time within ``max_dt_s``).
        associations: name of an associations file in the folder; None = the first of associations.txt,
            associate.txt, association.txt present.
        max_dt_s: largest |t_rgb - t_depth| for nearest-in-time pairing (associate.py's default), seconds.
        max_pose_gap_s: largest gap between two ground-truth poses to interpolate across, seconds.
        poses: use ``groundtruth.txt`` when present (frames outside its time span are skipped and counted
            in ``skipped_no_pose``); False = identity poses.
    """

    format_name = "tum"

    def __init__(
        self,
        path: str | Path,
        *,
        depth_factor: float = 5000.0,
        intrinsics: Intrinsics | None = None,
        rgb: bool = True,
        associations: str | None = None,
        max_dt_s: float = 0.02,
        max_pose_gap_s: float = 0.1,
        poses: bool = True,
    ) -> None:
        self.path = Path(path)
        if not depth_factor > 0:
            msg = f"depth_factor must be positive, got {depth_factor}."
            raise ReaderError(msg, path=self.path, key="depth_factor")
        self.depth_factor = float(depth_factor)
        self._intrinsics_option = intrinsics
        self.use_rgb = rgb
        self._associations_option = associations
        self.max_dt_s = float(max_dt_s)
        self.max_pose_gap_s = float(max_pose_gap_s)
        self.use_poses = poses
        self.intrinsics = TUM_DEFAULT_INTRINSICS
        self.intrinsics_source = "tum-default"
        self._pairs: list[tuple[int, str, int | None, str | None]] = []
        self._poses: tuple[np.ndarray, Rotation, np.ndarray] | None = None
        self.skipped_no_pose = 0

    def open(self) -> None:
        """Read the lists, pair depth with colour and load the ground-truth trajectory."""
        if not is_tum_folder(self.path):
            msg = "Not a TUM-style folder: depth.txt is missing."
            raise ReaderError(msg, path=self.path / "depth.txt")
        if self._intrinsics_option is not None:
            self.intrinsics, self.intrinsics_source = self._intrinsics_option, "option"
        else:
            for name in _INTRINSICS_FILES:
                if (self.path / name).is_file():
                    self.intrinsics, self.intrinsics_source = read_intrinsics_yaml(self.path / name), name
                    break
        self._pairs = self._pair()
        gt = self.path / "groundtruth.txt"
        if self.use_poses and gt.is_file():
            rows = _read_list(gt, 8)
            stamps = np.array([_stamp_ns(r[0], gt, r[8]) for r in rows], dtype=np.int64)
            try:
                values = np.array([[float(x) for x in r[1:8]] for r in rows], dtype=np.float64)
                rotations = Rotation.from_quat(values[:, 3:7])
            except ValueError as err:
                msg = f"groundtruth.txt has a malformed pose ({err})."
                raise ReaderError(msg, path=gt) from err
            order = np.argsort(stamps, kind="stable")
            self._poses = (stamps[order], rotations[order], values[order, :3])

    def _pair(self) -> list[tuple[int, str, int | None, str | None]]:
        depth_list = self.path / "depth.txt"
        depth_rows = [(_stamp_ns(r[0], depth_list, r[2]), r[1]) for r in _read_list(depth_list, 2)]
        if not self.use_rgb:
            return [(t, f, None, None) for t, f in depth_rows]
        names = [self._associations_option] if self._associations_option else list(_ASSOCIATION_FILES)
        for name in names:
            assoc = self.path / name
            if assoc.is_file():
                pairs = []
                for r in _read_list(assoc, 4):
                    depth_first = r[1].startswith("depth")
                    (td, fd), (tc, fc) = ((r[0], r[1]), (r[2], r[3])) if depth_first else ((r[2], r[3]), (r[0], r[1]))
                    pairs.append((_stamp_ns(td, assoc, r[4]), fd, _stamp_ns(tc, assoc, r[4]), fc))
                return pairs
            if self._associations_option:
                msg = "Associations file does not exist."
                raise ReaderError(msg, path=assoc)
        rgb_list = self.path / "rgb.txt"
        if not rgb_list.is_file():
            return [(t, f, None, None) for t, f in depth_rows]
        rgb_rows = sorted((_stamp_ns(r[0], rgb_list, r[2]), r[1]) for r in _read_list(rgb_list, 2))
        rgb_stamps = [t for t, _ in rgb_rows]
        tolerance = round(self.max_dt_s * 1e9)
        pairs = []
        for t, f in depth_rows:
            i = bisect.bisect_left(rgb_stamps, t)
            near = [j for j in (i - 1, i) if 0 <= j < len(rgb_rows)]
            best = min(near, key=lambda j: abs(rgb_stamps[j] - t), default=None)
            if best is not None and abs(rgb_stamps[best] - t) <= tolerance:
                pairs.append((t, f, rgb_rows[best][0], rgb_rows[best][1]))
            else:
                pairs.append((t, f, None, None))
        return pairs

    def __len__(self) -> int:
        """Number of depth frames listed."""
        return len(self._pairs)

    def _pose(self, t_ns: int) -> np.ndarray | None:
        if self._poses is None:
            return np.eye(4)
        stamps, rotations, translations = self._poses
        i = int(np.searchsorted(stamps, t_ns))
        if i < len(stamps) and stamps[i] == t_ns:
            return matrix_from_transform(translations[i], rotations[i].as_quat())
        if i == 0 or i == len(stamps) or (stamps[i] - stamps[i - 1]) * 1e-9 > self.max_pose_gap_s:
            return None
        a = (t_ns - stamps[i - 1]) / (stamps[i] - stamps[i - 1])
        rotation = Slerp([0.0, 1.0], rotations[i - 1 : i + 1])([a])[0]
        translation = (1.0 - a) * translations[i - 1] + a * translations[i]
        return matrix_from_transform(translation, rotation.as_quat())

    def frames(self) -> Iterator[Frame]:
        """Depth frames in list order with their colour frame and interpolated pose.

        Raises:
            ReaderError: a missing or undecodable image, a non-16-bit depth PNG or a size mismatch
                (names the file and the frame index).
        """
        self.skipped_no_pose = 0
        for index, (t_ns, depth_name, rgb_ns, rgb_name) in enumerate(self._pairs):
            pose = self._pose(t_ns)
            if pose is None:
                self.skipped_no_pose += 1
                continue
            depth_path = self.path / depth_name
            depth_m = read_depth_png(depth_path, depth_factor=self.depth_factor, frame=index)
            _check_shape(depth_m, self.intrinsics, depth_path, index, "Depth image")
            rgb = None
            if rgb_name is not None:
                rgb_path = self.path / rgb_name
                rgb = read_rgb(rgb_path, frame=index)
                _check_shape(rgb, self.intrinsics, rgb_path, index, "Colour image")
            yield Frame(
                depth_m=depth_m,
                intrinsics=self.intrinsics,
                T_world_from_camera=pose,
                timestamp_s=t_ns * 1e-9,
                rgb=rgb,
                meta={
                    "source": str(depth_path),
                    "format": self.format_name,
                    "frame_index": index,
                    "stamp_ns": t_ns,
                    "rgb_file": None if rgb_name is None else str(self.path / rgb_name),
                    "rgb_dt_s": None if rgb_ns is None else (rgb_ns - t_ns) * 1e-9,
                    "depth_factor": self.depth_factor,
                    "intrinsics_source": self.intrinsics_source,
                    "pose": "groundtruth" if self._poses is not None else None,
                },
            )


# -- ClearGrasp ----------------------------------------------------------------------------------------
class ClearGraspReader(_FolderSource):
    """Frames of a ClearGrasp real-data folder (transparent scenes with opaque references).

    Args:
        path: the folder (``<id>-transparent-depth-img.exr`` ... and ``camera_intrinsics.yaml``).
        reference: fill ``depth_gt_m`` from ``<id>-opaque-depth-img.exr`` (``meta['reference'] = 'opaque'``).
        intrinsics: override of ``camera_intrinsics.yaml``.
    """

    format_name = "cleargrasp"

    def __init__(self, path: str | Path, *, reference: bool = True, intrinsics: Intrinsics | None = None) -> None:
        self.path = Path(path)
        self.use_reference = reference
        self._intrinsics_option = intrinsics
        self.intrinsics: Intrinsics | None = None
        self.frame_ids: list[str] = []

    def open(self) -> None:
        """List the frames and read the intrinsics."""
        if not is_cleargrasp_folder(self.path):
            msg = f"Not a ClearGrasp folder: no *{_CLEARGRASP_DEPTH} files."
            raise ReaderError(msg, path=self.path)
        self.frame_ids = sorted(p.name[: -len(_CLEARGRASP_DEPTH)] for p in self.path.glob(f"*{_CLEARGRASP_DEPTH}"))
        if self._intrinsics_option is not None:
            self.intrinsics = self._intrinsics_option
        else:
            yaml_path = self.path / "camera_intrinsics.yaml"
            if not yaml_path.is_file():
                msg = "camera_intrinsics.yaml is missing (or pass intrinsics=)."
                raise ReaderError(msg, path=yaml_path)
            self.intrinsics = read_intrinsics_yaml(yaml_path)

    def __len__(self) -> int:
        """Number of frames."""
        return len(self.frame_ids)

    def frames(self) -> Iterator[Frame]:
        """Frames in id order: transparent depth and RGB, opaque reference depth, object mask.

        Raises:
            ReaderError: a missing or undecodable file or a size mismatch (names the file and the frame).
        """
        if self.intrinsics is None:
            msg = "Reader is not open (use it as a context manager)."
            raise ReaderError(msg, path=self.path)
        intr = self.intrinsics
        for index, frame_id in enumerate(self.frame_ids):
            depth_path = self.path / f"{frame_id}{_CLEARGRASP_DEPTH}"
            depth_m = read_depth_exr(depth_path, frame=index)
            _check_shape(depth_m, intr, depth_path, index, "Depth image")
            rgb_path = self.path / f"{frame_id}-transparent-rgb-img.jpg"
            rgb = read_rgb(rgb_path, frame=index)
            _check_shape(rgb, intr, rgb_path, index, "Colour image")
            extras: dict[str, np.ndarray] = {}
            mask_path = self.path / f"{frame_id}-mask.png"
            if mask_path.is_file():
                mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
                if mask is None:
                    msg = "Object mask cannot be decoded."
                    raise ReaderError(msg, path=mask_path, frame=index)
                _check_shape(mask, intr, mask_path, index, "Object mask")
                extras["object_mask"] = mask > 0
            depth_gt_m = None
            if self.use_reference:
                ref_path = self.path / f"{frame_id}-opaque-depth-img.exr"
                depth_gt_m = read_depth_exr(ref_path, frame=index)
                _check_shape(depth_gt_m, intr, ref_path, index, "Opaque reference depth")
            yield Frame(
                depth_m=depth_m,
                intrinsics=intr,
                T_world_from_camera=np.eye(4),
                timestamp_s=0.0,
                rgb=rgb,
                depth_gt_m=depth_gt_m,
                extras=extras,
                meta={
                    "source": str(depth_path),
                    "format": self.format_name,
                    "frame_index": index,
                    "frame_id": frame_id,
                    "stamp_ns": None,
                    "reference": "opaque" if depth_gt_m is not None else None,
                },
            )
