#!/usr/bin/env python3
"""Robustness study of the learning laws over perturbed plant models.

A thin wrapper: the tool is ``ilc_motion.robustness_study`` (``ros2 run ilc_motion
robustness_study``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.robustness_study import main

if __name__ == '__main__':
    sys.exit(main())
