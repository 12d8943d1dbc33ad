"""pd_controller: PD feedback plus learned feed-forward, in lockstep with slider_sim.

u_n = Kp·e_n + Kd·ė_n + u_ff[n] [A], e = r − y, ė = ṙ − v (thin adapter over
:class:`ilc_controller.trial_controller.TrialController`, the per-sample trial logic
also driven by the numpy closed loop :mod:`ilc_controller.closed_loop`). The phase of
each trial is not decided here: ``trial/start`` carries it (the experiment plan owns
it) and the trial data echoes it. The feed-forward u_ff is

- Δu_k[n], the learner's feed-forward tagged k, in a PD, ILC or EXCITATION phase (the
  PD trial 0 has Δu_0 = 0 from the learner; an EXCITATION trial applies the model-free
  law's excitation input, published as Δu_k, exactly as an ILC trial);
- u_lffc[n], the MRAS-based learning feed-forward (paper section 3,
  :class:`ilc_controller.lffc.MRASFeedforward`, gains ``lffc_*``) in an LFFC phase,
  its parameters adapted each sample with the PD output and kept from one LFFC trial
  to the next (in this process). Δu_k tagged k is still needed to arm the trial but
  is not applied. A start with an unknown phase value is refused with an error.

Several joints (``joint_names``, docs/ARCHITECTURE.md "Several joints"): one PD law
and one LFFC per joint (``<joint>.kp_a_per_m`` etc.), decoupled. The reference, the
feed-forward and every state must name exactly these joints, in order (else refused
with an error naming both lists; a state is counted bad); a command carries
``[<joint>_motor ...]`` and one current per joint.

Topics (relative names, see docs/ARCHITECTURE.md; the callbacks of the once-per-trial
inputs are :class:`ilc_controller.pd_intake.PDIntake`'s):
- sub ``reference`` (latched JointTrajectory): r, ṙ and N, dt.
- sub ``ilc/feedforward`` (latched ilc_interfaces/Feedforward): Δu_k for trial k.
- sub ``trial/start`` (ilc_interfaces/TrialStart: k, seq, N, phase): reset the buffers
  for trial k, run it in that phase.
- sub ``slider/state`` (JointState): answer state n with command n (same stamp).
- pub ``slider/command`` (JointState, effort [i] A).
- pub ``ilc/trial_data`` (latched ilc_interfaces/TrialData): the whole trial k after
  sample N−1, its phase, the lockstep counters in ``health``
  (:mod:`ilc_motion_common.lockstep`). ``u_ff`` is the feed-forward applied. An LFFC
  trial adds the signals ``u_lffc``, ``lffc_a_m``, ``lffc_b_m``, ``lffc_c_m``,
  ``lffc_d_m`` (the parameters used at each sample, A·s²/m, A·s/m, A, A).
- pub ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): one status per trial, level
  OK / WARN / ERROR from the lockstep counters.
- pub ``lffc/parameters`` (latched ilc_interfaces/LffcParameters, LFFC trials only):
  (a_m, b_m, c_m, d_m) after m samples of adaptation (the ones sample m uses), every
  ``lffc_publish_every`` samples and at the end of the trial (m = N: the parameters
  the next LFFC trial starts with).

Faults (rules in :mod:`ilc_controller.trial_controller`): lost, duplicate, stale and
bad states are counted and logged, never integrated silently; a trial with lost
samples (NaN) is published invalid (``health.valid`` false). A feed-forward tagged for another
trial than the pending one is held for it; a feed-forward above ``current_limit_a`` is
refused. One Δu per trial (rules in :mod:`ilc_controller.feedforward_book`): a
different one tagged k, even with the graph key's tag, is refused, logged at WARN
with the topic's publishers and counted; a repeat of the same values is not warned
about.

Attempts (:mod:`ilc_controller.pd_arming`): the commands carry the attempt
(``header.frame_id`` ``"<k>.<seq>:<tag>"``, :mod:`ilc_motion_common.graph_auth`); a
state of another attempt (a late sample of an aborted one) is dropped and counted
(``late_states_dropped``); a state naming no attempt (``"<k>"``, made by hand) is taken
as the running attempt's, and with the key its tag must still cover it.

With ``graph_key_file`` set (the orchestrator sets it), every input that steers the
machine (reference, feed-forward, ``trial/start``, state) must carry the graph key's
tag (:mod:`ilc_motion_common.graph_auth`); others are refused with an error naming
the topic's other publishers. Commands and trial data are tagged.
"""
from __future__ import annotations

