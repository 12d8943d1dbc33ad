"""Issue 23 item 4: a foreign robot's jittered bags (stamps ±0.2 ms, 1 % of samples
dropped, one 50 ms gap per trial; ros_ws/src/ilc_motion/test/foreign_robot.py, its own simulator and
gains) iterate replay → record → learn through scripts/learn_from_bag.py for 10
iterations without a hand edit and reach at most 2× what the same robot reaches from
jitter-free bags.
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip('rclpy')      # the bag writer (ilc_motion.bag_writer) imports rclpy
pytest.importorskip('rosbags')

from foreign_robot import JITTERED, ForeignRobot, offline_loop  # noqa: E402


def test_jittered_bags_reach_twice_the_clean_floor(tmp_path: Path) -> None:
    clean = offline_loop(ForeignRobot(), tmp_path / 'clean')
    jittered = offline_loop(ForeignRobot(**JITTERED), tmp_path / 'jittered')
    assert len(clean) == len(jittered) == 11
    assert min(clean[1:]) < 0.01 * clean[0], clean            # learning works at all
    assert min(jittered[1:]) <= 2.0 * min(clean[1:]), (clean, jittered)
