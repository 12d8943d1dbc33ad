#!/usr/bin/env python3
"""Markdown + PNG report of a run folder, from its trial bags only.

A thin wrapper: the tool is ``ilc_motion.build_report`` (``ros2 run ilc_motion
build_report``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.build_report import main

if __name__ == '__main__':
    sys.exit(main())
