"""Real-driver mode: which inputs a node takes without the graph key's tag (pure
Python, no rclpy). docs/REAL_DRIVER.md is the user's page.

A node given ``graph_key_file`` refuses every input whose ``header.frame_id`` does not
carry the key's tag (:mod:`ilc_motion_common.graph_auth`). A real ros2_control robot
knows nothing of that key: ``joint_state_broadcaster`` publishes ``/joint_states``
with ``header.frame_id`` ''. With ``real_driver`` true a node takes the inputs it
lists as a driver's (``driver_topics`` of :func:`input_guard`, e.g.
``jtc_topics.DRIVER_INPUTS``) untagged; every other input (the reference, the
steering messages) stays guarded. The default (false) keeps every input guarded.

Why by topic, not by publisher: rclpy's message info carries no publisher GID, so a
subscriber cannot tell which publisher sent a message, and a node name is not an
identity (any process can take the name ``joint_state_broadcaster``). The topic is what
a ROS user already chooses (with remapping, ``joint_states:=/arm/joint_states``); who
may publish on it is the network's business (a ROS_DOMAIN_ID of its own, SROS2 or the
robot's own network).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from .graph_auth import KEY_PARAMETER, GraphKey
from .params import ParamSpec

__all__ = ['REAL_DRIVER_SPEC', 'InputGuard', 'input_guard']

#: Declared by every node that reads a driver's topics (off: every input guarded).
REAL_DRIVER_SPEC = ParamSpec(
    'real_driver', False, "take the inputs a ros2_control driver publishes (the node's "
    "driver topics, e.g. joint_states) without the graph key's tag, as a real robot "
    'sends them; every other input stays guarded (false: every input needs the tag; '
    'docs/REAL_DRIVER.md)')


@dataclass(frozen=True)
class InputGuard:
    """Which of a node's inputs must carry the graph key's tag.

    Attributes:
        key: the graph's key (None: nothing is checked, a plain ROS node).
        trusted: the topics (as the node subscribes them) taken without the tag.
    """

    key: GraphKey | None
    trusted: frozenset[str] = frozenset()

    def tagged(self, topic: str) -> bool:
        """True: a message on ``topic`` is refused unless it carries the key's tag."""
        return self.key is not None and topic not in self.trusted

    def describe(self, topics: Iterable[str]) -> str:
        """One line for the node's start-up log: which of ``topics`` are guarded."""
        if self.key is None:
            return (f'{KEY_PARAMETER} is empty: no input is authenticated (any publisher '
                    'in the domain is accepted)')
        topics = list(topics)
        guarded = [t for t in topics if self.tagged(t)]
        open_ = [t for t in topics if not self.tagged(t)]
        text = 'inputs guarded by the graph key: ' + (', '.join(guarded) or 'none')
        if open_:
            text += ('; taken untagged from the real driver (real_driver true): '
                     + ', '.join(open_))
        return text


def input_guard(key: GraphKey | None, real_driver: bool,
                driver_topics: Iterable[str]) -> InputGuard:
    """The guard of a node with ``key``: with ``real_driver`` its ``driver_topics`` are
    taken untagged, without it none.
    """
    return InputGuard(key, frozenset(driver_topics) if real_driver else frozenset())
