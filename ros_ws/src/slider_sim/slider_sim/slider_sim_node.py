"""slider_sim: the plant, in lockstep or in wall-clock time (thin adapter over
:mod:`ilc_model.simulation`).

Topics (relative names, see docs/ARCHITECTURE.md):
- sub ``trial/start`` (ilc_interfaces/TrialStart: k, seq, N, phase): reset to rest,
  publish state 0 of trial k (the phase is the controller's business).
- sub ``slider/command`` (sensor_msgs/JointState, ``name`` = the motors
  ``[topics.motor_name(j) for j in joint_names]``, effort = one current [A] per
  joint): integrate one sample when the stamp equals the current sample's stamp n·dt,
  then publish state n+1. Other names, another number of efforts or a non-finite one:
  refused (ERROR in the log, counted bad), the trial waits (lockstep) or the held
  command stays (wall clock).
- pub ``slider/state`` (sensor_msgs/JointState): stamp n·dt, ``name`` = joint_names,
  position [y] m, velocity [v] m/s, effort [F = km·i] N applied during the previous
  step, one value per joint.

Several joints (``joint_names``): each joint is one :class:`ilc_model.simulation.SliderSimulation`
with its own ``<joint>.<name>`` parameters (the plain name is every joint's default),
coupled by ``force_coupling`` (:class:`ilc_model.multi_axis.MultiAxisSimulation`).
- pub ``clock`` (rosgraph_msgs/Clock): the state's stamp (parameter ``publish_clock``).

State 0 is resent every ``first_state_resend_s`` until command 0 arrives (discovery
and ordering races), at most ``max_first_state_resends`` times. A trial that stalls
later (no command for the current state n within ``stall_resend_s``: a paused
process, a message lost while DDS re-matched the endpoints after a long pause) gets
state n resent every ``stall_resend_s`` until the command comes or the trial ends or
is replaced; the controller answers a repeat of the state it answered with the same
command, so either lost direction recovers.

``clock_mode: wall_clock`` (:mod:`slider_sim.wall_clock_mode`): the plant does not
wait. After command 0 (state 0 is resent until it comes, as in lockstep; that arrival
is t0) a dedicated thread integrates sample n−1 → n at t0 + n·dt of the monotonic clock
(:class:`slider_sim.sample_clock.SampleClock`) with the newest command it has (zero-order
hold; a command for an older sample than the held one is counted, never applied) and
publishes state n, up to state N. Commands are counted on time / late / missing
(:mod:`ilc_motion_common.command_timing`); the counts and the state-to-command
latency p50 / p99 / max go out on
- pub ``slider/command_timing`` (latched ilc_interfaces/CommandTiming): at
  trial/start (``complete`` false) and when the trial's timing closed (command N−1
  in, or ``timing_grace_s`` after sample N was due). Stamps and ``clock`` as in
  lockstep (n·dt).

Attempts: a ``trial/start`` begins an attempt of trial k, its seq the attempt id; the
states carry it (``header.frame_id`` ``"<k>.<seq>:<tag>"``, the tag covering it,
:mod:`ilc_motion_common.graph_auth`) and a command naming another attempt (a late one
of an aborted attempt) is dropped, counted (``late_commands``) and never integrated; a
command naming none (``"<k>"``, made by hand) is taken as the running attempt's.

With ``graph_key_file`` set (the orchestrator sets it), commands and ``trial/start``
must carry the graph key's tag (:mod:`ilc_motion_common.graph_auth`): others are
refused and logged with the topic's other publishers; states are tagged.
"""
from __future__ import annotations

import sys
import time
from typing import Any, Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from ilc_interfaces.msg import TrialStart

from ilc_motion_common import joint_state_cdr, qos, topics
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_auth import (sample_attempt, sample_frame_id, sample_tag,
                                          sample_trial)
from ilc_motion_common.joint_state_cdr import JointStateSample
from ilc_motion_common.array_codec import read_trial_start
from ilc_motion_common.graph_guard import (KEY_PARAM_SPEC, RefusalLog, gated_subscription,
                                           load_node_key)
from ilc_motion_common.throttle import Throttle
from ilc_motion_common.params import ParameterError, declare_parameters
from slider_sim.command_check import command_problem
from slider_sim.sim_params import PARAMETERS, build_simulation, ready_text
from slider_sim.wall_clock_mode import WallClockMode

_NS_PER_S = 1_000_000_000


