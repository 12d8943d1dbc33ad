#!/usr/bin/env python3
"""Convergence analysis of the ILC design before any trial runs.

A thin wrapper: the tool is ``ilc_motion.analyze_convergence`` (``ros2 run ilc_motion
analyze_convergence``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.analyze_convergence import main

if __name__ == '__main__':
    sys.exit(main())
