#!/usr/bin/env python3
"""Run an iterative-learning-control experiment on the simulated slider.

A thin wrapper: the tool is ``ilc_motion.run_experiment`` (``ros2 run ilc_motion
run_experiment``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.run_experiment import main

if __name__ == '__main__':
    sys.exit(main())
