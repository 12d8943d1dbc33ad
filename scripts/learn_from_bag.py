#!/usr/bin/env python3
"""Learn the next feed-forward offline from one trial recorded on any robot with a
JointTrajectoryController (JTC) whose command interface takes an effort feed-forward.

A thin wrapper: the tool is ``ilc_motion.learn_from_bag`` (``ros2 run ilc_motion
learn_from_bag``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.learn_from_bag import main

if __name__ == '__main__':
    sys.exit(main())
