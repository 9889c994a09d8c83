"""The folder format of a recorded traversal (simulator or real robot).

Layout of a recording folder::

    meta.json          {"format": "trav_nav.recording", "version": 1, "camera": {fx, fy, cx, cy,
                        width, height}, "T_base_camera": 4x4 (optical frame in base_link),
                        "frame_ids": {...}, "source": "...", plus free-form provenance}
    poses.txt          TUM trajectory of the camera optical frame in the map/odom frame:
                       "stamp tx ty tz qx qy qz qw" per frame, in frame order
    base_poses.txt     TUM trajectory of base_link in the same frame
    rgb/000000.png     8-bit RGB (stored as PNG, BGR order on disk as OpenCV writes it)
    depth/000000.png   16-bit depth in millimetres, 0 = invalid (REP-118 16UC1)
    gt_class/000000.png   optional, simulator only: uint8 class (trav_nav.base.classes), EVALUATION ONLY
    gt_trav/000000.png    optional, simulator only: uint8 0/1 traversable, EVALUATION ONLY

Ground truth is stored in its own folders so that training code can never read it by
accident: :class:`Recording` only returns it through :meth:`Recording.ground_truth`.
"""

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

import cv2
import numpy as np

from ..base.camera import PinholeCamera
from ..base.geometry import make_transform, matrix_to_quaternion
from ..base.io_utils import PathLike, atomic_path, write_json_atomic, write_text_atomic

FORMAT = "trav_nav.recording"
VERSION = 1


class RecordingError(RuntimeError):
    """A recording folder is missing, incomplete or inconsistent."""


@dataclass
class RecordedFrame:
    """One frame of a traversal.

    Attributes:
        stamp: time [s].
        rgb: (H, W, 3) uint8 RGB.
        depth: (H, W) float32 depth [m], 0 where invalid.
        T_map_camera: (4, 4) pose of the camera optical frame in the map/odom frame.
        T_map_base: (4, 4) pose of base_link in the same frame.
    """

    stamp: float
    rgb: np.ndarray
    depth: np.ndarray
    T_map_camera: np.ndarray
    T_map_base: np.ndarray


