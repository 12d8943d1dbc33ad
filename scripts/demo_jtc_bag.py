#!/usr/bin/env python3
"""Write the bag a robot with a joint_trajectory_controller would record (simulated).

A thin wrapper: the tool is ``ilc_motion.demo_jtc_bag``
(``ros2 run ilc_motion demo_jtc_bag``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.demo_jtc_bag import main

if __name__ == '__main__':
    sys.exit(main())
