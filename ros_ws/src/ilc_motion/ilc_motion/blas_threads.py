"""One BLAS thread per process, unless the user chose a count (no numpy import).

Why: numpy's OpenBLAS runs a pool of one thread per core, whose threads spin after each
parallel call. The orchestrator runs the design check while three node processes
start on the same cores; on 2 cores one BLAS thread made the check about 3x faster
and the start shorter (figures in the commit that set it). The
matrices here are small (the design check's are a few hundred square); one thread per
process is the better default. Must run before numpy is imported; node processes
inherit it (:func:`ilc_motion.launcher.ros_environment` passes the environment on).
"""
from __future__ import annotations

import os

#: The thread-count variables of the BLAS builds numpy may use (OpenBLAS, OpenMP, MKL).
BLAS_THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def one_blas_thread() -> None:
    """Set each of :data:`BLAS_THREAD_VARIABLES` to 1 where it is unset or empty."""
    for name in BLAS_THREAD_VARIABLES:
        if not os.environ.get(name):
            os.environ[name] = '1'
