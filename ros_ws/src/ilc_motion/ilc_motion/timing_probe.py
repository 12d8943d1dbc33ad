"""What rate this machine sustains for the PD over DDS, measured before a wall-clock run.

A wall-clock trial with slider_sim and pd_controller in two processes needs every
state → command round trip within about one sample. :func:`probe_round_trips` times
that hop before any trial: an echo process (this file, ``--echo``) answers pings
published at the trial's rate dt for ``duration_s``, on the lockstep topics' QoS
(``ilc_motion_common.qos.STREAM``), and the round trips are counted by the wall-clock
trial's own rule (``command_timing.classify_commands``) and judged by the learner's
(``timing_refusal`` with its ``max_command_miss_fraction``). :func:`probe_lines` says
what was measured and, when the rate is not sustained, what works instead.

    python timing_probe.py --echo     # the echo side (ROS_DOMAIN_ID from the environment)
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from ilc_motion_common.command_timing import (NOT_ARRIVED, CommandTiming, classify_commands,
                                              timing_refusal)

__all__ = ['probe_round_trips', 'probe_lines', 'PROBE_S']

PING, PONG = 'ilc_probe/ping', 'ilc_probe/pong'
#: How long the probe pings [s].
PROBE_S = 1.0
#: Deadline for the echo process to start and match [s].
_MATCH_TIMEOUT_S = 15.0
#: Pings one at a time, then as many before the paced ones (discovery and first-message
#: costs) [count].
_WARM_UP = 100


def probe_lines(timing: CommandTiming, dt_s: float, max_miss_fraction: float,
                round_trip_p99_s: float = math.nan) -> tuple[list[str], bool]:
    """The lines to print for a probe's paced ``timing`` at ``dt_s`` [s] and whether
    the rate is sustained (the learner would accept a trial timed like it);
    ``round_trip_p99_s``: the p99 of one round trip at a time [s] (the rate it gives).
    """
    p99_ms = round_trip_p99_s * 1e3
    head = (f'timing probe (PD over DDS, {timing.samples} round trips at dt = '
            f'{dt_s * 1e3:g} ms): {timing.summary()}')
    why = timing_refusal(timing, max_miss_fraction)
    if why is None:
        return [head, f'  this machine sustains dt = {dt_s * 1e3:g} ms over DDS'], True
    rate = f'about {1.0 / round_trip_p99_s:.0f} Hz' if round_trip_p99_s > 0 else 'no rate'
    return [head,
            f'  this machine does not sustain dt = {dt_s * 1e3:g} ms over DDS now ({why}); '
            f'one round trip at a time takes {p99_ms:.2f} ms (p99): it sustains {rate}',
            '  what works instead: --composed (slider_sim and pd_controller in one process, '
            'no DDS hop), a lower rate (--set shared.dt_s=<s> with dt above the p99), or '
            'the JTC path (jtc_sim and jtc_learner: whole trials, no per-sample hop); the '
            'trials below may be refused and run again'], False


def probe_round_trips(domain_id: int, dt_s: float, duration_s: float = PROBE_S
                      ) -> tuple[CommandTiming, float]:
    """Time ``duration_s / dt_s`` ping → echo → pong round trips paced at ``dt_s`` [s]
    in ``domain_id`` (the trial's rule), after :data:`_SERIAL` of them one at a time;
    returns the paced timing and the p99 of the serial round trips [s]. RuntimeError
    when the echo process does not match in time.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Header

    from ilc_motion.ros_context import new_context
    from ilc_motion_common.qos import STREAM
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    echo = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), '--echo'],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    context = new_context(domain_id)
    n = max(1, int(round(duration_s / dt_s)))
    arrival = [NOT_ARRIVED] * (n + _WARM_UP)
    executor = None
    try:
        node = rclpy.create_node('ilc_timing_probe', context=context)
        ping = node.create_publisher(Header, PING, STREAM)

        def on_pong(msg: Any) -> None:
            i = msg.stamp.sec
            if 0 <= i < len(arrival) and arrival[i] < 0:
                arrival[i] = time.monotonic_ns()
        node.create_subscription(Header, PONG, on_pong, STREAM)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor, context), daemon=True)
        spinner.start()
        deadline = time.monotonic() + _MATCH_TIMEOUT_S
        while ping.get_subscription_count() < 1 or node.count_publishers(PONG) < 1:
            if time.monotonic() > deadline or echo.poll() is not None:
                raise RuntimeError(f"the timing probe's echo did not match within "
                                   f'{_MATCH_TIMEOUT_S:g} s')
            time.sleep(0.01)
        serial_p99 = _serial_p99(ping, Header, arrival, _WARM_UP)
        arrival[:] = [NOT_ARRIVED] * len(arrival)
        dt_ns = int(round(dt_s * 1e9))
        t0, sent = _ping_paced(ping, Header, n + _WARM_UP, dt_ns)
        time.sleep(0.2)   # the last pongs
        # the timed pings are the trial: ping _WARM_UP is its sample 0
        return classify_commands(t0 + _WARM_UP * dt_ns, dt_ns, sent[_WARM_UP:],
                                 arrival[_WARM_UP:]), serial_p99
    finally:
        rclpy.try_shutdown(context=context)
        if executor is not None:
            spinner.join(timeout=2.0)
            executor.shutdown(timeout_sec=1.0)
        _stop(echo)


def _stop(echo: subprocess.Popen[bytes]) -> None:
    """Stop the echo process (SIGINT, then SIGKILL after 5 s) unless it has exited."""
    if echo.poll() is None:
        os.killpg(echo.pid, signal.SIGINT)
        try:
            echo.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            os.killpg(echo.pid, signal.SIGKILL)
            echo.wait()


def _spin(executor: Any, context: Any) -> None:
    """Spin until the probe's context shuts down."""
    try:
        while context.ok():
            executor.spin_once(timeout_sec=0.05)
    except Exception:  # noqa: BLE001 - the context went away under it
        pass


def _serial_p99(ping: Any, header_type: Any, arrival: list[int], count: int) -> float:
    """Send ``count`` pings one at a time (the next once the pong is in, 0.5 s at most);
    the p99 of their round trips [s] (NaN when none came back).
    """
    trips = []
    msg = header_type()
    for i in range(count):
        msg.stamp.sec = i
        sent = time.monotonic_ns()
        ping.publish(msg)
        give_up = sent + 500_000_000
        while arrival[i] < 0 and time.monotonic_ns() < give_up:
            time.sleep(20e-6)
        if arrival[i] >= 0:
            trips.append((arrival[i] - sent) * 1e-9)
    return float(np.percentile(trips, 99.0)) if trips else math.nan


def _ping_paced(ping: Any, header_type: Any, count: int, dt_ns: int
                ) -> tuple[int, list[int]]:
    """Publish ``count`` pings, ping i due at t0 + i·dt; t0 and their send times [ns]."""
    sent = []
    msg = header_type()
    t0 = time.monotonic_ns()
    for i in range(count):
        due = t0 + i * dt_ns
        wait = due - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait * 1e-9)
        msg.stamp.sec = i
        sent.append(time.monotonic_ns())
        ping.publish(msg)
    return t0, sent


def _echo() -> int:
    """The echo side: every ping back as a pong, until SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Header

    from ilc_motion_common.qos import STREAM
    rclpy.init()
    node = rclpy.create_node('ilc_timing_probe_echo')
    pong = node.create_publisher(Header, PONG, STREAM)
    node.create_subscription(Header, PING, lambda msg: pong.publish(msg), STREAM)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    if sys.argv[1:] == ['--echo']:
        sys.exit(_echo())
    sys.exit('usage: timing_probe.py --echo')
