"""ilc_composition.intra_process: the composed host's in-process deliveries (no ROS)."""
from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

from ilc_composition.intra_process import IntraProcessQueue


class TaskExecutor:
    """``create_task`` as an executor has it: the callable runs in a later spin."""

    def __init__(self) -> None:
        self.tasks: list = []

    def create_task(self, fn) -> None:
        self.tasks.append(fn)

    def spin_once(self) -> None:
        self.tasks.pop(0)()

    def spin_all(self, limit: int = 10_000) -> int:
        """Run tasks until none is left; returns how many ran."""
        ran = 0
        while self.tasks:
            assert ran < limit, 'the queue keeps scheduling itself'
            self.spin_once()
            ran += 1
        return ran


class RawPublisher:
    def __init__(self) -> None:
        self.sent: list[bytes] = []
        self.topic_name = '/slider/state'

    def publish(self, data: bytes) -> None:
        self.sent.append(data)


def test_a_lockstep_ping_pong_runs_in_drains_without_recursion() -> None:
    """Plant and controller answer each other through the queue: every message is
    delivered once, in order, on the executor (no handler runs inside another's
    publish), in drains of at most ``drain_limit`` deliveries.
    """
    executor = TaskExecutor()
    queue = IntraProcessQueue(executor, drain_limit=8)
    depth = {'now': 0, 'max': 0}
    log: list[tuple[str, int]] = []
    to_controller, to_plant = RawPublisher(), RawPublisher()    # the DDS publishers
    pubs = {}

    def handler(name: str, answer: str):
        def on_message(data: bytes) -> None:
            depth['now'] += 1
            depth['max'] = max(depth['max'], depth['now'])
            n = int(data)
            log.append((name, n))
            if n < 99:
                pubs[answer].publish(b'%d' % (n + 1))
            depth['now'] -= 1
        return on_message

    pubs['state'] = queue.publisher(to_controller, handler('controller', 'command'))
    pubs['command'] = queue.publisher(to_plant, handler('plant', 'state'))
    pubs['state'].publish(b'0')
    assert executor.tasks and not log                 # nothing runs inside publish
    drains = executor.spin_all()
    assert [n for _, n in log] == list(range(100))
    assert [name for name, _ in log] == ['controller', 'plant'] * 50
    assert depth['max'] == 1
    assert drains == 13 and queue.delivered == 100    # ceil(100 / 8)
    # every sample was published on its topic too, before it was handed over
    assert to_controller.sent == [b'%d' % n for n in range(0, 100, 2)]
    assert to_plant.sent == [b'%d' % n for n in range(1, 100, 2)]


def test_other_events_run_between_two_drains() -> None:
    """A long burst yields to the executor: a task queued during a drain runs before
    the burst's next drain.
    """
    executor = TaskExecutor()
    queue = IntraProcessQueue(executor, drain_limit=4)
    order: list[str] = []
    for i in range(10):
        queue.post(lambda data: order.append(data.decode()), b'%d' % i)
    executor.create_task(lambda: order.append('timer'))
    executor.spin_all()
    assert order == ['0', '1', '2', '3', 'timer', '4', '5', '6', '7', '8', '9']


def test_a_failing_handler_raises_and_the_rest_is_still_delivered() -> None:
    executor = TaskExecutor()
    queue = IntraProcessQueue(executor)
    got: list[bytes] = []

    def handler(data: bytes) -> None:
        if data == b'bad':
            raise ValueError('bad sample')
        got.append(data)

    for data in (b'a', b'bad', b'b'):
        queue.post(handler, data)
    with pytest.raises(ValueError, match='bad sample'):
        executor.spin_once()
    assert got == [b'a'] and len(executor.tasks) == 1
    executor.spin_all()
    assert got == [b'a', b'b']
    queue.post(handler, b'c')                   # a new drain is scheduled again
    executor.spin_all()
    assert got == [b'a', b'b', b'c']


def test_posts_from_other_threads_are_each_delivered_once() -> None:
    """slider_sim's wall-clock loop publishes from its own thread: posts racing with a
    running drain are neither lost nor delivered twice.
    """
    tasks: list = []
    ready = threading.Condition()

    def create_task(fn) -> None:
        with ready:
            tasks.append(fn)
            ready.notify()

    queue = IntraProcessQueue(SimpleNamespace(create_task=create_task), drain_limit=3)
    got: list[bytes] = []
    total = 4 * 2000
    posters = [threading.Thread(target=lambda t=t: [queue.post(got.append, b'%d-%d' % (t, i))
                                                    for i in range(2000)])
               for t in range(4)]
    for thread in posters:
        thread.start()
    while len(got) < total:
        with ready:
            if not ready.wait_for(lambda: tasks, timeout=10.0):
                break
            task = tasks.pop(0)
        task()
    for thread in posters:
        thread.join()
    assert len(got) == total and len(set(got)) == total
    assert not tasks


def test_the_publisher_wrapper_takes_bytes_only_and_keeps_the_rest() -> None:
    queue = IntraProcessQueue(TaskExecutor())
    inner = RawPublisher()
    publisher = queue.publisher(inner, lambda data: None)
    assert publisher.topic_name == '/slider/state'
    with pytest.raises(TypeError, match='serialized bytes'):
        publisher.publish('not bytes')
    assert inner.sent == []
    with pytest.raises(ValueError, match='at least 1'):
        IntraProcessQueue(TaskExecutor(), drain_limit=0)
