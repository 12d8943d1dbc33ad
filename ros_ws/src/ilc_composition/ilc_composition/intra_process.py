"""Intra-process delivery: the hosted nodes hand each other their samples without DDS.

In ``lockstep_host`` the plant's states go to the controller and the controller's
commands to the plant once per sample. Over DDS each hop, even inside one process,
is a write, a listener event and an executor callback: about half of a
composed step (benchmarks/README.md). As rclcpp's intra-process communication does
for C++ components, the host instead calls the receiving node's handler with the
very bytes that were published:

- a hosted node's stream publisher is wrapped (:meth:`IntraProcessQueue.publisher`):
  it still publishes every sample on its topic, for every other node (``ros2 topic
  echo``, Foxglove; the record tap keeps it too), and also queues ``(handler, bytes)``
  here;
- the receiving node has no DDS subscription to that topic (the nodes'
  ``stream_in_process``), so nothing is delivered twice;
- the queue is drained on the executor's thread, in one executor task of at most
  :data:`DRAIN_LIMIT` deliveries: a handler that publishes the answer only queues it
  (no recursion), and the executor's other events (a trial start, a timer, Ctrl-C)
  are served between two drains.

What this changes: a state or command another process publishes on ``slider/state`` /
``slider/command`` no longer reaches the hosted nodes (it did over DDS). A post may
come from another thread (slider_sim's wall-clock loop): the queue is thread-safe.
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Any, Callable

__all__ = ['DRAIN_LIMIT', 'Handler', 'IntraProcessPublisher', 'IntraProcessQueue']

#: The most deliveries one executor task runs before it yields to the executor's other
#: events (a few ms of a composed lockstep trial).
DRAIN_LIMIT = 64

#: A receiving node's handler of one serialized message (the DDS callback's signature).
Handler = Callable[[bytes], None]


class IntraProcessQueue:
    """Deliveries waiting for the executor's thread, drained in executor tasks.

    Args:
        executor: the hosting process's executor (its ``create_task`` runs a callable
            in a coming ``spin_once``; thread-safe in rclpy's executors).
        drain_limit: the most deliveries one task runs.
    """

    def __init__(self, executor: Any, drain_limit: int = DRAIN_LIMIT) -> None:
        if drain_limit < 1:
            raise ValueError(f'drain_limit must be at least 1, got {drain_limit}')
        self._create_task = executor.create_task
        self._limit = drain_limit
        self._pending: deque[tuple[Handler, bytes]] = deque()
        self._lock = threading.Lock()     # _pending's emptiness and _scheduled together
        self._scheduled = False           # a drain task is queued or running
        self.delivered = 0                # handler calls so far

    def publisher(self, publisher: Any, handler: Handler) -> IntraProcessPublisher:
        """``publisher`` (raw bytes only), wrapped so that each sample it publishes is
        also handed to ``handler`` on the executor's thread.
        """
        return IntraProcessPublisher(publisher, self, handler)

    def post(self, handler: Handler, data: bytes) -> None:
        """Queue ``handler(data)``; schedule a drain unless one is queued or running."""
        with self._lock:
            self._pending.append((handler, data))
            if self._scheduled:
                return
            self._scheduled = True
        self._create_task(self._drain)

    def _drain(self) -> None:
        """Run up to ``drain_limit`` deliveries (new ones posted meanwhile included); if
        more wait, schedule the next drain behind the executor's other events. A handler's
        exception propagates (as from a subscription callback) after the rest is rescheduled.
        """
        pending = self._pending
        try:
            for _ in range(self._limit):
                try:
                    handler, data = pending.popleft()
                except IndexError:
                    break
                self.delivered += 1
                handler(data)
        finally:
            with self._lock:
                again = bool(pending)
                self._scheduled = again
            if again:
                self._create_task(self._drain)


class IntraProcessPublisher:
    """A raw publisher that also hands every sample to a node in this process.

    Only ``publish(bytes)`` is wrapped; every other attribute is the publisher's.
    """

    __slots__ = ('_publisher', '_post', '_handler')

    def __init__(self, publisher: Any, queue: IntraProcessQueue, handler: Handler) -> None:
        self._publisher = publisher
        self._post = queue.post
        self._handler = handler

    def publish(self, data: bytes) -> None:
        """Publish the CDR bytes ``data`` on the topic, then queue them for the handler."""
        if not isinstance(data, bytes):
            raise TypeError(f'an intra-process publisher publishes serialized bytes, not '
                            f'{type(data).__name__}')
        self._publisher.publish(data)
        self._post(self._handler, data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._publisher, name)
