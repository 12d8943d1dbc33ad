"""The reference message (ilc_motion_common.reference_msg) with n joints: round trip,
the one-joint message and tag unchanged, refusals naming what is wrong.
"""
import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion_common.graph_auth import GraphKey  # noqa: E402
from ilc_motion_common.reference_msg import (ReferenceArrays, ReferenceAuthError,  # noqa: E402
                                             ReferenceMessageError, reference_from_msg,
                                             reference_to_msg)

KEY = GraphKey(bytes(range(32)))
DT = 1e-3
NAMES = ['gantry_x', 'gantry_y']


def _two(n: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * DT
    r = np.vstack([np.sin(t), 0.5 * np.cos(3 * t)])
    return r, np.vstack([np.cos(t), -1.5 * np.sin(3 * t)]), np.vstack([-np.sin(t),
                                                                        -4.5 * np.cos(3 * t)])


def test_two_joints_round_trip_with_tag():
    r, rd, rdd = _two()
    msg = reference_to_msg(DT, r, rd, rdd, KEY, NAMES)
    assert list(msg.joint_names) == NAMES and len(msg.points) == 50
    assert list(msg.points[7].positions) == [r[0, 7], r[1, 7]]
    ref = reference_from_msg(msg, KEY, NAMES)
    assert isinstance(ref, ReferenceArrays)
    assert ref.joint_names == tuple(NAMES) and ref.n_joints == 2 and ref.n == 50
    assert ref.position.shape == ref.velocity.shape == ref.acceleration.shape == (2, 50)
    np.testing.assert_array_equal(ref.position, r)
    np.testing.assert_array_equal(ref.velocity, rd)
    np.testing.assert_array_equal(ref.acceleration, rdd)
    assert ref.dt == DT and ref.dt_ns == 1_000_000
    assert reference_from_msg(msg, None, None).joint_names == tuple(NAMES)   # any names
    # the tag covers every joint's values
    msg.points[20].accelerations[1] += 1e-9
    with pytest.raises(ReferenceAuthError):
        reference_from_msg(msg, KEY, NAMES)


def test_one_joint_message_and_tag_are_the_old_ones():
    """For one joint the message is byte-identical to the single-axis format (1 value
    per field, joint 'slider') and the tag is dt's and the three N-arrays' bytes.
    """
    r, rd, rdd = _two()
    flat = reference_to_msg(DT, r[0], rd[0], rdd[0], KEY)
    rows = reference_to_msg(DT, r[:1], rd[:1], rdd[:1], KEY, ['slider'])
    assert flat == rows     # every field (the CDR bytes' padding is not deterministic)
    assert list(flat.joint_names) == ['slider'] and list(flat.points[3].positions) == [r[0, 3]]
    assert flat.header.frame_id == KEY.reference_tag(
        1_000_000, (r[0].tobytes(), rd[0].tobytes(), rdd[0].tobytes()))
    ref = reference_from_msg(flat, KEY)
    assert ref.position.shape == (1, 50) and ref.joint_names == ('slider',)


def test_wrong_joint_names_are_refused_naming_both_lists():
    r, rd, rdd = _two()
    msg = reference_to_msg(DT, r, rd, rdd, None, NAMES)
    with pytest.raises(ReferenceMessageError,
                       match=r"joint_names must be \['gantry_y', 'gantry_x'\].*got "
                             r"\['gantry_x', 'gantry_y'\]"):
        reference_from_msg(msg, None, ['gantry_y', 'gantry_x'])
    with pytest.raises(ReferenceMessageError, match=r"must be \['slider'\]"):
        reference_from_msg(msg)                        # the default: one joint 'slider'
    msg.joint_names = ['x', 'x']
    with pytest.raises(ReferenceMessageError, match='named twice'):
        reference_from_msg(msg, None, None)


def test_with_a_key_a_foreign_reference_is_refused_as_not_ours_whatever_it_holds():
    """An untagged reference of other joints (or malformed) from a foreign node is an
    authentication refusal (the node logs it naming the publishers and goes on), not a
    content error of the graph's own reference (which ended an experiment).
    """
    r, rd, rdd = _two()
    foreign = reference_to_msg(DT, r[:1], rd[:1], rdd[:1], None, ['slider'])
    with pytest.raises(ReferenceAuthError, match='missing or wrong graph-key tag'):
        reference_from_msg(foreign, KEY, NAMES)
    foreign.points[3].positions = []
    with pytest.raises(ReferenceAuthError, match=r'not verifiable \(point 3'):
        reference_from_msg(foreign, KEY, NAMES)
    # the graph's own (tagged) reference of other joints still names both lists
    ours = reference_to_msg(DT, r, rd, rdd, KEY, NAMES)
    with pytest.raises(ReferenceMessageError, match=r"joint_names must be \['slider'\]") as info:
        reference_from_msg(ours, KEY, ['slider'])
    assert not isinstance(info.value, ReferenceAuthError)


def test_a_point_with_one_value_for_two_joints_is_refused():
    r, rd, rdd = _two()
    msg = reference_to_msg(DT, r, rd, rdd, None, NAMES)
    msg.points[9].velocities = [0.0]
    with pytest.raises(ReferenceMessageError,
                       match=r"point 9: needs exactly 2 positions, 2 velocities and 2 "
                             r"accelerations \(one per joint of \['gantry_x', 'gantry_y'\]\), "
                             r'got 2 / 1 / 2'):
        reference_from_msg(msg, None, NAMES)


def test_non_finite_value_names_point_and_joint():
    r, rd, rdd = _two()
    r[1, 12] = np.nan
    r[0, 30] = np.inf
    msg = reference_to_msg(DT, r, rd, rdd, None, NAMES)
    with pytest.raises(ReferenceMessageError,
                       match=r"position of point 12 \(joint 'gantry_y'\) is nan"):
        reference_from_msg(msg, None, NAMES)


def test_building_refuses_mismatched_arrays_and_names():
    r, rd, rdd = _two()
    with pytest.raises(ReferenceMessageError, match='2 joints need their joint_names'):
        reference_to_msg(DT, r, rd, rdd)
    with pytest.raises(ReferenceMessageError, match=r"joint_names \['x'\] for 2 joint"):
        reference_to_msg(DT, r, rd, rdd, None, ['x'])
    with pytest.raises(ReferenceMessageError, match='shapes differ'):
        reference_to_msg(DT, r, rd[:1], rdd, None, NAMES)
    with pytest.raises(ReferenceMessageError, match=r'\(n_joints, N\)'):
        reference_to_msg(DT, r[None], rd, rdd, None, NAMES)
