"""When the graph is ready for trial 0: the reference received (and accepted), the first
feed-forward received, and every endpoint the lockstep loop needs matched with the
nodes that must hold it (the plant, the controller, the learner, the recorder).
"""
from __future__ import annotations

import time
from typing import Any, Callable

from ilc_motion_common import topics

from .errors import ExperimentError
from .experiment import ExperimentConfig
from .launcher import wait_until

#: (topic, 'pub'|'sub', nodes) the loop needs before trial 0, out of process.
_LOOP_ENDPOINTS: tuple[tuple[str, str, frozenset[str]], ...] = (
    (topics.TRIAL_START, 'sub', frozenset({'slider_sim', 'pd_controller'})),
    (topics.SLIDER_STATE, 'pub', frozenset({'slider_sim'})),
    (topics.SLIDER_STATE, 'sub', frozenset({'pd_controller'})),
    (topics.SLIDER_COMMAND, 'pub', frozenset({'pd_controller'})),
    (topics.SLIDER_COMMAND, 'sub', frozenset({'slider_sim'})),
    (topics.TRIAL_DATA, 'sub', frozenset({'ilc_learner'})),
)


def needed_endpoints(composed: bool, recorder_name: str | None
                     ) -> list[tuple[str, str, set[str]]]:
    """(topic, kind, nodes) to be matched before trial 0: the loop's endpoints (those
    a composed process holds in-process left out) and, with a recorder named
    ``recorder_name``, its subscriptions (or the batched samples' topic).
    """
    from .composed import batched_topics, in_process_endpoints, recorder_source
    in_process = in_process_endpoints(composed)
    needs = [(topic, kind, {n for n in nodes if (n, topic, kind) not in in_process})
             for topic, kind, nodes in _LOOP_ENDPOINTS]
    if recorder_name is not None:
        recorder = {recorder_name}
        batched = batched_topics(composed)
        needs += [(topic, 'sub', recorder)
                  for topic in (topics.SLIDER_STATE, topics.SLIDER_COMMAND)
                  if topic not in batched]
        if batched:
            needs += [(topics.RECORDED_SAMPLES, 'pub', {recorder_source()}),
                      (topics.RECORDED_SAMPLES, 'sub', recorder)]
    return needs


def wait_graph_ready(config: ExperimentConfig, control: Any, recorder: Any,
                     check_nodes: Callable[[], None], log_tails: Callable[[], str]) -> int:
    """Wait (``config.ready_timeout_s`` in all) for the reference, the first feed-forward
    and the matched endpoints, ``check_nodes()`` raising for a node that died; returns
    the first trial index (the first feed-forward tag). ExperimentError names what is
    missing, with the nodes' log tails (``log_tails()``).
    """
    timeout = config.ready_timeout_s
    deadline = time.monotonic() + timeout

    def remaining() -> float:
        return max(0.1, deadline - time.monotonic())

    def stage(what: str, predicate: Callable[[], bool]) -> None:
        if not control.wait_for(predicate, remaining(), check=check_nodes):
            raise ExperimentError(f'graph not ready after {timeout:.0f} s: {what}\n'
                                  + log_tails())

    stage('no reference received from trajectory_server',
          lambda: control.reference is not None or control.reference_error is not None)
    if control.reference_error:
        raise ExperimentError(f'reference rejected: {control.reference_error}')
    stage('no feed-forward received from ilc_learner', lambda: bool(control.feedforward_tags))
    first = min(control.feedforward_tags)
    needs = needed_endpoints(config.composed,
                             None if recorder is None else recorder.get_name())

    def matched() -> bool:
        return all(nodes <= control.node_names_on(topic, kind) for topic, kind, nodes in needs)

    def count_matched() -> bool:
        # Our own publisher is matched with the plant and the controller (+ recorder).
        want = 2 + (1 if recorder is not None else 0)
        return control.start_pub.get_subscription_count() >= want

    def ready() -> bool:
        check_nodes()
        return matched() and count_matched()

    try:
        wait_until(ready, remaining(), poll_s=0.02, what='plant and controller topics matched')
    except TimeoutError as exc:
        missing = [f'{kind} {topic}: {sorted(nodes - control.node_names_on(topic, kind))}'
                   for topic, kind, nodes in needs
                   if not nodes <= control.node_names_on(topic, kind)]
        if not missing:   # on the graph, yet not matched with our trial/start writer
            missing = ['a reader of trial/start that matches ours: the nodes are on the '
                       'graph but do not match this process (a DDS partition or QoS '
                       'mismatch)']
        hint = (f' (dds_partition {config.dds_partition}: every node, and this process '
                "from its first ROS context on, must load the run's dds_partition.xml)"
                if config.dds_partition else '')
        raise ExperimentError(f'{exc}; missing {missing}{hint}\n' + log_tails()) from None
    return first
