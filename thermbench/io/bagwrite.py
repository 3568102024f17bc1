"""Write ROS1 ``.bag``, ROS2 sqlite3 (``.db3`` in a bag directory) and ``.mcap`` bags.

Everything is written with rosbags: its typestores build and serialise the messages, its
writers lay out the containers. A bag is written under a temporary name beside the target
and renamed only when it closed cleanly, so an interrupted write never leaves something
that looks like a complete bag. This module does not decide *what* to record (that is
``thermbench.sim``) and does not read bags back (``thermbench.io.bags``).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from thermbench.errors import InputError
from thermbench.geometry import matrix_to_pose
from thermbench.io.bagformat import BAG_FORMATS, COMPRESSIONS, BagFormat
from thermbench.io.paths import refuse_existing

if TYPE_CHECKING:
    from types import TracebackType
    from typing import Self

    import numpy.typing as npt
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

    from thermbench.geometry import FloatArray, Intrinsics

IMAGE = 'sensor_msgs/msg/Image'
CAMERA_INFO = 'sensor_msgs/msg/CameraInfo'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'

#: numpy dtype and channel count of each image encoding this writer produces.
ENCODINGS: dict[str, tuple[str, int]] = {
    'mono8': ('u1', 1),
    '8UC1': ('u1', 1),
    'mono16': ('u2', 1),
    '16UC1': ('u2', 1),
    '32FC1': ('f4', 1),
    'rgb8': ('u1', 3),
    'bgr8': ('u1', 3),
    'rgba8': ('u1', 4),
    'bgra8': ('u1', 4),
}


def writer_typestore(fmt: BagFormat) -> Typestore:
    """The typestore bags of ``fmt`` are written with (ROS1 Noetic or ROS2 Humble)."""
    if fmt != 'ros1':
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    # rosbags' Noetic store lacks tf2_msgs; its definition is the same in ROS1 and ROS2.
    store.register(get_types_from_msg(_TF_MESSAGE_DEF, TF_MESSAGE))
    return store


_TF_MESSAGE_DEF = 'geometry_msgs/TransformStamped[] transforms\n'


def bag_path(out: Path, fmt: BagFormat) -> Path:
    """The conventional path of a bag of ``fmt`` named like ``out`` (suffix added if missing)."""
    suffix = {'ros1': '.bag', 'ros2': '', 'mcap': '.mcap'}[fmt]
    if suffix and out.suffix != suffix:
        return out.with_name(out.name + suffix)
    return out


@dataclass(frozen=True)
class Transform:
    """One ``geometry_msgs/TransformStamped`` of a tf tree: ``T_parent_child``."""

    parent: str
    child: str
    matrix: FloatArray


class BagWriter:
    """Write a bag of any supported format; use as a context manager.

    Messages are given as numpy arrays and transforms, the writer builds the ROS messages
    of the format's distribution (ROS1 Noetic, ROS2 Humble) and serialises them. Topics are
    registered on their first message.

    Args:
        path: The bag to write (``.bag`` file, ROS2 bag directory, or ``.mcap`` file).
        fmt: ``ros1``, ``ros2`` or ``mcap``.
        force: Replace an existing ``path``.
        compression: Chunk compression: ``lz4`` or ``bz2`` for ROS1 (default lz4), ``zstd``
            for MCAP (default), ``none`` for either. ROS2 sqlite3 bags are uncompressed.

    Raises:
        InputError: ``path`` exists and ``force`` is not set, or its folder is not writable.

    """

    def __init__(
        self, path: Path, *, fmt: BagFormat, force: bool = False, compression: str | None = None
    ) -> None:
        if fmt not in BAG_FORMATS:
            msg = f'unknown bag format {fmt!r}; choose one of {", ".join(BAG_FORMATS)}'
            raise InputError(msg)
        allowed = COMPRESSIONS[fmt]
        self.compression = allowed[0] if compression is None else compression
        if self.compression not in allowed:
            msg = f'{fmt} bags support compression {", ".join(allowed)}, not {self.compression!r}'
            raise InputError(msg)
        self.path = Path(path)
        self.fmt: BagFormat = fmt
        self.force = force
        self.is_ros1 = fmt == 'ros1'
        self.typestore = writer_typestore(fmt)
        self._staging = self.path.with_name(f'.{self.path.name}.partial')
        # rosbags' MCAP writer makes a bag directory; the .mcap inside it is what we keep.
        self._staged = self._staging / (self.path.stem if fmt == 'mcap' else self.path.name)
        self._writer: Ros1Writer | Ros2Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._seq: dict[str, int] = {}
        refuse_existing([self.path], force=force)
        if self.path.parent.exists() and not self.path.parent.is_dir():
            msg = f'cannot write {self.path}: {self.path.parent} is not a directory'
            raise InputError(msg)

    def __enter__(self) -> Self:
        # Written inside a hidden staging folder under the final name (a ROS2 bag names its
        # storage file after its directory), then moved out in one rename.
        try:
            _remove(self._staging)
            self._staging.mkdir(parents=True)
            if self.is_ros1:
                ros1 = Ros1Writer(self._staged)
                if self.compression != 'none':
                    ros1.set_compression(Ros1Writer.CompressionFormat[self.compression.upper()])
                writer: Ros1Writer | Ros2Writer = ros1
            elif self.fmt == 'mcap':
                writer = Ros2Writer(self._staged, version=9, storage_plugin=StoragePlugin.MCAP)
                if self.compression == 'zstd':
                    # STORAGE mode makes rosbags' MCAP writer zstd-compress each chunk.
                    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            else:
                writer = Ros2Writer(self._staged, version=9, storage_plugin=StoragePlugin.SQLITE3)
            writer.open()
        except OSError as err:
            # Permission denied, a file in the way, a read-only or full disk.
            if self._staging.exists():
                _remove(self._staging)
            msg = f'cannot write {self.path}: {err.strerror}; choose a writable directory'
            raise InputError(msg) from None
        self._writer = writer
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            if exc_type is None:
                writer.close()
                # An MCAP bag is handed out as its bare storage file, which rosbags reads.
                source = (
                    self._staged / f'{self._staged.name}.mcap'
                    if self.fmt == 'mcap'
                    else (self._staged)
                )
                if self.path.exists():
                    _remove(self.path)
                source.rename(self.path)
        finally:
            # On error the unfinished bag goes too: closing it would make it look complete.
            _remove(self._staging)

    # -- messages -----------------------------------------------------------------------

    def write_image(
        self,
        topic: str,
        *,
        stamp_ns: int,
        log_ns: int,
        frame_id: str,
        image: npt.NDArray[Any],
        encoding: str,
    ) -> None:
        """Write one ``sensor_msgs/Image`` (little-endian, rows unpadded).

        Raises:
            ValueError: ``image`` does not fit ``encoding``.

        """
        dtype, channels = ENCODINGS[encoding]
        arr = np.ascontiguousarray(image, dtype=np.dtype(dtype).newbyteorder('<'))
        if arr.ndim != (2 if channels == 1 else 3) or (channels > 1 and arr.shape[2] != channels):
            msg = f'image of shape {arr.shape} does not fit encoding {encoding}'
            raise ValueError(msg)
        height, width = arr.shape[:2]
        msg_type = self.typestore.types[IMAGE]
        message = msg_type(
            header=self._header(topic, stamp_ns, frame_id),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=width * channels * arr.itemsize,
            data=arr.reshape(-1).view(np.uint8),
        )
        self._write(topic, IMAGE, log_ns, message)

    def write_camera_info(
        self, topic: str, *, stamp_ns: int, log_ns: int, frame_id: str, intrinsics: Intrinsics
    ) -> None:
        """Write one ``sensor_msgs/CameraInfo`` for a rectified-or-not pinhole camera."""
        cam = intrinsics
        k = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], dtype=np.float64)
        r = np.eye(3).reshape(-1)
        p = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        d = np.asarray(cam.distortion, dtype=np.float64)
        ts = self.typestore.types
        fields: dict[str, Any] = {
            'header': self._header(topic, stamp_ns, frame_id),
            'height': cam.height,
            'width': cam.width,
            'distortion_model': cam.distortion_model,
            'binning_x': 0,
            'binning_y': 0,
            'roi': ts['sensor_msgs/msg/RegionOfInterest'](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
            ),
        }
        # ROS1 spells the matrices in capitals, ROS2 in lower case.
        names = ('D', 'K', 'R', 'P') if self.is_ros1 else ('d', 'k', 'r', 'p')
        fields.update(dict(zip(names, (d, k, r, p), strict=True)))
        self._write(topic, CAMERA_INFO, log_ns, ts[CAMERA_INFO](**fields))

    def write_pose(
        self, topic: str, *, stamp_ns: int, log_ns: int, frame_id: str, pose: FloatArray
    ) -> None:
        """Write one ``geometry_msgs/PoseStamped``; ``pose`` is ``T_frame_body`` (4x4)."""
        ts = self.typestore.types
        t, q = matrix_to_pose(pose)
        msg = ts[POSE_STAMPED](
            header=self._header(topic, stamp_ns, frame_id),
            pose=ts['geometry_msgs/msg/Pose'](
                position=ts['geometry_msgs/msg/Point'](x=t[0], y=t[1], z=t[2]),
                orientation=ts['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
        )
        self._write(topic, POSE_STAMPED, log_ns, msg)

    def write_transforms(
        self, topic: str, *, stamp_ns: int, log_ns: int, transforms: list[Transform]
    ) -> None:
        """Write one ``tf2_msgs/TFMessage`` (``/tf`` or ``/tf_static``)."""
        ts = self.typestore.types
        stamped = []
        for tf in transforms:
            t, q = matrix_to_pose(tf.matrix)
            stamped.append(
                ts['geometry_msgs/msg/TransformStamped'](
                    header=self._header(topic, stamp_ns, tf.parent, count=False),
                    child_frame_id=tf.child,
                    transform=ts['geometry_msgs/msg/Transform'](
                        translation=ts['geometry_msgs/msg/Vector3'](x=t[0], y=t[1], z=t[2]),
                        rotation=ts['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
                    ),
                )
            )
        self._write(topic, TF_MESSAGE, log_ns, ts[TF_MESSAGE](transforms=stamped))

    # -- internals ----------------------------------------------------------------------

    def _header(self, topic: str, stamp_ns: int, frame_id: str, *, count: bool = True) -> Any:
        ts = self.typestore.types
        stamp = ts['builtin_interfaces/msg/Time'](
            sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
        )
        if not self.is_ros1:
            return ts['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)
        seq = self._seq.get(topic, 0)
        if count:
            self._seq[topic] = seq + 1
        return ts['std_msgs/msg/Header'](seq=seq, stamp=stamp, frame_id=frame_id)

    def _write(self, topic: str, msgtype: str, log_ns: int, msg: object) -> None:
        writer = self._writer
        if writer is None:
            msg_ = 'BagWriter used outside its with-block'
            raise RuntimeError(msg_)
        conn = self._connections.get(topic)
        if conn is None:
            if isinstance(writer, Ros1Writer):
                latching = 1 if topic == '/tf_static' else None
                conn = writer.add_connection(
                    topic, msgtype, typestore=self.typestore, latching=latching
                )
            else:
                conn = writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._connections[topic] = conn
        if isinstance(writer, Ros1Writer):
            data = self.typestore.serialize_ros1(msg, msgtype)
        else:
            data = self.typestore.serialize_cdr(msg, msgtype)
        writer.write(conn, int(log_ns), data)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
