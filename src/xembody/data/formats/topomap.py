"""The topological map as a file format: a recorded route's images, oldest first.

A user drives the robot along a route once and records the forward camera at 4 Hz: that image
sequence is the map the deploy runtime's navigator
(:class:`~xembody.deploy.navigator.TopologicalNavigator`) follows, and what the simulator's
``record-map`` writes. Layout on disk (written to a temporary folder and renamed, never
half-written)::

    my_route/
        map.json     {"format": "xembody-topomap", "version": 1, "rate_hz": 4.0,
                      "camera": "image", "robot": "locobot",
                      "nodes": [{"image": "000000.jpg", "pose": [x, y, yaw]}, ...]}
        000000.jpg   node 0 (the start), RGB JPEG
        000001.jpg   ...
                     the last node is the goal

``pose`` (metres, metres, radians in any fixed odometry frame) is optional, all nodes or none;
it is kept only to score runs (how far along the route a robot got), the navigator never reads
it. :meth:`TopologicalMap.load` reads maps up to :data:`MAP_VERSION` and raises a DataError
naming the file, node and key on anything malformed; :meth:`TopologicalMap.save` writes the
current version, replacing the whole folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from xembody.atomic import atomic_dir
from xembody.data.episode import DataError, decode_image_bytes

MAP_FILE = "map.json"
MAP_FORMAT = "xembody-topomap"
MAP_VERSION = 1
JPEG_QUALITY = 95


@dataclass
class TopologicalMap:
    """A recorded route: node images (oldest = start, last = goal) and optional poses.

    Attributes:
        images: uint8 [H, W, 3] per node, all the same size.
        poses: float [N, 3] (x m, y m, yaw rad) per node for scoring, or None.
        rate_hz: rate at which the nodes were recorded (the paper and GNM: 4 Hz).
        camera: camera key the images came from.
        robot: name of the robot that recorded it.
    """

    images: list[np.ndarray] = field(default_factory=list)
    poses: np.ndarray | None = None
    rate_hz: float = 4.0
    camera: str = ""
    robot: str = ""

    def __post_init__(self):
        for i, image in enumerate(self.images):
            self._check_image(image, f"node {i}")
        if self.poses is not None:
            self.poses = np.asarray(self.poses, dtype=np.float64)
            if self.poses.shape != (len(self.images), 3) or not np.isfinite(self.poses).all():
                raise ValueError(f"poses: expected finite float [{len(self.images)}, 3] "
                                 f"(x, y, yaw per node), got shape {list(self.poses.shape)}")
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz: must be > 0, got {self.rate_hz!r}")

    def __len__(self) -> int:
        return len(self.images)

    def _check_image(self, image: np.ndarray, where: str) -> None:
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 \
                or image.shape[-1] != 3:
            raise ValueError(f"{where}: expected a uint8 [H, W, 3] RGB image, got "
                             f"{getattr(image, 'dtype', type(image))} "
                             f"{list(getattr(image, 'shape', []))}")
        if self.images and image.shape != self.images[0].shape:
            raise ValueError(f"{where}: image {list(image.shape)} differs from node 0's "
                             f"{list(self.images[0].shape)}")

    def add(self, image: np.ndarray, pose=None) -> None:
        """Append a node (while recording). ``pose`` (x, y, yaw) only if every node has one."""
        self._check_image(image, f"node {len(self.images)}")
        if (pose is None) != (self.poses is None) and self.images:
            raise ValueError(f"node {len(self.images)}: give a pose for every node or for none")
        if pose is not None:
            pose = np.asarray(pose, dtype=np.float64).reshape(1, 3)
            self.poses = pose if self.poses is None else np.concatenate([self.poses, pose])
        self.images.append(image.copy())

    def save(self, path: str | Path) -> Path:
        """Write the map folder atomically; an existing map at ``path`` is replaced."""
        if not self.images:
            raise ValueError("save: the map has no nodes")
        path = Path(path)
        if path.exists() and not (path / MAP_FILE).exists():
            raise DataError(f"{path}: exists and is not a topological map (no {MAP_FILE}); "
                            "refusing to replace it")
        with atomic_dir(path) as tmp:
            nodes = []
            for i, image in enumerate(self.images):
                name = f"{i:06d}.jpg"
                Image.fromarray(image).save(tmp / name, quality=JPEG_QUALITY)
                node = {"image": name}
                if self.poses is not None:
                    node["pose"] = [float(x) for x in self.poses[i]]
                nodes.append(node)
            meta = {"format": MAP_FORMAT, "version": MAP_VERSION, "rate_hz": self.rate_hz,
                    "camera": self.camera, "robot": self.robot, "nodes": nodes}
            (tmp / MAP_FILE).write_text(json.dumps(meta, indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> TopologicalMap:
        """Read a map folder; DataError naming the file, node and key on anything malformed."""
        path = Path(path)
        file = path / MAP_FILE
        try:
            meta = json.loads(file.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DataError(f"{file}: unreadable topological map: {exc}") from None
        if not isinstance(meta, dict) or meta.get("format") != MAP_FORMAT:
            raise DataError(f"{file}: 'format': expected {MAP_FORMAT!r}, got "
                            f"{meta.get('format') if isinstance(meta, dict) else meta!r}")
        if not isinstance(meta.get("version"), int) or meta["version"] > MAP_VERSION:
            raise DataError(f"{file}: 'version': {meta.get('version')!r}; this xembody reads "
                            f"maps up to version {MAP_VERSION}")
        nodes = meta.get("nodes")
        if not isinstance(nodes, list) or not nodes:
            raise DataError(f"{file}: 'nodes': expected a non-empty list of nodes")
        rate = meta.get("rate_hz", 4.0)
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
            raise DataError(f"{file}: 'rate_hz': expected a positive number, got {rate!r}")
        images, poses = [], []
        for i, node in enumerate(nodes):
            where = f"{file}: node {i}"
            if not isinstance(node, dict) or not isinstance(node.get("image"), str):
                raise DataError(f"{where}: 'image': expected a file name, got {node!r}")
            image_file = path / node["image"]
            try:
                data = image_file.read_bytes()
            except OSError as exc:
                raise DataError(f"{where}: 'image': cannot read {image_file}: {exc}") from None
            image = decode_image_bytes(data, f"{image_file} (node {i})")
            if images and image.shape != images[0].shape:
                raise DataError(f"{where}: 'image': {list(image.shape)} differs from node 0's "
                                f"{list(images[0].shape)}")
            images.append(image)
            pose = node.get("pose")
            if pose is not None:
                if not (isinstance(pose, list) and len(pose) == 3 and all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) for x in pose)):
                    raise DataError(f"{where}: 'pose': expected [x, y, yaw] numbers, got {pose!r}")
                poses.append(pose)
        if poses and len(poses) != len(images):
            raise DataError(f"{file}: 'pose': {len(poses)} of {len(images)} nodes have one; "
                            "give every node a pose or none")
        return cls(images=images, poses=np.asarray(poses) if poses else None, rate_hz=float(rate),
                   camera=str(meta.get("camera", "")), robot=str(meta.get("robot", "")))