class SliderSimNode(WallClockMode, Node):
    """The plant: in lockstep (publishes state n, integrates on command n, publishes
    n+1) or in wall-clock time (``clock_mode``).
    """

    def __init__(self, stream_in_process: bool = False, **node_kwargs: Any) -> None:
        """``stream_in_process``: take no ``slider/command`` over DDS; the composed host
        hands this node the commands of the controller in its process
        (:meth:`in_process_stream_handler`).
        """
        super().__init__('slider_sim', **node_kwargs)
        p = declare_parameters(self, PARAMETERS)
        try:
            self._sim = build_simulation(p)
        except ValueError as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._names = list(self._sim.joint_names)
        self._motors = [topics.motor_name(j) for j in self._names]
        self._n_joints = len(self._names)
        self._zero = [0.0] * self._n_joints
        self._dt_ns = int(round(p['dt_s'] * 1e9))
        self._max_resends = p['max_first_state_resends']
        self._publish_clock = p['publish_clock']
        self._clock_subscribed = False
        self._active = False          # a trial is running
        self._trial = -1
        self._n = 0                   # current sample index (mirrors sim.n)
        self._exp_sec = 0             # stamp of the current sample's state
        self._exp_nsec = 0
        self._resends = 0
        self._start_seq = 0           # seq of the last trial/start accepted: its attempt
        self.late_commands = 0        # commands of an earlier attempt, dropped
        self._n_samples = 0           # N of the trial (0 = unknown: resend at the end too)
        self._stall_n = -1            # sample seen by the previous stall check
        self.stall_resends = 0        # states n > 0 resent this trial
        self.stale_commands = 0       # counts of ignored commands
        self.duplicate_commands = 0   # a second answer to a resent state (harmless)
        self.bad_commands = 0
        self._refused_commands = RefusalLog(self, topics.SLIDER_COMMAND, 'pd_controller')
        self._ignored_log = Throttle(period_s=1.0)   # stale / unexpected commands
        self._refused_starts = RefusalLog(self, topics.TRIAL_START, 'ilc_orchestrator')
        self._state_names = list(self._names)
        self._clock_msg = ClockMsg()

        self._wall = p['clock_mode'] == 'wall_clock'
        self._create_endpoints(p, stream_in_process)
        self.get_logger().info(ready_text(p, self._sim))

    def _create_endpoints(self, p: dict[str, Any], stream_in_process: bool) -> None:
        """Publishers, subscriptions, timers (and the wall clock's thread)."""
        self._state_pub = self.create_publisher(JointState, topics.SLIDER_STATE,
                                                qos.SAMPLE_WRITER)
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, 10)
        gated_subscription(self, TrialStart, topics.TRIAL_START, self._on_trial_start,
                           qos.STREAM, self._key, self._refused_starts.refuse)
        # The hot path takes and sends serialized JointStates (joint_state_cdr: rclpy's
        # message conversion costs several times the codec's per sample).
        self._command_handler = self._on_command_wall if self._wall else self._on_command
        self._stream_in_process = stream_in_process
        if not stream_in_process:
            self.create_subscription(JointState, topics.SLIDER_COMMAND, self._on_command_data,
                                     qos.STREAM, raw=True)
        # Steady clock: this node drives sim time itself, it must not wait on it.
        self._resend_timer = self.create_timer(
            p['first_state_resend_s'], self._on_resend_timer,
            clock=Clock(clock_type=ClockType.STEADY_TIME), autostart=False)
        if self._wall:
            self._init_wall_clock(p['timing_grace_s'])
        else:  # in wall-clock time states keep coming: nothing stalls
            self._stall_timer = self.create_timer(
                p['stall_resend_s'], self._on_stall_timer,
                clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ----------------------------------------------------------- callbacks
    def _on_trial_start(self, msg: TrialStart) -> None:
        try:
            start = read_trial_start(msg, self._key)
        except ValueError as exc:
            self._refused_starts.refuse(str(exc))
            return
        k, seq, n_samples = start.trial, start.seq, start.samples
        if self._key is not None and seq <= self._start_seq:
            self._refused_starts.refuse(f'trial {k}: seq {seq} already used (a replay)')
            return
        if self._wall:
            self._start_wall_trial(k, seq, n_samples)
            return
        self._start_seq = seq
        if self._active and self._n > 0:
            self.get_logger().info(f'trial {k}: reset (trial {self._trial} stopped at sample '
                                   f'{self._n})')
        if self._active and (self.stale_commands or self.bad_commands):
            self.get_logger().warn(
                f'trial {self._trial}: {self.stale_commands} stale/unexpected and '
                f'{self.bad_commands} bad command(s) were ignored (never integrated)')
        if self._active and self.stall_resends:
            self.get_logger().warn(f'trial {self._trial}: {self.stall_resends} state(s) '
                                   'resent after a stall')
        self._reset_trial(k, n_samples)
        self._stall_n = -1
        self.stall_resends = 0
        self._update_clock_subscribers()
        self._publish_state()
        self._resend_timer.reset()

    def _reset_trial(self, k: int, n_samples: int) -> None:
        """Trial k of N samples at rest, at sample 0, with no command counted yet."""
        self._trial = k
        self._n_samples = n_samples
        self._sim.reset(k)
        self._n = 0
        self._exp_sec = self._exp_nsec = 0
        self._active = True
        self._resends = 0
        self.stale_commands = 0
        self.duplicate_commands = 0
        self.bad_commands = 0

    def _on_resend_timer(self) -> None:
        if self._wall:
            with self._lock:
                self._resend_state_0()
            return
        self._resend_state_0()

    def _resend_state_0(self) -> None:
        if not (self._active and self._n == 0):
            self._resend_timer.cancel()
            return
        if self._resends >= self._max_resends:
            self._resend_timer.cancel()
            self.get_logger().error(
                f'trial {self._trial}: no command for sample 0 after {self._resends} resends '
                'of state 0; is pd_controller running and does it have the reference and '
                f'the feed-forward tagged {self._trial}? Giving up (next trial/start retries)')
            return
        self._resends += 1
        self._publish_state()
        if self._wall:
            self._wt.sent[0] = time.monotonic_ns()

    def _on_stall_timer(self) -> None:
        """Resend state n when no command came since the previous check (n > 0; state 0
        has its own resend timer), until the trial's end state N.
        """
        n = self._n
        stalled = self._active and n > 0 and n == self._stall_n \
            and not (self._n_samples and n >= self._n_samples)
        self._stall_n = n if self._active else -1
        if not stalled:
            return
        self.stall_resends += 1
        self.get_logger().warn(f'trial {self._trial}: no command for state {n} for '
                               f'{self._stall_timer.timer_period_ns / 1e9:g} s or more: '
                               f'resending it ({self.stall_resends} resends this trial)',
                               throttle_duration_sec=2.0)
        self._publish_state()

    def _on_command_data(self, data: bytes) -> None:
        """A serialized ``slider/command`` JointState (motor currents [A] as effort):
        decoded, then handled (lockstep or wall clock); a malformed one is counted bad.
        """
        try:
            msg = joint_state_cdr.decode(data)
        except joint_state_cdr.JointStateCdrError as exc:
            self.bad_commands += 1
            self.get_logger().error(f'malformed command ignored ({self.bad_commands} bad '
                                    f'commands so far): {exc}', throttle_duration_sec=1.0)
            return
        self._command_handler(msg)

    def _on_command(self, msg: JointStateSample) -> None:
        if (not self._active or msg.sec != self._exp_sec or msg.nanosec != self._exp_nsec
                or sample_attempt(msg.frame_id) not in (0, self._start_seq)):
            self._ignore_command(msg)   # a late command of an aborted attempt among them
            return
        currents = self._checked_currents(msg, self._n)
        if currents is None:
            return
        if self._n == 0:
            self._resend_timer.cancel()
            if self._resends:
                self.get_logger().info(f'trial {self._trial}: command 0 arrived after '
                                       f'{self._resends} resend(s) of state 0')
        self._sim.step(currents)
        self._n += 1
        self._exp_sec, self._exp_nsec = divmod(self._n * self._dt_ns, _NS_PER_S)
        if not self._n % 1000:
            self._update_clock_subscribers()
        self._publish_state()

    def _checked_currents(self, msg: JointStateSample, n: int) -> list[float] | None:
        """The motor currents [A] of command n, one per joint in joint_names order, or
        None (bad or refused: logged, counted).
        """
        currents = list(msg.effort)
        problem = command_problem(msg.name, currents, self._motors, self._names,
                                  f'trial {self._trial} sample {n}')
        if problem is not None:
            kind, text = problem
            self.bad_commands += 1
            waits = ('the held command stays' if self._wall else
                     'the trial waits for a good command')
            text = f'{text} ({self.bad_commands} bad commands so far); {waits}'
            # one call site each: rclpy throttles a log call site, not a message
            if kind == 'names':
                self.get_logger().error(text, throttle_duration_sec=1.0)
            elif kind == 'count':
                self.get_logger().error(text, throttle_duration_sec=1.0)
            else:
                self.get_logger().error(text)
            return None
        key = self._key
        if key is not None and not key.joints_command_ok(
                sample_tag(msg.frame_id), self._trial, n * self._dt_ns, currents,
                self._start_seq):
            self._refused_commands.refuse(f'trial {self._trial} sample {n}: {currents!r} A')
            return None
        return currents

    def wrap_stream_publisher(self, wrap: Callable[[Any], Any]) -> None:
        """Publish the states through ``wrap(state publisher)`` from now on (the composed
        host's record tap, :meth:`ilc_composition.record_tap.RecordTap.tap`).
        """
        self._state_pub = wrap(self._state_pub)

    def in_process_stream_handler(self) -> Callable[[bytes], None]:
        """The handler of one serialized command, for the composed host to call with the
        commands of the controller in its process (:mod:`ilc_composition.intra_process`);
        only for a node built with ``stream_in_process`` (else each would come twice).
        """
        if not self._stream_in_process:
            raise RuntimeError('slider_sim takes its commands over DDS: build it with '
                               'stream_in_process=True to hand them over in the process')
        return self._on_command_data

    def destroy_node(self) -> None:
        if self._wall:
            self._loop.shutdown()
        super().destroy_node()

    # ------------------------------------------------------------- helpers
    def _publish_state(self) -> None:
        """Publish the state of sample n (positions [m], velocities [m/s], forces [N]),
        stamped n·dt and tagged with the key, as a serialized JointState.
        """
        y, v, force = self._sim.sample()
        key = self._key
        attempt = self._start_seq
        frame_id = sample_frame_id(
            self._trial, None if key is None else
            key.joints_state_tag(self._trial, self._n * self._dt_ns, y, v, force, attempt),
            attempt)
        self._state_pub.publish(joint_state_cdr.encode(
            self._exp_sec, self._exp_nsec, frame_id, self._state_names, y, v, force))
        if self._clock_subscribed:
            clock = self._clock_msg.clock
            clock.sec, clock.nanosec = self._exp_sec, self._exp_nsec
            self._clock_pub.publish(self._clock_msg)

    def _update_clock_subscribers(self) -> None:
        # Publishing clock costs ~6 µs a sample: skip it while nobody listens
        # (checked at every trial start and every 1000 samples).
        self._clock_subscribed = (self._publish_clock
                                  and self._clock_pub.get_subscription_count() > 0)

    def _ignore_command(self, msg: JointStateSample) -> None:
        got = msg.sec * _NS_PER_S + msg.nanosec
        attempt = sample_attempt(msg.frame_id)
        if attempt not in (0, self._start_seq):   # of an aborted attempt: never integrated
            self.late_commands += 1
            if self._ignored_log.due():
                self.get_logger().info(
                    f'dropped a command of attempt {attempt} of trial '
                    f'{sample_trial(msg.frame_id)} (stamped {got / 1e9:.6f} s): the running '
                    f'attempt is {self._start_seq} of trial {self._trial}; '
                    f'{self.late_commands} dropped so far')
            return
        if self._active and self._n > 0 and got == (self._n - 1) * self._dt_ns:
            # The controller answered a resent state n − 1 again: already integrated.
            self.duplicate_commands += 1
            return
        self.stale_commands += 1
        if not self._ignored_log.due():   # a flood costs a count, not a log call each
            return
        what = ('no trial running' if not self._active else
                f'expected sample {self._n} of trial {self._trial}')
        self.get_logger().warn(
            f'ignored command stamped {got / 1e9:.6f} s (sample {got / self._dt_ns:.1f}): '
            f'{what}; {self.stale_commands} ignored so far')


def _stop_on_sigint(_signum: int, _frame: object) -> None:
    """SIGINT stops the node through rclpy's shutdown (its handler, which chains to this
    one, has shut the context down): no KeyboardInterrupt raised inside a callback,
    which the executor would log as ``[FATAL] Exception in 'subscriptions' callback``.
    """
    import rclpy
    rclpy.try_shutdown()


def main(args: list[str] | None = None) -> int:
    """Run slider_sim; exit code 1 on a bad configuration; SIGINT an orderly stop."""
    import signal
    signal.signal(signal.SIGINT, _stop_on_sigint)
    return run_node(SliderSimNode, 'slider_sim', args, lockstep=True)


if __name__ == '__main__':
    sys.exit(main())
