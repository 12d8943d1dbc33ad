"""slider_sim in wall-clock time (``clock_mode: wall_clock``; :class:`WallClockMode`, a
part of :class:`slider_sim.slider_sim_node.SliderSimNode`): after command 0 a thread of
its own (:class:`slider_sim.wall_timing.WallClockLoop`) integrates sample n−1 → n at
t0 + n·dt with the newest command it has and publishes state n; the trial's command
timing goes out on ``slider/command_timing``. The rules are in the node's module
docstring.
"""
from __future__ import annotations

import threading
import time

from ilc_interfaces.msg import CommandTiming

from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import sign_command_timing
from ilc_motion_common.graph_auth import sample_attempt, sample_trial
from ilc_motion_common.joint_state_cdr import JointStateSample
from slider_sim.sample_clock import SampleClock
from slider_sim.wall_timing import WallClockLoop, WallTrial

_NS_PER_S = 1_000_000_000


class WallClockMode:
    """The wall-clock trial of slider_sim, on the node's attributes (set by its
    constructor) and its publishing and logging methods.
    """

    def _init_wall_clock(self, grace_s: float) -> None:
        self._lock = threading.Lock()       # the sim and the trial's timing records
        self._grace_ns = int(round(grace_s * 1e9))
        self._wt = WallTrial(self._zero)    # the trial's timing record
        self._timing_pub = self.create_publisher(CommandTiming, topics.COMMAND_TIMING,
                                                 qos.LATCHED)
        self._loop = WallClockLoop(self._grace_ns, self._wall_trial, self._advance_wall,
                                   self._close_wall, self._wall_loop_failed)

    def _start_wall_trial(self, k: int, seq: int, n_samples: int) -> None:
        if n_samples <= 0:
            self.get_logger().error(f'trial/start {k}: samples {n_samples}: wall_clock mode '
                                    'needs the trial length N; trial not started')
            return
        with self._lock:
            if self._active and not self._wt.closed:
                self.get_logger().info(f'trial {k}: reset (trial {self._trial} stopped at '
                                       f'sample {self._n})')
            self._start_seq = seq
            self._reset_trial(k, n_samples)
            self._wt.begin(n_samples)
            self._loop.go.clear()
            self._loop.last_in.clear()
            announce = self._wt.announce(k, self._dt_ns, n_samples)
            self._timing_pub.publish(sign_command_timing(announce, self._key))
            self._update_clock_subscribers()
            self._publish_state()
            self._wt.sent[0] = time.monotonic_ns()
        self._resend_timer.reset()

    def _on_command_wall(self, msg: JointStateSample) -> None:
        now = time.monotonic_ns()
        m, off_grid = divmod(msg.sec * _NS_PER_S + msg.nanosec, self._dt_ns)
        with self._lock:
            other = (sample_trial(msg.frame_id) not in (None, self._trial)
                     or sample_attempt(msg.frame_id) not in (0, self._start_seq))
            if self._wt.closed or other or off_grid or not 0 <= m < self._n_samples:
                self._ignore_command(msg)
                return
            currents = self._checked_currents(msg, m)
            if currents is None:
                return
            if not self._wt.arrived(m, now, currents):
                self.duplicate_commands += 1
                return
            if m == 0 and self._wt.start_clock(self._dt_ns, now):
                self._resend_timer.cancel()
                self._loop.go.set()
            if m == self._n_samples - 1:
                self._loop.last_in.set()

    def _wall_trial(self) -> tuple[int, SampleClock | None, int]:
        """(generation, sample clock, N) of the wall-clock trial to run."""
        with self._lock:
            return self._wt.gen, self._wt.clock, self._n_samples

    def _wall_loop_failed(self, exc: Exception) -> None:
        if self.context.ok():
            self.get_logger().error(f'wall-clock loop stopped: {exc!r}')

    def _advance_wall(self, gen: int, n: int) -> bool:
        """Integrate sample n−1 → n on the held command and publish state n (False: the
        trial ``gen`` was replaced by a new trial/start).
        """
        with self._lock:
            if self._wt.gen != gen:
                return False
            self._sim.step(self._wt.held)
            self._n = n
            self._exp_sec, self._exp_nsec = divmod(n * self._dt_ns, _NS_PER_S)
            if not n % 1000:
                self._update_clock_subscribers()
            if n < self._n_samples:
                self._wt.sent[n] = time.monotonic_ns()
            self._publish_state()
        return True

    def _close_wall(self, gen: int, wake_late: int) -> None:
        """Publish and log the trial's command timing (unless it was replaced)."""
        with self._lock:
            if self._wt.gen != gen:
                return
            msg, timing = self._wt.close(self._trial, self._dt_ns, self._n_samples,
                                         self.duplicate_commands, wake_late)
            self._timing_pub.publish(sign_command_timing(msg, self._key))
        text = (f'trial {msg.trial} wall-clock timing: {timing.summary()}; loop woke up to '
                f'{wake_late / 1e6:.3f} ms late')
        if timing.commands_late or timing.commands_missing:
            self.get_logger().warn(text)
        else:
            self.get_logger().info(text)
