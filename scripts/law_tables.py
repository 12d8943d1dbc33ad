#!/usr/bin/env python3
"""The tables of the MIMO and the constrained laws (docs/LAWS_MIMO_CONSTRAINED.md), offline.

A thin wrapper: the tool is ``ilc_motion.law_tables`` (``ros2 run ilc_motion law_tables``);
--help gives its arguments and exit codes.
"""
import sys

from ilc_motion.law_tables import main

if __name__ == '__main__':
    sys.exit(main())
