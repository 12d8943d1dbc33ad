"""Node side of :mod:`ilc_motion_common.graph_auth`: the key parameter, the
``trial/start`` message, and refusals logged with the publishers that may have sent
them (rclpy's message info has no publisher GID, so the log lists every publisher
of the topic that is not the expected producer, from the graph API)."""
from __future__ import annotations

import array
from typing import TYPE_CHECKING

from .graph_auth import KEY_PARAMETER, GraphKey, KeyFileError, load_key
from .params import ParameterError, ParamSpec

if TYPE_CHECKING:  # pragma: no cover
    from rclpy.node import Node

#: Declared by every node of the graph (the orchestrator sets it).
KEY_PARAM_SPEC = ParamSpec(
    KEY_PARAMETER, '', 'file holding the graph key that authenticates the steering '
    "messages (written by the orchestrator, mode 0600; '' = accept them from any "
    'publisher, as a plain ROS node does)')


def load_node_key(node: 'Node', path: str) -> GraphKey | None:
    """The node's key (ParameterError for a bad file); logs which mode is in force."""
    try:
        key = load_key(path)
    except KeyFileError as exc:
        raise ParameterError([str(exc)], node.get_fully_qualified_name()) from None
    if key is None:
        node.get_logger().info(f'{KEY_PARAMETER} is empty: steering messages are not '
                               'authenticated (any publisher in the domain is accepted)')
    else:
        node.get_logger().info('steering messages are authenticated with the graph key '
                               f'({path}); others are refused')
    return key


class RefusalLog:
    """Counts and logs refused messages of one topic (ERROR, the first ones at once,
    then throttled), naming the publishers other than ``producer`` on the topic."""

    def __init__(self, node: 'Node', topic: str, producer: str) -> None:
        self._node = node
        self._topic = topic
        self._producer = producer
        self.count = 0

    def suspects(self) -> str:
        """Who may have sent it: every publisher of the topic not named ``producer``,
        and all those named ``producer`` when there is more than one (a node can take
        any name)."""
        infos = self._node.get_publishers_info_by_topic(
            self._node.resolve_topic_name(self._topic))

        def who(i) -> str:
            # rmw_fastrtps learns an endpoint's node from ros_discovery_info, which can
            # lag the endpoint: such a publisher has no node name yet
            name = (i.node_namespace.rstrip('/') + '/' + i.node_name).lstrip('/') \
                or '(node not named yet)'
            return f'{name} (gid {bytes(i.endpoint_gid).hex()})'
        others = [who(i) for i in infos if i.node_name != self._producer]
        named = [who(i) for i in infos if i.node_name == self._producer]
        parts = []
        if others:
            parts.append(f'publishers of {self._topic} other than {self._producer}: '
                         + ', '.join(others))
        if len(named) > 1:
            parts.append(f'{len(named)} publishers named {self._producer} (all but one '
                         'impostors): ' + ', '.join(named))
        return '; '.join(parts) or (f'no publisher of {self._topic} but {self._producer} is '
                                    'in the graph (the sender left already)')

    def refuse(self, what: str) -> None:
        self.count += 1
        text = (f'REFUSED {self._topic} ({what}): not authenticated by the graph key '
                f'({self.count} refused); {self.suspects()}')
        if self.count <= 3:
            self._node.get_logger().error(text)
        else:
            self._node.get_logger().error(text, throttle_duration_sec=1.0)


def trial_start_msg(k: int, seq: int, n_samples: int = 0, key: GraphKey | None = None):
    """``trial/start``: UInt32MultiArray ``data = [k, seq, N]`` (N = 0: unknown),
    ``layout.dim[0].label = "auth=<tag>"`` (label '' without a key)."""
    from std_msgs.msg import MultiArrayDimension, UInt32MultiArray
    msg = UInt32MultiArray()
    label = '' if key is None else f'auth={key.start_tag(k, seq)}'
    msg.layout.dim = [MultiArrayDimension(label=label, size=3, stride=3)]
    msg.data = array.array('I', (int(k), int(seq), int(n_samples)))
    return msg


def read_trial_start(msg, key: GraphKey | None) -> tuple[int, int, int]:
    """(k, seq, N) of a ``trial/start``; ValueError when malformed or, with a key, when
    its tag is wrong."""
    data = list(msg.data)
    if len(data) != 3:
        raise ValueError(f'{len(data)} values, expected [trial, seq, samples]')
    k, seq, n = (int(v) for v in data)
    if key is not None:
        label = msg.layout.dim[0].label if msg.layout.dim else ''
        tag = label[len('auth='):] if label.startswith('auth=') else ''
        if not key.start_ok(tag, k, seq):
            raise ValueError(f'trial {k}, seq {seq}: missing or wrong tag')
    return k, seq, n


def sign_multiarray(msg, key: GraphKey | None):
    """Append the graph key's tag to ``layout.dim[0].label`` (nothing without a key);
    returns ``msg``."""
    if key is not None:
        dim = msg.layout.dim[0]
        dim.label = key.sign_label(dim.label, memoryview(msg.data))
    return msg


def checked_multiarray(msg, key: GraphKey | None):
    """(dims, data) of a Float64MultiArray (:func:`messages.from_multiarray`) with the
    tag removed from dim[0]'s label; None when ``key`` is given and the tag is missing
    or wrong (without a key a tag is left in the label, as an extra field)."""
    from .messages import from_multiarray
    dims, data = from_multiarray(msg)
    if key is None:
        return dims, data
    if not dims:
        return None
    body = key.check_label(dims[0][0], memoryview(msg.data))
    if body is None:
        return None
    dims[0] = (body,) + tuple(dims[0][1:])
    return dims, data
