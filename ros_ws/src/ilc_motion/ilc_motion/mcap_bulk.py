"""Write a batch of messages to an open rosbags ``Writer``, all or none of them.

:class:`BulkWriter` checks that every message of a batch goes to one of the writer's
own connections before it writes any, then writes them in their order through the
public ``rosbags.rosbag2.Writer.write`` (MCAP storage here: rosbags' own records,
chunks, index and metadata.yaml, read by rosbags' ``AnyReader``, ``ros2 bag`` and the
``mcap`` library alike). No rclpy import.
"""
from __future__ import annotations

from typing import Any, Sequence

from rosbags.rosbag2 import WriterError

__all__ = ['BulkWriter']


class BulkWriter:
    """Writes batches of messages to an open ``rosbags.rosbag2.Writer``.

    Args:
        writer: an open Writer; its connections are added before :meth:`write`.
    """

    def __init__(self, writer: Any) -> None:
        self._writer = writer

    def write(self, messages: Sequence[tuple[Any, int, bytes]]) -> None:
        """Write ``messages``: (connection, timestamp [ns], CDR bytes), in that order.

        Raises:
            rosbags.rosbag2.WriterError: the bag is closed, or a connection is not one
                of its own (nothing is written then).
        """
        writer = self._writer
        own = {id(c) for c in writer.connections}
        for connection, _, _ in messages:
            if id(connection) not in own:
                raise WriterError(f'Tried to write to unknown connection {connection!r}.')
        write = writer.write
        for connection, stamp_ns, data in messages:
            write(connection, stamp_ns, data)
