#!/usr/bin/env python3
"""Estimate the closed loop's frequency response from two trial bags.

A thin wrapper: the tool is ``ilc_motion.estimate_frequency_response`` (``ros2 run
ilc_motion estimate_frequency_response``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.estimate_frequency_response import main

if __name__ == '__main__':
    sys.exit(main())
