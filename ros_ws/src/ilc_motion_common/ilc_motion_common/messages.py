"""Conversions between numpy arrays and ROS messages (fast paths for big arrays)."""
from __future__ import annotations

import array
from typing import Sequence

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .array_codec import Dim


def to_multiarray(dims: Sequence[Dim], data: np.ndarray) -> Float64MultiArray:
    """Float64MultiArray from a layout and data (array.array copy: ~µs, not ~ms)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=int(size), stride=int(stride))
                      for label, size, stride in dims]
    msg.data = array.array('d', np.ascontiguousarray(data, dtype=np.float64).tobytes())
    return msg


def from_multiarray(msg: Float64MultiArray) -> tuple[list[Dim], np.ndarray]:
    """Layout and data (a zero-copy view when possible) of a Float64MultiArray."""
    dims = [(d.label, int(d.size), int(d.stride)) for d in msg.layout.dim]
    data = msg.data
    values = np.frombuffer(data, dtype=np.float64) if isinstance(data, array.array) \
        else np.asarray(data, dtype=np.float64)
    return dims, values


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def sample_index(stamp, dt_ns: int) -> int:
    """Sample n of a stamp n·dt (rounded to the nearest sample)."""
    return (stamp_to_ns(stamp) + dt_ns // 2) // dt_ns
