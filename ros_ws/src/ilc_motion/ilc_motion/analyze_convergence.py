#!/usr/bin/env python3
r"""Convergence analysis of the ILC design before any trial runs.

    scripts/ros_env.sh python scripts/analyze_convergence.py \\
        [--config scripts/config/default_experiment.yaml] [--lead 0] [--q-cutoff 100] \\
        [--model flexible] [--plot out.png]

Exit code: 0 for a monotonic or asymptotically convergent design, 2 for a flagged
design, 1 for bad arguments or configuration. See ilc_motion.design_analysis
(the orchestrator runs the same analysis in its process before any trial).
"""
from __future__ import annotations

import sys

from ilc_motion.blas_threads import one_blas_thread

one_blas_thread()   # before numpy is imported

from ilc_motion.design_analysis import main  # noqa: E402  (after the BLAS settings)

if __name__ == '__main__':
    sys.exit(main())
