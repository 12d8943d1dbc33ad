#!/usr/bin/env python3
"""Compare learning laws offline: N ILC iterations of each law on a model, no ROS graph.

A thin wrapper: the tool is ``ilc_motion.simulate_laws`` (``ros2 run ilc_motion
simulate_laws``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.simulate_laws import main

if __name__ == '__main__':
    sys.exit(main())
