"""The frame gate (ilc_motion_common.frame_gate): the graph's own tagged messages pass it
as rclpy serializes them; the foreign flood's (ilc_motion.flood), without a tag, and
bytes that hold no header do not.
"""
import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.serialization import serialize_message  # noqa: E402

from ilc_motion_common import joint_state_cdr  # noqa: E402
from ilc_motion_common.frame_gate import (BARE_TAG, TRIAL_TAGGED, frame_id_of,  # noqa: E402
                                          tag_shaped)
from ilc_motion_common.graph_auth import GraphKey, sample_frame_id  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402
from ilc_motion_common.messages import feedforward_message  # noqa: E402
from ilc_motion_common.reference_msg import reference_to_msg  # noqa: E402

KEY = GraphKey(bytes(range(32)))


def _reference(key):
    r = np.linspace(0.0, 0.1, 20)
    return serialize_message(reference_to_msg(1e-3, r, np.zeros(20), np.zeros(20), key))


def test_the_graphs_tagged_messages_pass_and_the_same_untagged_do_not():
    tagged = [serialize_message(trial_start_msg(3, 7, 100, KEY)),
              serialize_message(feedforward_message(2, np.ones(20), KEY)),
              joint_state_cdr.encode(0, 1_000_000, sample_frame_id(4, KEY.command_tag(
                  4, 1_000_000, 0.5, 9), 9), ['slider_motor'], (), (), [0.5])]
    untagged = [serialize_message(trial_start_msg(3, 7, 100)),
                serialize_message(trial_start_msg(4294967295, 1 << 31)),
                serialize_message(feedforward_message(2, np.ones(20))),
                joint_state_cdr.encode(0, 0, '1', ['slider_motor'], (), (), [1e3])]
    assert all(tag_shaped(data, TRIAL_TAGGED) for data in tagged)
    assert not any(tag_shaped(data, TRIAL_TAGGED) for data in untagged)
    assert tag_shaped(_reference(KEY), BARE_TAG)
    assert not tag_shaped(_reference(None), BARE_TAG)
    assert not tag_shaped(_reference(KEY), TRIAL_TAGGED)   # a reference has no "<k>:"


def test_frame_id_is_read_from_the_bytes_and_junk_is_not_a_header():
    data = serialize_message(trial_start_msg(3, 7, 100, KEY))
    frame_id = frame_id_of(data)
    assert frame_id is not None and frame_id.startswith(b'3:') and len(frame_id) == 18
    assert frame_id_of(b'') is None and frame_id_of(data[:14]) is None
    # a length past the end, or a huge one, is no frame_id
    broken = data[:12] + (10_000).to_bytes(4, 'little') + data[16:]
    assert frame_id_of(broken) is None and not tag_shaped(broken)
    # a tag of the right length but not hex (upper case, a space) is no tag
    assert not TRIAL_TAGGED.fullmatch(b'3:0123456789ABCDEF')
    assert not TRIAL_TAGGED.fullmatch(b'3:0123456789abcde ')
    assert TRIAL_TAGGED.fullmatch(b'3.12:0123456789abcdef')
