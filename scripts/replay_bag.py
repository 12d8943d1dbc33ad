#!/usr/bin/env python3
"""Replay ilc-motion trial bags onto live ROS 2 topics (for Foxglove / PlotJuggler).

A thin wrapper: the tool is ``ilc_motion.replay_bag`` (``ros2 run ilc_motion replay_bag``);
--help gives its arguments and exit codes.
"""
import sys

from ilc_motion.replay_bag import main

if __name__ == '__main__':
    sys.exit(main())
