#!/usr/bin/env python3
"""The JTC-mode figure: trajectory_server + jtc_sim (wall clock) + jtc_learner,
one axis, default reference; prints max|e| per trial (trial 0 = PD alone) and the
/joint_states spacing the learner saw. Not a test: a measurement (say the load).

    scripts/ros_env.sh python benchmarks/jtc_learning.py [--iterations 8] [--dt 0.001]
        [--joints 2]

``--joints 2``: two axes, gantry_x (the slider) and gantry_y (0.9 kg, JTC gains
p 2400 N/m, d 50 N·s/m, law kd = m/d), gantry_y moving the reference scaled by
-0.5; the reference is published by this script; max|e| per joint and trial.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from ilc_motion.launcher import DomainLease, NodeProcess, NodeSpec


GANTRY = ['gantry_x', 'gantry_y']
Y_MASS, Y_P, Y_D, Y_SCALE = 0.9, 2400.0, 50.0, -0.5


def _publish_reference(domain_id: int, args):
    """Latch the 2-joint reference on ``reference`` from a node of this process;
    returns the function that shuts it down.
    """
    import threading

    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from ilc_controller.jtc_learner_node import trajectory_msg
    from ilc_controller.jtc_trial import trial_command
    from ilc_motion_common import qos, topics
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=args.dt, duration_s=args.duration)
    scale = np.array([[1.0], [Y_SCALE]])
    msg = trajectory_msg(trial_command(GANTRY, ref.dt, scale * ref.position,
                                       scale * ref.velocity, scale * ref.acceleration,
                                       np.zeros((2, ref.n))), effort=False)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('jtc_bench_reference', context=context)
    node.create_publisher(type(msg), topics.REFERENCE, qos.LATCHED).publish(msg)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()

    def stop() -> None:
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        thread.join(timeout=2.0)
    return stop


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--iterations', type=int, default=8)
    ap.add_argument('--dt', type=float, default=0.001, help='sample time [s]')
    ap.add_argument('--duration', type=float, default=10.0, help='reference duration [s]')
    ap.add_argument('--thread-priority', type=int, default=0,
                    help="jtc_sim's thread_priority (SCHED_FIFO, as controller_manager's)")
    ap.add_argument('--max-gap', type=float, default=0.02, help="jtc_learner's max_gap_s [s]")
    ap.add_argument('--joints', type=int, default=1, choices=(1, 2))
    args = ap.parse_args()
    from ilc_controller.metrics import joint_metrics, trial_metrics
    from ilc_controller.trial_store import TrialStore
    work = Path(tempfile.mkdtemp(prefix='jtc_bench_'))
    store_dir = work / 'store'
    sim_p = {'dt_s': args.dt, 'thread_priority': args.thread_priority}
    learner_p = {'iterations': args.iterations, 'storage_dir': str(store_dir),
                 'max_gap_s': args.max_gap, 'wait_s': 5.0}
    nodes = [('trajectory_server', 'trajectory_server',
              {'dt_s': args.dt, 'duration_s': args.duration})]
    if args.joints == 2:
        nodes = []   # the reference comes from this script
        sim_p.update(joint_names=GANTRY, gantry_y={'mass_kg': Y_MASS},
                     gains={'gantry_y': {'p': Y_P, 'd': Y_D}})
        learner_p.update(joint_names=GANTRY,
                         gantry_y={'jtc_p': Y_P, 'jtc_d': Y_D, 'kd_s': Y_MASS / Y_D})
    nodes += [('slider_sim', 'jtc_sim', sim_p), ('ilc_controller', 'jtc_learner', learner_p)]
    with DomainLease() as lease:
        publisher = _publish_reference(lease.domain_id, args) if args.joints == 2 else None
        procs = [NodeProcess(NodeSpec(pkg, exe, exe, parameters=params), lease.domain_id,
                             work / 'logs').start()
                 for pkg, exe, params in nodes]
        t0 = time.monotonic()
        limit = 60.0 + (args.iterations + 1) * (args.duration + 5.0) * 3
        try:
            while time.monotonic() - t0 < limit:
                log = procs[-1].log_text()
                if 'giving up' in log or len(TrialStore(store_dir).indices()) > args.iterations:
                    break
                time.sleep(0.5)
        finally:
            for p in reversed(procs):
                p.stop()
            if publisher is not None:
                publisher()
    store = TrialStore(store_dir)
    print(f'dt {args.dt} s, reference {args.duration} s, logs in {work / "logs"}')
    names = GANTRY if args.joints == 2 else ['slider']
    print('trial | max|e| [m] | rms [m]' + ''.join(f' | {j} max|e| [m] | {j} rms [m]'
                                                    for j in names if args.joints > 1))
    for k in store.indices():
        trial = store.load(k)
        m = trial_metrics(trial['r'], trial['y'])
        row = f'{k:5d} | {m.max_abs_error_m:.3e} | {m.rms_error_m:.3e}'
        if args.joints > 1:
            row += ''.join(f' | {mj.max_abs_error_m:.3e} | {mj.rms_error_m:.3e}'
                           for mj in joint_metrics(trial['r'], trial['y']))
        print(row)
    for line in procs[-1].log_text().splitlines():
        if 'joint_states:' in line or 'refused' in line:
            print(line.split('[jtc_learner]: ')[-1])
    for line in procs[-2].log_text().splitlines():
        if 'trajectory done' in line:
            print(line.split('[jtc_sim]: ')[-1])
    return 0


if __name__ == '__main__':
    sys.exit(main())
