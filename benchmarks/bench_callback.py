"""Benchmark 2b (``make bench``): pd_controller's state callback alone, in one process
without transport, fed serialized JointState messages directly: µs per sample.
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from ilc_motion.launcher import (
    ros_environment,
)

#: The benchmarks' entry point: the child processes run it with ``--role``.
RUNNER = Path(__file__).resolve().with_name('run_benchmarks.py')


# -- 2b. pd_controller's state callback ------------------------------------------------------

def callback_role(duration_s: float) -> None:
    """Child process: time ``PDControllerNode._on_state`` on prepared messages; prints
    ``callback_us <PD/ILC best> <LFFC>`` [µs per sample].
    """
    import numpy as np
    import rclpy
    from ilc_controller.pd_controller_node import PDControllerNode
    from ilc_motion.experiment import trial_phase
    from ilc_motion_common.graph_guard import trial_start_msg
    from ilc_motion_common.messages import feedforward_message
    from ilc_motion_common.reference_msg import reference_to_msg
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from trajectory_server.profiles import printer_profile
    rclpy.init()
    node = PDControllerNode()
    ref = printer_profile(dt=1e-3, duration_s=duration_s)
    node._on_reference(reference_to_msg(ref.dt, ref.position, ref.velocity, ref.acceleration))
    noise = 1e-4 * np.random.default_rng(0).standard_normal(ref.n)
    msgs = []
    for n in range(ref.n):
        msg = JointState(name=['slider'], position=[float(ref.position[n] + noise[n])],
                         velocity=[float(ref.velocity[n])], effort=[0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * 1_000_000, 1_000_000_000)
        msgs.append(serialize_message(msg))   # the node's subscription takes them raw
    per_sample = []
    for k in range(6):  # trial 0 PD, 1 LFFC, 2.. ILC
        node._on_feedforward(feedforward_message(k, np.full(ref.n, 0.01)))
        node._on_trial_start(trial_start_msg(k, k + 1, phase=trial_phase(k, lffc_trials=1)))
        callback = node._on_state
        t0 = time.perf_counter()
        for msg in msgs:
            callback(msg)
        per_sample.append((time.perf_counter() - t0) / ref.n * 1e6)
    pd_ilc = min(per_sample[:1] + per_sample[2:])
    print(f'callback_us {pd_ilc:.3f} {per_sample[1]:.3f}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_state_callback(domain_id: int, duration_s: float) -> tuple[float, float]:
    """Return (PD / ILC, LFFC) µs per sample of pd_controller's state callback."""
    out = subprocess.run([sys.executable, str(RUNNER), '--role', 'callback',
                          '--duration', str(duration_s)],
                         env=ros_environment(domain_id), capture_output=True, text=True,
                         timeout=300)
    for line in out.stdout.splitlines():
        if line.startswith('callback_us'):
            _, pd_ilc, lffc = line.split()
            return float(pd_ilc), float(lffc)
    raise RuntimeError(f'state callback benchmark failed:\n{out.stdout}\n{out.stderr}')