def read_tum(path: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory file ("stamp tx ty tz qx qy qz qw", '#' comments).

    Returns:
        stamps: (N,) float64 [s]; poses: (N, 4, 4) float64.
    """
    rows = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            if len(parts) != 8:
                raise RecordingError(f"{path}:{lineno}: expected 8 numbers (stamp tx ty tz qx qy qz qw), got {len(parts)}")
            try:
                rows.append([float(p) for p in parts])
            except ValueError as exc:
                raise RecordingError(f"{path}:{lineno}: {exc}") from None
    if not rows:
        return np.zeros(0), np.zeros((0, 4, 4))
    data = np.asarray(rows)
    poses = np.stack([make_transform(r[1:4], r[4:8]) for r in data])
    return data[:, 0], poses


def format_tum(stamps: np.ndarray, poses: np.ndarray) -> str:
    lines = ["# stamp tx ty tz qx qy qz qw"]
    for stamp, T in zip(stamps, poses):
        q = matrix_to_quaternion(T[:3, :3])
        t = T[:3, 3]
        lines.append(f"{stamp:.6f} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}")
    return "\n".join(lines) + "\n"


def _imwrite(path: Path, image: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise RecordingError(f"could not write {path}")


def _imread(path: Path, flags: int) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise RecordingError(f"missing or unreadable image {path}")
    return image


class RecordingWriter:
    """Write a traversal frame by frame; ``close()`` writes the trajectories and metadata.

    Metadata is written last, so a folder without meta.json is an interrupted recording.
    """

    def __init__(self, root: PathLike, camera: PinholeCamera, T_base_camera: np.ndarray, **meta) -> None:
        self.root = Path(root)
        self.camera = camera
        self.T_base_camera = np.asarray(T_base_camera, dtype=np.float64)
        self.meta = meta
        self._stamps: List[float] = []
        self._cam_poses: List[np.ndarray] = []
        self._base_poses: List[np.ndarray] = []
        for sub in ("rgb", "depth"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, frame: RecordedFrame, gt_class: Optional[np.ndarray] = None, gt_trav: Optional[np.ndarray] = None) -> None:
        if frame.rgb.shape[:2] != (self.camera.height, self.camera.width):
            raise RecordingError(f"rgb is {frame.rgb.shape[1]}x{frame.rgb.shape[0]}, camera is {self.camera.width}x{self.camera.height}")
        i = len(self._stamps)
        name = f"{i:06d}.png"
        _imwrite(self.root / "rgb" / name, cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        depth = np.nan_to_num(frame.depth, nan=0.0, posinf=0.0, neginf=0.0)
        depth_mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        _imwrite(self.root / "depth" / name, depth_mm)
        if gt_class is not None:
            _imwrite(self.root / "gt_class" / name, gt_class.astype(np.uint8))
        if gt_trav is not None:
            _imwrite(self.root / "gt_trav" / name, gt_trav.astype(np.uint8))
        self._stamps.append(float(frame.stamp))
        self._cam_poses.append(np.asarray(frame.T_map_camera, dtype=np.float64))
        self._base_poses.append(np.asarray(frame.T_map_base, dtype=np.float64))

    def close(self) -> None:
        stamps = np.asarray(self._stamps)
        write_text_atomic(self.root / "poses.txt", format_tum(stamps, self._cam_poses))
        write_text_atomic(self.root / "base_poses.txt", format_tum(stamps, self._base_poses))
        c = self.camera
        meta = dict(self.meta)
        meta.update(
            format=FORMAT,
            version=VERSION,
            num_frames=len(self._stamps),
            camera=dict(fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy, width=c.width, height=c.height),
            T_base_camera=self.T_base_camera.tolist(),
        )
        write_json_atomic(self.root / "meta.json", meta)

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()


class Recording:
    """Read a recording folder. ``len()``, indexing and iteration give :class:`RecordedFrame`."""

    def __init__(self, root: PathLike) -> None:
        self.root = Path(root)
        meta_path = self.root / "meta.json"
        if not meta_path.is_file():
            raise RecordingError(f"{self.root} is not a complete recording (no meta.json; interrupted?)")
        try:
            self.meta: Dict = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise RecordingError(f"{meta_path}: {exc}") from None
        if self.meta.get("format") != FORMAT:
            raise RecordingError(f"{meta_path}: not a {FORMAT} folder")
        if self.meta.get("version") != VERSION:
            raise RecordingError(f"{meta_path}: version {self.meta.get('version')} is not supported (expected {VERSION})")
        self.camera = PinholeCamera(**self.meta["camera"])
        self.T_base_camera = np.asarray(self.meta["T_base_camera"], dtype=np.float64)
        self.stamps, self.T_map_camera = read_tum(self.root / "poses.txt")
        _, self.T_map_base = read_tum(self.root / "base_poses.txt")
        n = int(self.meta["num_frames"])
        if len(self.stamps) != n or len(self.T_map_base) != n:
            raise RecordingError(f"{self.root}: meta.json says {n} frames, trajectories have {len(self.stamps)}/{len(self.T_map_base)}")

    def __len__(self) -> int:
        return len(self.stamps)

    def _name(self, i: int) -> str:
        if not 0 <= i < len(self):
            raise IndexError(f"frame {i} out of range 0..{len(self) - 1}")
        return f"{i:06d}.png"

    def rgb(self, i: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB of frame ``i``."""
        return cv2.cvtColor(_imread(self.root / "rgb" / self._name(i), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    def depth(self, i: int) -> np.ndarray:
        """(H, W) float32 depth [m] of frame ``i``, 0 where invalid."""
        raw = _imread(self.root / "depth" / self._name(i), cv2.IMREAD_UNCHANGED)
        if raw.dtype != np.uint16:
            raise RecordingError(f"depth image {i} is {raw.dtype}, expected uint16 millimetres")
        return raw.astype(np.float32) * np.float32(0.001)

    def __getitem__(self, i: int) -> RecordedFrame:
        return RecordedFrame(float(self.stamps[i]), self.rgb(i), self.depth(i), self.T_map_camera[i], self.T_map_base[i])

    def __iter__(self) -> Iterator[RecordedFrame]:
        for i in range(len(self)):
            yield self[i]

    @property
    def has_ground_truth(self) -> bool:
        return (self.root / "gt_class").is_dir() and (self.root / "gt_trav").is_dir()

    def ground_truth(self, i: int) -> Tuple[np.ndarray, np.ndarray]:
        """Simulator ground truth of frame ``i``: (class (H, W) uint8, traversable (H, W) bool).

        For evaluation only; no training step may call this on target images.
        """
        name = self._name(i)
        cls = _imread(self.root / "gt_class" / name, cv2.IMREAD_UNCHANGED)
        trav = _imread(self.root / "gt_trav" / name, cv2.IMREAD_UNCHANGED)
        return cls, trav.astype(bool)