import struct
import sys
from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from ilc_interfaces.msg import LffcParameters, TrialData
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ilc_controller import pd_trial_report as report
from ilc_controller.pd_arming import ArmingDesk
from ilc_controller.pd_controller_params import PARAMETERS, build_trial_controller
from ilc_controller.pd_intake import PDIntake
from ilc_controller.trial_record import Phase, StateFault
from ilc_motion_common import joint_state_cdr, qos, topics
from ilc_motion_common.array_codec import lffc_parameters_msg, trial_data_msg
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_auth import sample_attempt, sample_frame_id, sample_tag
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC, RefusalLog, load_node_key
from ilc_motion_common.messages import RCLPY, lockstep_diagnostics
from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, declare_parameters,
                                      joint_values)
from ilc_motion_common.throttle import Throttle

_NS_PER_S = 1_000_000_000


class PDControllerNode(PDIntake, Node):
    """Answers every plant state of a trial with a command and records the trial."""

    def __init__(self, stream_in_process: bool = False) -> None:
        """``stream_in_process``: take no ``slider/state`` over DDS; the composed host
        hands this node the states of the plant in its process
        (:meth:`in_process_stream_handler`).
        """
        super().__init__('pd_controller')
        p = declare_parameters(self, PARAMETERS)
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._refused = {topic: RefusalLog(self, topic, producer) for topic, producer in (
            (topics.REFERENCE, 'trajectory_server'), (topics.FEEDFORWARD, 'ilc_learner'),
            (topics.TRIAL_START, 'ilc_orchestrator'), (topics.SLIDER_STATE, 'slider_sim'))}
        # The pending start, reference and feed-forwards; its attempt (the seq of the
        # trial/start) is the armed one's: states and commands carry it,
        # "<k>.<seq>:<tag>"; states of another attempt are dropped.
        self._desk = ArmingDesk(keyed=self._key is not None)
        self._ff = self._desk.feedforwards
        self.late_states = 0                      # dropped this trial (another attempt)
        # The joints, in order: the reference, feed-forward and states must name them.
        self._joints = tuple(p[JOINT_NAMES_SPEC.name])
        self._joint_list = list(self._joints)
        # The trial logic, with one MRASFeedforward per joint for the node's life (LFFC
        # phase: trial/start says which trials), so its parameters carry over from one
        # LFFC trial to the next.
        try:
            self._tc = build_trial_controller(p)
        except ValueError as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._lffcs = self._tc.lffcs
        per_joint = [joint_values(p, j) for j in self._joints]
        self._lffc_every = p['lffc_publish_every']
        # One joint: the scalar fast path (a float per state, no array).
        self._one = len(self._joints) == 1
        self._ff_conflict_log = Throttle(period_s=1.0, burst=3)
        self.ignored_states = 0                   # states while no trial was armed
        self._create_endpoints(stream_in_process)
        gains = ', '.join(f"{j}: Kp {q['kp_a_per_m']} A/m, Kd {q['kd_as_per_m']} A·s/m"
                          for j, q in zip(self._joints, per_joint))
        self.get_logger().info(f'ready: {gains}; LFFC in the trials trial/start marks LFFC '
                               f'({", ".join(str(lf.settings) for lf in self._lffcs)})')

    def _create_endpoints(self, stream_in_process: bool) -> None:
        """The publishers and subscriptions (no ``slider/state`` one when the composed
        host streams the states in the process).
        """
        self._motors = [topics.motor_name(j) for j in self._joints]   # command names
        self._cmd_pub = self.create_publisher(JointState, topics.SLIDER_COMMAND,
                                              qos.SAMPLE_WRITER)
        self._data_pub = self.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._lffc_pub = self.create_publisher(LffcParameters, topics.LFFC_PARAMETERS,
                                               qos.LFFC_PARAMETERS)
        self._subscribe_steering()
        # The hot path takes and sends serialized JointStates (joint_state_cdr: rclpy's
        # message conversion costs several times the codec's per sample).
        self._stream_in_process = stream_in_process
        if not stream_in_process:
            self.create_subscription(JointState, topics.SLIDER_STATE, self._on_state,
                                     qos.STREAM, raw=True)

    # ------------------------------------------------------ once per trial
    def wrap_stream_publisher(self, wrap: Callable[[Any], Any]) -> None:
        """Publish the commands through ``wrap(command publisher)`` from now on (the
        composed host's record tap, :meth:`ilc_composition.record_tap.RecordTap.tap`).
        """
        self._cmd_pub = wrap(self._cmd_pub)

    def in_process_stream_handler(self) -> Callable[[bytes], None]:
        """The handler of one serialized state, for the composed host to call with the
        states of the plant in its process (:mod:`ilc_composition.intra_process`); only
        for a node built with ``stream_in_process`` (else each would come twice).
        """
        if not self._stream_in_process:
            raise RuntimeError('pd_controller takes its states over DDS: build it with '
                               'stream_in_process=True to hand them over in the process')
        return self._on_state

    def _publish_trial_data(self) -> None:
        rec = self._tc.record()
        c = rec.health
        peaks = report.error_peaks(self._joints, rec.signals['e'])
        peak = max(peaks.values())  # the overall max|e|: the largest over the joints
        sec, nanosec = report.trial_stamp(self._tc.n_samples, self._tc.dt_ns)
        health = c.health()
        self._data_pub.publish(trial_data_msg(RCLPY, rec.trial, rec.phase, rec.dt, rec.signals,
                                              health, self._key, Time(sec=sec, nanosec=nanosec),
                                              self._joints))
        self._diag_pub.publish(lockstep_diagnostics(
            rec.trial, rec.phase, health, peak, self.get_clock().now().to_msg(),
            ','.join(self._joints), peaks, report.diagnostic_counts(
                self._ff.refused(rec.trial), self._ff.repeated(rec.trial), self.late_states,
                sum(log.count for log in self._refused.values()))))
        self._ff.trial_done(rec.trial)
        if rec.phase is Phase.LFFC:
            self.get_logger().info(f'trial {rec.trial}: LFFC parameters at the end: '
                                   f'{self._lffc_text()}')
        if not self._one:
            peak_text = ', '.join(f'{j} {v:.3e} m' for j, v in peaks.items())
            self.get_logger().info(f'trial {rec.trial}: max |e| per joint: {peak_text}')
        # One call site per severity: rclpy refuses a second severity at one site.
        level, text = report.done_message(rec.trial, peak, c)
        if level == 'info':
            self.get_logger().info(text)
        elif level == 'warn':
            self.get_logger().warn(text)
        else:
            self.get_logger().error(text)

    # ------------------------------------------------------------ hot path
    def _on_state(self, data: bytes) -> None:
        """A serialized ``slider/state`` JointState (positions [m], velocities [m/s],
        forces [N], stamped with sample n's time): answer with command n.
        """
        tc = self._tc
        if not tc.active:
            self.ignored_states += 1
            return
        try:
            msg = joint_state_cdr.decode(data)
        except joint_state_cdr.JointStateCdrError as exc:
            self._refuse_state(f'{topics.SLIDER_STATE}: malformed JointState: {exc}')
            return
        if msg.name != self._joint_list:
            self._refuse_state(f'{topics.SLIDER_STATE} names joints {list(msg.name)}, the '
                               f"controller's joint_names are {self._joint_list}")
            return
        stamp_ns = msg.sec * _NS_PER_S + msg.nanosec
        attempt = sample_attempt(msg.frame_id)
        if attempt and attempt != self._desk.attempt:
            self._late_state(msg.frame_id, stamp_ns)
            return
        if self._key is not None and not self._authentic(msg, stamp_ns):
            return
        n = tc.next_sample
        if self._one:
            u = tc.receive_one(stamp_ns, msg.position, msg.velocity)
        else:
            u = tc.receive(stamp_ns, msg.position, msg.velocity)
        if tc.faults:
            self._log_faults(tc.faults)
        if u is None:
            return
        self._send(msg.sec, msg.nanosec, stamp_ns, u)
        m = tc.next_sample
        if m == n:
            return                    # a duplicate, answered again
        if tc.lffc_on and (m == tc.n_samples or m % self._lffc_every == 0):
            self._publish_lffc_parameters(m)
        if not tc.active:
            self._publish_trial_data()

    def _send(self, sec: int, nanosec: int, stamp_ns: int, u) -> None:
        """Publish command u [A] (a float for one joint, else one per joint) for the
        state stamped (sec, nanosec) = ``stamp_ns`` [ns] (tagged with the key): a
        JointState with the motors' names and effort only.
        """
        key = self._key
        k = self._tc.trial
        a = self._desk.attempt
        if self._one:
            currents = [u]
            tag = None if key is None else key.command_tag(k, stamp_ns, u, a)
        else:
            currents = u.tolist()
            tag = None if key is None else key.joints_command_tag(k, stamp_ns, currents, a)
        self._cmd_pub.publish(joint_state_cdr.encode(
            sec, nanosec, sample_frame_id(k, tag, a), self._motors, (), (), currents))

    def _authentic(self, msg: joint_state_cdr.JointStateSample, stamp_ns: int) -> bool:
        """The state carries the graph key's tag for this trial (else refused, logged)."""
        key = self._key
        tag = sample_tag(msg.frame_id)
        try:
            if self._one:
                ok = key.state_ok(tag, self._tc.trial, stamp_ns, msg.position[0],
                                  msg.velocity[0], msg.effort[0], self._desk.attempt)
            else:
                ok = key.joints_state_ok(tag, self._tc.trial, stamp_ns, msg.position,
                                        msg.velocity, msg.effort, self._desk.attempt)
        except (IndexError, TypeError, ValueError, struct.error):
            ok = False
        if not ok:
            self._refused[topics.SLIDER_STATE].refuse(
                f'trial {self._tc.trial}, stamp {stamp_ns / 1e9:.6f} s')
        return ok

    def _late_state(self, frame_id: str, stamp_ns: int) -> None:
        """A state of another attempt than the armed one (a late sample of an aborted
        attempt): dropped, never answered or stored, counted (``late_states_dropped``
        in the trial's /diagnostics status).
        """
        self.late_states += 1
        self.get_logger().info(
            f'dropped a state of attempt {sample_attempt(frame_id)} (frame_id '
            f'{frame_id[:24]!r}, stamp {stamp_ns / 1e9:.6f} s): trial {self._tc.trial} runs '
            f'attempt {self._desk.attempt}; {self.late_states} dropped this trial',
            throttle_duration_sec=1.0)

    def _refuse_state(self, what: str) -> None:
        """A state that is malformed or does not name the controller's joints: refused,
        counted bad, logged.
        """
        self._tc.bad_state(what)
        self._log_faults(self._tc.faults)

    def _lffc_text(self) -> str:
        """The LFFC parameters of every joint, for the log."""
        return report.lffc_text(self._joints, self._lffcs)

    def _publish_lffc_parameters(self, m: int) -> None:
        """(a_m, b_m, c_m, d_m) after m samples of this trial's adaptation."""
        self._lffc_pub.publish(lffc_parameters_msg(
            RCLPY, self._tc.trial, m, [lf.parameters for lf in self._lffcs], self._joints))

    # ------------------------------------------------ cold path: faults
    def _log_faults(self, faults: list[StateFault]) -> None:
        """Log the states the trial controller did not expect (one call site per kind:
        rclpy throttles per call site and refuses a second severity at one).
        """
        log = self.get_logger()
        for f in faults:
            if f.kind == 'duplicate':
                log.warn(f.text, throttle_duration_sec=1.0)
            elif f.kind == 'stale':
                log.warn(f.text, throttle_duration_sec=1.0)
            elif f.throttle:
                log.error(f.text, throttle_duration_sec=1.0)
            else:
                log.error(f.text)
        faults.clear()


def main(args: list[str] | None = None) -> int:
    """Run pd_controller; exit code 1 on a bad configuration."""
    return run_node(PDControllerNode, 'pd_controller', args, lockstep=True)


if __name__ == '__main__':
    sys.exit(main())
