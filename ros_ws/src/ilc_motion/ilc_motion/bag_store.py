"""Opening a trial bag (rosbag2 directory, MCAP storage) without ROS: the rosbags
``Reader`` with the schemas embedded in the bag (the Jazzy typestore as a fallback;
each distinct set of schemas parsed once per process, :func:`bag_typestore`), every
wanted topic's raw CDR messages read in one pass (:class:`Bag`, :func:`open_bag`).
The readers of each topic are in :mod:`ilc_motion.bags`.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Callable, Collection, Iterator, Union

__all__ = ['BagError', 'Bag', 'BagSource', 'open_bag', 'bag_of', 'messages_of', 'topic_counts',
           'bag_typestore', 'jazzy_typestore']


class BagError(ValueError):
    """The bag lacks a topic or its messages break the interface contract."""


def jazzy_typestore() -> Any:
    """The ROS 2 Jazzy typestore of rosbags (the fallback of a bag without schemas)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def bag_typestore(connections: Collection[Any]) -> Any:
    """The typestore of a rosbag2 bag's connections, as AnyReader builds it: every
    type of the embedded schemas (``.msg`` or ``.idl``), each checked against the
    RIHS01 hash the bag stores; the Jazzy typestore when the bag embeds none. The
    recorder writes the same schemas into every trial bag, and parsing them took about
    a third of reading a bag: each distinct set is parsed once.

    Raises:
        BagError: a schema does not give the type hash stored beside it.
    """
    from rosbags.interfaces import MessageDefinitionFormat as Format
    return _schemas_typestore(tuple(sorted(
        {(c.msgtype, c.msgdef.format.name, c.msgdef.data, c.digest or '')
         for c in connections if c.msgdef.format != Format.NONE})))


@functools.lru_cache(maxsize=8)
def _schemas_typestore(schemas: tuple[tuple[str, str, str, str], ...]) -> Any:
    """:func:`bag_typestore` of (msgtype, format name, definition, RIHS01 hash) tuples."""
    from rosbags.interfaces import MessageDefinitionFormat as Format
    from rosbags.typesys import Stores, get_typestore, get_types_from_idl, get_types_from_msg
    if not schemas:
        return jazzy_typestore()
    types: dict[str, Any] = {}
    sep = '=' * 80 + '\n'
    for msgtype, fmt, data, _ in schemas:
        if fmt == Format.MSG.name:
            types.update(get_types_from_msg(data, msgtype))
        elif data.startswith(f'{sep}IDL: '):   # several IDL files, each with a header
            for part in data.split(sep)[1:]:
                types.update(get_types_from_idl(part.split('\n', 1)[1]))
        else:
            types.update(get_types_from_idl(data))
    typestore = get_typestore(Stores.EMPTY)
    typestore.register(types)
    for msgtype, _, _, digest in schemas:
        if digest and (have := typestore.hash_rihs01(msgtype)) != digest:
            raise BagError(f"message type {msgtype!r}: the bag's schema hashes to "
                           f'{have}, the bag says {digest}')
    return typestore


class Bag:
    """A trial bag read in one pass: the raw CDR messages of its topics, in bag order.

    Every ``read_*`` function takes a path or a :class:`Bag`; with a path it opens
    the bag itself. Opening a bag once with :func:`open_bag` and passing the
    :class:`Bag` around saves re-reading the file (``metadata.yaml`` and the MCAP
    index are parsed once, every chunk is read once).

    Attributes:
        path: the bag directory.
        counts: messages per topic, from the bag's index.
        msgtypes: ROS type name per topic, e.g. ``'sensor_msgs/msg/JointState'``.
    """

    def __init__(self, path: Path, counts: dict[str, int], msgtypes: dict[str, str],
                 raw: dict[str, list[tuple[int, bytes]]],
                 deserialize: Callable[[bytes, str], Any]) -> None:
        self.path = path
        self.counts = counts
        self.msgtypes = msgtypes
        self._raw = raw
        self._deserialize = deserialize

    def raw(self, topic: str) -> list[tuple[int, bytes]]:
        """(receive time [ns], serialized CDR bytes) of ``topic``, in bag order."""
        return self._raw.get(topic, [])

    def deserialize(self, data: bytes, topic: str) -> Any:
        """One message of ``topic`` deserialized (the bag's embedded schema)."""
        return self._deserialize(data, self.msgtypes[topic])

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(receive time [ns], deserialized message) of ``topic``, in bag order."""
        for timestamp, data in self.raw(topic):
            yield timestamp, self.deserialize(data, topic)


BagSource = Union[Path, str, Bag]


def open_bag(path: Path | str, topics: Collection[str] | None = None) -> Bag:
    """Read the messages of ``topics`` (default: every topic) of a bag in one pass.

    Raises:
        BagError: the embedded schemas do not match their stored hashes.
        rosbags.rosbag2.ReaderError: the bag is unreadable (metadata, storage file).
    """
    from rosbags.rosbag2 import Reader
    from rosbags.serde import SerdeError

    from .mcap_read import read_by_topic
    path = Path(path)
    with Reader(path) as reader:
        try:
            typestore = bag_typestore(reader.connections)
        except BagError as exc:
            raise BagError(f'{path}: {exc}') from None

        def deserialize(data: bytes, msgtype: str) -> Any:
            try:
                return typestore.deserialize_cdr(data, msgtype)
            except SerdeError as err:
                raise BagError(f'{path}: {msgtype}: {err}') from None

        counts: dict[str, int] = {}
        msgtypes: dict[str, str] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            msgtypes[c.topic] = c.msgtype
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        # reader.messages' messages of each topic, in its order (mcap_read)
        raw = read_by_topic(reader, wanted) if wanted else {}
        return Bag(path, counts, msgtypes, raw, deserialize)


def bag_of(source: BagSource, *topics: str) -> Bag:
    """``source`` itself, or the bag at that path with ``topics`` read."""
    return source if isinstance(source, Bag) else open_bag(source, topics)


def messages_of(source: BagSource, topic: str) -> Iterator[tuple[int, Any]]:
    """(receive time [ns], deserialized message) of ``topic``, in bag order."""
    yield from bag_of(source, topic).messages(topic)


def topic_counts(source: BagSource) -> dict[str, int]:
    """Messages per topic, from the bag's index."""
    return dict((source if isinstance(source, Bag) else open_bag(source, ())).counts)
