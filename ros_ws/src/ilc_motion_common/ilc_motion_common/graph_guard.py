"""Node side of :mod:`ilc_motion_common.graph_auth`: the key parameter, the
``trial/start`` message (rclpy), and refusals logged with the publishers that may have sent
them (rclpy's message info has no publisher GID, so the log lists every publisher
of the topic that is not the expected producer, from the graph API).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Sequence

from .array_codec import PHASE_PD, TrialStart
from .array_codec import trial_start_msg as build_start

from .frame_gate import TRIAL_TAGGED, tag_shaped
from .graph_auth import KEY_PARAMETER, GraphKey, KeyFileError, load_key
from .params import ParameterError, ParamSpec
from .throttle import Throttle

if TYPE_CHECKING:  # pragma: no cover
    from rclpy.node import Node

    from .reference_msg import ReferenceArrays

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
    """Counts and logs refused messages of one topic (ERROR: the first three at once,
    then one a second), naming the publishers other than ``producer`` on the topic
    (every publisher for ``producer`` ''). A refusal that is not logged costs a count
    and a clock read: the publishers are looked up, and the logger called, only for a
    line that is logged (:class:`ilc_motion_common.throttle.Throttle`), so a flood of
    foreign messages costs the node little more than taking them.
    """

    def __init__(self, node: 'Node', topic: str, producer: str) -> None:
        self._node = node
        self._topic = topic
        self._producer = producer
        self._throttle = Throttle(period_s=1.0, burst=3)
        self.count = 0

    def suspects(self) -> str:
        """Who may have sent it: every publisher of the topic not named ``producer``,
        and all those named ``producer`` when there is more than one (a node can take
        any name).
        """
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
            parts.append(f'publishers of {self._topic}'
                         + (f' other than {self._producer}' if self._producer else '')
                         + ': ' + ', '.join(others))
        if len(named) > 1:
            parts.append(f'{len(named)} publishers named {self._producer} (all but one '
                         'impostors): ' + ', '.join(named))
        return '; '.join(parts) or (f'no publisher of {self._topic} but {self._producer} is '
                                    'in the graph (the sender left already)')

    def refuse(self, what: str, count: int = 1) -> None:
        """Count ``count`` refused messages (``what`` says which) and log them."""
        self.count += count
        if not self._throttle.due():
            return
        self._node.get_logger().error(
            f'REFUSED {self._topic} ({what}): not authenticated by the graph key '
            f'({self.count} refused); {self.suspects()}')


def gated_subscription(node: 'Node', msg_type: Any, topic: str, callback: Callable[[Any], None],
                       qos_profile: Any, key: GraphKey | None,
                       refuse: Callable[[str], None], shape: Any = TRIAL_TAGGED) -> Any:
    """A subscription of ``node`` to a steering topic, its messages through the frame gate
    (:mod:`ilc_motion_common.frame_gate`) when the graph has a ``key``: taken serialized,
    one whose frame_id does not have the tag's ``shape`` goes to ``refuse`` (e.g.
    :meth:`RefusalLog.refuse`) undeserialized; the others are deserialized and handed to
    ``callback``, which still checks the tag. Without a key: a plain subscription.
    """
    if key is None:
        return node.create_subscription(msg_type, topic, callback, qos_profile)
    from rclpy.serialization import deserialize_message

    def on_data(data: bytes) -> None:
        if tag_shaped(data, shape):
            callback(deserialize_message(data, msg_type))
        else:
            refuse('no tag-shaped frame_id')
    return node.create_subscription(msg_type, topic, on_data, qos_profile, raw=True)


def received_reference(node: 'Node', msg: Any, key: GraphKey | None,
                       joint_names: Sequence[str] | None, refused: RefusalLog
                       ) -> 'ReferenceArrays | None':
    """A reference message as ``node`` takes it (:func:`reference_msg.reference_from_msg`
    with its key and joints): None when it is refused (an untagged or forged one through
    ``refused``, naming the publishers; a malformed one, or one of other joints, logged as
    an error).
    """
    from .reference_msg import ReferenceAuthError, ReferenceMessageError, reference_from_msg
    try:
        return reference_from_msg(msg, key, joint_names)
    except ReferenceAuthError as exc:
        refused.refuse(str(exc))
    except ReferenceMessageError as exc:
        node.get_logger().error(f'reference rejected: {exc}')
    return None


def trial_start_msg(k: int, seq: int, n_samples: int = 0, key: GraphKey | None = None,
                    phase: int = PHASE_PD):
    """``trial/start`` (ilc_interfaces/TrialStart) k, seq, N (0: unknown), phase, tagged
    with ``key`` in ``header.frame_id``.
    """
    from .messages import RCLPY
    return build_start(RCLPY, TrialStart(int(k), int(seq), int(n_samples), int(phase)), key)
