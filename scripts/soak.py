#!/usr/bin/env python3
"""Soak test: many default trials in one experiment; nothing lost, no node grows.

A thin wrapper: the tool is ``ilc_motion.soak`` (``ros2 run ilc_motion soak``); --help gives
its arguments and exit codes.
"""
import sys

from ilc_motion.soak import main

if __name__ == '__main__':
    sys.exit(main())
