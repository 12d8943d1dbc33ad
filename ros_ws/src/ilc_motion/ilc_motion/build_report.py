#!/usr/bin/env python3
"""Markdown + PNG report of a run folder, from its trial bags only.

    scripts/ros_env.sh python scripts/build_report.py RUN_DIR [--out RUN_DIR/report]

Exit code 0: report written; 1: no folder, no bags, or no readable bag; 2 bad
arguments; 130 interrupted (``--help`` gives the inputs and outputs).
See ros_ws/src/ilc_motion/ilc_motion/report.py.
"""
from __future__ import annotations

import sys

from ilc_motion.blas_threads import one_blas_thread

one_blas_thread()   # before numpy is imported; the report's workers inherit it

from ilc_motion.report import main  # noqa: E402

if __name__ == '__main__':
    sys.exit(main())
