"""Read a rosbags ``Reader``'s messages grouped by topic, in ``Reader.messages``' order.

Only the public ``rosbags.rosbag2.Reader.messages`` is used, so any storage rosbags
reads (MCAP or SQLite, compressed or not) reads the same way. No rclpy import.
"""
from __future__ import annotations

from typing import Any, Collection

__all__ = ['read_by_topic']


def read_by_topic(reader: Any, connections: Collection[Any]
                  ) -> dict[str, list[tuple[int, bytes]]]:
    """Topic -> (log time [ns], CDR bytes) of its messages on ``connections`` (of the open
    ``rosbags.rosbag2.Reader`` ``reader``; none: all of them), in the order
    ``reader.messages(connections=connections)`` gives them; a topic without a message
    is left out.

    Raises:
        rosbags.rosbag2.ReaderError: the bag is broken (as ``Reader.messages``).
    """
    out: dict[str, list[tuple[int, bytes]]] = {}
    lists: dict[int, list[tuple[int, bytes]]] = {}
    for connection, log_time, data in reader.messages(connections=connections or ()):
        messages = lists.get(connection.id)
        if messages is None:
            messages = lists[connection.id] = out.setdefault(connection.topic, [])
        messages.append((log_time, bytes(data)))
    return out
