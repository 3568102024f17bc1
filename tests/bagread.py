"""Reading simulated bags back with plain rosbags (no thermbench reader), for the tests."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


@dataclass
class Recorded:
    """Every message of a bag by topic: (log_ns, message) in bag order."""

    msgtypes: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))

    def stamps(self, topic: str) -> np.ndarray:
        return np.array(
            [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in self.messages[topic]],
            dtype=np.int64,
        )

    def log_times(self, topic: str) -> np.ndarray:
        return np.array([t for t, _ in self.messages[topic]], dtype=np.int64)


def read_bag(path: Path) -> Recorded:
    out = Recorded()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn in reader.connections:
            out.msgtypes[conn.topic] = conn.msgtype
        for conn, log_ns, raw in reader.messages():
            out.messages[conn.topic].append((log_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def image(msg: Any) -> np.ndarray:
    """A sensor_msgs/Image as written by the simulator (little-endian, unpadded)."""
    dtype = {'mono16': '<u2', '16UC1': '<u2', 'rgb8': 'u1', 'mono8': 'u1'}[msg.encoding]
    arr = np.frombuffer(msg.data.tobytes(), dtype=dtype)
    channels = 3 if msg.encoding == 'rgb8' else 1
    shape = (msg.height, msg.width, channels) if channels > 1 else (msg.height, msg.width)
    return arr.reshape(shape)
