#!/usr/bin/env python3
"""Per-sample cost of slider_sim's multi-axis plant (prints figures, asserts nothing).

`scripts/ros_env.sh python benchmarks/multi_axis.py [--samples 10000] [--repeats 7]`:
``measurement()`` + ``step()`` per sample of a lone ``SliderSimulation`` against a
``MultiAxisSimulation`` of one joint (the node's list path ``sample()`` / ``step(list)``
and the array path), two joints and two coupled joints, rigid and flexible models
(the 2 N step of the default experiment from 8 s), best of the repeats, interleaved;
then slider_sim's command callback in-process (step + state publish, no subscriber)
with one and two joints. The load average is printed first: compare figures only at
similar loads.
"""
from __future__ import annotations

import argparse
import math
import os
import time
from typing import Callable

import numpy as np


def _best(run: Callable[[], float], repeats: int) -> float:
    return min(run() for _ in range(repeats))


def plant_figures(samples: int, repeats: int) -> None:
    from ilc_model.disturbance import Disturbance
    from ilc_model.slider import LinearFrictionPlant
    from ilc_model.multi_axis import MultiAxisSimulation
    from ilc_model.simulation import SliderSimulation

    def per_sample(sim, measure, currents) -> Callable[[], float]:
        def run() -> float:
            sim.reset(0)
            t0 = time.perf_counter()
            for k in range(samples):
                measure()
                sim.step(currents[(k // 200) % 2])
            return (time.perf_counter() - t0) / samples * 1e6
        return run

    for model in ('rigid', 'flexible'):
        def axis(j: int = 0, model: str = model) -> SliderSimulation:
            return SliderSimulation(getattr(LinearFrictionPlant, model)(), 1e-3,
                                    disturbance=Disturbance(), joint_index=j)
        lone = axis()
        one = MultiAxisSimulation([axis()], ['slider'])
        two = MultiAxisSimulation([axis(), axis(1)], ['x', 'y'])
        coupled = MultiAxisSimulation([axis(), axis(1)], ['x', 'y'], [0.0, 0.02, 0.02, 0.0])
        cases = {
            'SliderSimulation alone': per_sample(lone, lone.measurement, [0.3, -0.3]),
            'MultiAxis, 1 joint, sample() + step(list)': per_sample(one, one.sample,
                                                                    [[0.3], [-0.3]]),
            'MultiAxis, 1 joint, measurement() + step(array)': per_sample(
                one, one.measurement, [np.array([0.3]), np.array([-0.3])]),
            'MultiAxis, 2 joints': per_sample(two, two.sample, [[0.3, -0.3], [-0.3, 0.3]]),
            'MultiAxis, 2 coupled joints': per_sample(coupled, coupled.sample,
                                                      [[0.3, -0.3], [-0.3, 0.3]]),
        }
        best = dict.fromkeys(cases, math.inf)
        for _ in range(repeats):          # interleaved: the load changes minute by minute
            for name, run in cases.items():
                best[name] = min(best[name], run())
        for name, us in best.items():
            print(f'{model:8s} {name:48s} {us:7.2f} µs/sample')


def node_figures(samples: int, repeats: int) -> None:
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ilc_motion.launcher import DomainLease
    from ilc_motion_common import topics
    from ilc_motion_common.graph_guard import trial_start_msg
    from slider_sim.slider_sim_node import SliderSimNode
    with DomainLease() as lease:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        try:
            for names in (['slider'], ['gantry_x', 'gantry_y']):
                node = SliderSimNode(context=context, parameter_overrides=[
                    Parameter('joint_names', value=names),
                    Parameter('first_state_resend_s', value=60.0)])
                msgs = []
                for n in range(samples):
                    msg = JointState(name=[topics.motor_name(j) for j in names],
                                     effort=[0.3 if (n // 200) % 2 else -0.3] * len(names))
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * 1_000_000,
                                                                            1_000_000_000)
                    msgs.append(serialize_message(msg))   # taken raw by the node
                seq = [0]

                def run(node=node, msgs=msgs, seq=seq) -> float:
                    seq[0] += 1
                    node._on_trial_start(trial_start_msg(seq[0], seq[0]))
                    t0 = time.perf_counter()
                    for msg in msgs:
                        node._on_command_data(msg)
                    return (time.perf_counter() - t0) / samples * 1e6
                print(f'slider_sim command callback, {len(names)} joint(s): '
                      f'{_best(run, repeats):.2f} µs/sample (step + state publish)')
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=10_000)
    parser.add_argument('--repeats', type=int, default=7)
    args = parser.parse_args()
    print('load average: ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    plant_figures(args.samples, args.repeats)
    node_figures(args.samples, args.repeats)


if __name__ == '__main__':
    main()
