#!/usr/bin/env python3
"""Write docs/PARAMETERS.md, the parameter reference, from the nodes' ParamSpecs.

A thin wrapper: the tool is ``ilc_motion.param_reference``
(``ros2 run ilc_motion param_reference``); --help gives its arguments and exit codes.
"""
import sys

from ilc_motion.param_reference import main

if __name__ == '__main__':
    sys.exit(main())
