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
  :class:`ilc_controller.lffc.MRASFeedforward`, gains ``lffc_*``) in an LFFC phase:
  u_lffc = a_m·r̈ + b_m·ṙ + c_m·tanh(slope·ṙ) + d_m with the
  reference inputs computed once per trial at arming, and the parameters adapted
  each sample with the PD output (θ += dt·γ·φ·u_fb). The parameters persist from
  one LFFC trial to the next (in this process). Δu_k tagged k is still needed to
  arm the trial (unchanged protocol) but is not applied. A start with an unknown
  phase value is refused with an error.

Several joints (``joint_names``, docs/ARCHITECTURE.md "Several joints"): one PD law
and one LFFC per joint (``<joint>.kp_a_per_m`` etc.), decoupled. The reference, the
feed-forward and every state must name exactly these joints, in order (else refused
with an error naming both lists; a state is counted bad); a command carries
``[<joint>_motor ...]`` and one current per joint.

Topics (relative names, see docs/ARCHITECTURE.md):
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

Faults (rules in :mod:`ilc_controller.trial_controller`; cold path only): lost
states, a duplicate, a stale or a bad state (non-finite, missing values, stamp off the
n·dt grid) are counted, logged, never integrated silently; a trial with lost samples
(NaN) is marked invalid (``health.valid`` false). A feed-forward tagged for another
trial than the pending one is held for it and never displaces the one the pending
trial needs (the newest few tags). A feed-forward above ``current_limit_a`` is refused.
One Δu per trial: the first valid feed-forward tagged k stands for trial k (its reruns
included); a different one tagged k later, even with the graph key's tag, is refused,
logged at WARN with the topic's publishers and counted (``feedforwards_refused`` in
the trial's /diagnostics status); the same values again (a latched re-delivery) are
taken as the same Δu_k, counted (``feedforwards_repeated``), not warned about.

Attempts: a trial/start begins an attempt of trial k, its seq the attempt id; the
commands carry it (``header.frame_id`` ``"<k>.<seq>:<tag>"``, the tag covering it,
:mod:`ilc_motion_common.graph_auth`) and a state of another attempt (a late sample of
an aborted attempt, e.g. from a plant that was paused past the trial's deadline) is
dropped and counted (``late_states_dropped`` in /diagnostics); a state naming no
attempt (``"<k>"``, made by hand) is taken as the running attempt's, and with the key
its tag must still cover the running attempt. A rerun of an LFFC
trial starts from that trial's start parameters
(:class:`ilc_controller.trial_controller.TrialController`).

With ``graph_key_file`` set (the orchestrator sets it), every input that steers the
machine (reference, feed-forward, ``trial/start``, state) must carry the graph key's
tag (:mod:`ilc_motion_common.graph_auth`); others are refused with an error naming
the topic's other publishers. Commands and trial data are tagged.
"""
from __future__ import annotations

import hashlib
import math
import struct
import sys
from typing import Any, Callable

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from ilc_interfaces.msg import Feedforward, LffcParameters, TrialData, TrialStart
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ilc_controller.lffc import LFFCSettings, MRASFeedforward
from ilc_controller.pd import PDController
from ilc_controller.trial_controller import Phase, StateFault, TrialController
from ilc_motion_common import joint_state_cdr, qos, topics
from ilc_motion_common.array_codec import (PHASE_NAMES, CodecError, feedforward_authentic,
                                           lffc_parameters_msg, read_feedforward,
                                           read_trial_start, trial_data_msg)
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_auth import sample_attempt, sample_frame_id, sample_tag
from ilc_motion_common.graph_guard import (KEY_PARAM_SPEC, RefusalLog, load_node_key,
                                           received_reference)
from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
from ilc_motion_common.messages import RCLPY, lockstep_diagnostics
from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, ParamSpec,
                                      declare_parameters, joint_values)
from ilc_motion_common.reference_msg import ReferenceArrays
from ilc_motion_common.throttle import Throttle

_LFFC = LFFCSettings()  # the LFFC defaults (ilc_controller.lffc)

#: Parameters of pd_controller: the one home of their defaults (config/pd_controller.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    JOINT_NAMES_SPEC,
    ParamSpec('kp_a_per_m', 207.8, 'proportional gain Kp [A/m]', 0.0, 1e9, per_joint=True),
    ParamSpec('kd_as_per_m', 4.10, 'derivative gain Kd [A·s/m]', 0.0, 1e9, per_joint=True),
    ParamSpec('lffc_gain_acceleration', _LFFC.gain_acceleration,
              'LFFC adaptation gain γ_a of the normalised acceleration parameter [1/s] '
              '(0 freezes it)', 0.0, 1e9, per_joint=True),
    ParamSpec('lffc_gain_velocity', _LFFC.gain_velocity,
              'LFFC adaptation gain γ_b of the normalised viscous parameter [1/s]', 0.0, 1e9,
              per_joint=True),
    ParamSpec('lffc_gain_coulomb', _LFFC.gain_coulomb,
              'LFFC adaptation gain γ_c of the Coulomb parameter [1/s]', 0.0, 1e9,
              per_joint=True),
    ParamSpec('lffc_gain_bias', _LFFC.gain_bias,
              'LFFC adaptation gain γ_d of the constant (bias) parameter [1/s]', 0.0, 1e9,
              per_joint=True),
    ParamSpec('lffc_acceleration_scale_mps2', _LFFC.acceleration_scale_mps2,
              'LFFC regressor scale r̈_s: typical reference acceleration [m/s²]', 1e-9, 1e9,
              per_joint=True),
    ParamSpec('lffc_velocity_scale_mps', _LFFC.velocity_scale_mps,
              'LFFC regressor scale ṙ_s: typical reference velocity [m/s]', 1e-9, 1e9,
              per_joint=True),
    ParamSpec('lffc_coulomb_slope_s_per_m', _LFFC.coulomb_slope_s_per_m,
              'slope of the LFFC Coulomb regressor tanh(slope·ṙ) [s/m] (paper eq. 1: 1000)',
              1e-9, 1e9, per_joint=True),
    ParamSpec('lffc_publish_every', 100, 'samples between lffc/parameters messages in an '
              'LFFC trial (one more at its end)', 1, 1_000_000_000),
    ParamSpec('current_limit_a', DEFAULT_CURRENT_LIMIT_A, 'refuse a feed-forward with '
              "|Δu| above this motor current [A] (the drive limit, as slider_sim's; "
              '0 = none)', 0.0, 1e9),
    KEY_PARAM_SPEC,
)

#: Feed-forwards held at once, one per trial tag (the newest tags are kept).
_FEEDFORWARDS_HELD = 4
#: Trials whose first valid Δu is remembered (its digest), to refuse a different one.
_FEEDFORWARDS_REMEMBERED = 64

_NS_PER_S = 1_000_000_000

#: Phases a trial/start may ask for (PD, ILC and EXCITATION run the same code:
#: u = u_fb + Δu_k).
_PHASES_RUN = tuple(Phase)


def build_trial_controller(p: dict) -> TrialController:
    """The trial logic (PD, LFFC, feed-forward, fault rules, trial signals; pure numpy)
    from declared parameter values: one PD law and one LFFC per joint of
    ``joint_names`` (ValueError on bad gains). The numpy twin of this node.
    """
    per_joint = [joint_values(p, j) for j in p[JOINT_NAMES_SPEC.name]]
    lffcs = [MRASFeedforward(LFFCSettings(
        gain_acceleration=q['lffc_gain_acceleration'],
        gain_velocity=q['lffc_gain_velocity'],
        gain_coulomb=q['lffc_gain_coulomb'],
        gain_bias=q['lffc_gain_bias'],
        acceleration_scale_mps2=q['lffc_acceleration_scale_mps2'],
        velocity_scale_mps=q['lffc_velocity_scale_mps'],
        coulomb_slope_s_per_m=q['lffc_coulomb_slope_s_per_m'])) for q in per_joint]
    pds = [PDController(q['kp_a_per_m'], q['kd_as_per_m']) for q in per_joint]
    return TrialController(pds, lffcs, p['current_limit_a'] or math.inf,
                           tuple(p[JOINT_NAMES_SPEC.name]))


class PDControllerNode(Node):
    """Answers every plant state of a trial with a command and records the trial."""

    def __init__(self, stream_in_process: bool = False) -> None:
        """``stream_in_process``: take no ``slider/state`` over DDS; the composed host
        hands this node the states of the plant in its process
        (:meth:`in_process_stream_handler`).
        """
        super().__init__('pd_controller')
        p = declare_parameters(self, PARAMETERS)
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._current_limit = p['current_limit_a'] or math.inf
        self._refused = {topic: RefusalLog(self, topic, producer) for topic, producer in (
            (topics.REFERENCE, 'trajectory_server'), (topics.FEEDFORWARD, 'ilc_learner'),
            (topics.TRIAL_START, 'ilc_orchestrator'), (topics.SLIDER_STATE, 'slider_sim'))}
        self._start_seq = 0                       # seq of the last trial/start accepted
        # The armed attempt: the seq of the trial/start that began it (states and
        # commands carry it, "<k>.<seq>:<tag>"); states of another attempt are dropped.
        self._attempt = 0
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
        self._ref: ReferenceArrays | None = None  # latest reference
        # Feed-forwards Δu_k by tag k (the newest _FEEDFORWARDS_HELD tags).
        self._ff: dict[int, np.ndarray] = {}
        # The digest of the first valid Δu_k by tag k, and the different ones refused.
        self._ff_first: dict[int, bytes] = {}
        self._ff_conflicts: dict[int, int] = {}
        self._ff_repeats: dict[int, int] = {}     # the same Δu_k again, by tag k
        self._ff_conflict_log = Throttle(period_s=1.0, burst=3)
        self._pending_trial: int | None = None   # trial/start seen, not yet armed
        self._pending_phase = Phase.PD            # its phase (TrialStart.phase)
        self.ignored_states = 0                   # states while no trial was armed

        self._motors = [topics.motor_name(j) for j in self._joints]   # command names
        self._cmd_pub = self.create_publisher(JointState, topics.SLIDER_COMMAND,
                                              qos.SAMPLE_WRITER)
        self._data_pub = self.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._lffc_pub = self.create_publisher(LffcParameters, topics.LFFC_PARAMETERS,
                                               qos.LFFC_PARAMETERS)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos.LATCHED_READER)
        self.create_subscription(Feedforward, topics.FEEDFORWARD, self._on_feedforward,
                                 qos.LATCHED_READER)
        self.create_subscription(TrialStart, topics.TRIAL_START, self._on_trial_start,
                                 qos.STREAM)
        # The hot path takes and sends serialized JointStates (joint_state_cdr: rclpy's
        # message conversion costs several times the codec's per sample).
        self._stream_in_process = stream_in_process
        if not stream_in_process:
            self.create_subscription(JointState, topics.SLIDER_STATE, self._on_state,
                                     qos.STREAM, raw=True)
        gains = ', '.join(f"{j}: Kp {q['kp_a_per_m']} A/m, Kd {q['kd_as_per_m']} A·s/m"
                          for j, q in zip(self._joints, per_joint))
        self.get_logger().info(f'ready: {gains}; LFFC in the trials trial/start marks LFFC '
                               f'({", ".join(str(lf.settings) for lf in self._lffcs)})')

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

    def _on_reference(self, msg: JointTrajectory) -> None:
        ref = received_reference(self, msg, self._key, self._joints,
                                 self._refused[topics.REFERENCE])
        if ref is None:
            return
        self._ref = ref
        n = ref.n
        for k in [k for k, ff in self._ff.items() if ff.shape[1] != n]:
            self.get_logger().error(f'feed-forward tagged {k} has {self._ff[k].shape[1]} '
                                    f'values per joint but the new reference has {n}: dropped')
            del self._ff[k]
        self.get_logger().info(f'reference: {n} samples, dt {ref.dt} s')
        self._try_arm()

    def _on_feedforward(self, msg: Feedforward) -> None:
        held = f'keeping the ones tagged {sorted(self._ff)}'
        if not feedforward_authentic(msg, self._key):
            self._refused[topics.FEEDFORWARD].refuse(
                f'trial {msg.trial}, frame_id {msg.header.frame_id[:40]!r}')
            return
        try:
            ff = read_feedforward(msg)
            k, values = ff.trial, ff.values
        except CodecError as exc:
            self.get_logger().error(f'feed-forward rejected (malformed: {exc}); {held}')
            return
        if ff.joint_names != self._joints:
            self.get_logger().error(f'feed-forward tagged {k} rejected: its joint_names '
                                    f"{list(ff.joint_names)} are not the controller's "
                                    f'joint_names {self._joint_list}; {held}')
            return
        try:
            peak = self._tc.check_feedforward(values, None if self._ref is None else self._ref.n)
        except ValueError as exc:
            self.get_logger().error(f'feed-forward tagged {k} rejected: {exc}; {held}')
            return
        if not self._first_feedforward(k, values):
            return
        self._ff[k] = values.copy()
        for old in sorted(self._ff)[:-_FEEDFORWARDS_HELD]:
            del self._ff[old]
        self.get_logger().info(f'feed-forward tagged {k}: {values.shape[1]} values'
                               + (f' x {values.shape[0]} joints' if not self._one else '')
                               + f', max |Δu| {peak:.3e} A')
        pending = self._pending_trial
        if pending is not None and k != pending:
            self.get_logger().warn(f'feed-forward tagged {k} held; trial {pending} still '
                                   f'waits for the feed-forward tagged {pending}')
        self._try_arm()

    def _first_feedforward(self, k: int, values: np.ndarray) -> bool:
        """Δu_k ``values`` [A] is the first valid one tagged k, or the same values
        again; a different one is refused (False: counted, logged at WARN).
        """
        digest = hashlib.blake2b(values.tobytes(), digest_size=16).digest()
        first = self._ff_first.get(k)
        if first is None:
            self._ff_first[k] = first = digest
            for old in sorted(self._ff_first)[:-_FEEDFORWARDS_REMEMBERED]:
                del self._ff_first[old]
        elif first == digest:   # byte-identical: a latched re-delivery, harmless
            self._ff_repeats[k] = self._ff_repeats.get(k, 0) + 1
            return True
        if first == digest:
            return True
        refused = self._ff_conflicts[k] = self._ff_conflicts.get(k, 0) + 1
        if self._ff_conflict_log.due():
            self.get_logger().warn(
                f'REFUSED a second, different feed-forward tagged {k} (max |Δu| '
                f'{float(np.max(np.abs(values), initial=0.0)):.3e} A; {refused} for trial '
                f'{k}): the first valid Δu_{k} stands; '
                f'{self._refused[topics.FEEDFORWARD].suspects()}')
        return False

    def _on_trial_start(self, msg: TrialStart) -> None:
        try:
            start = read_trial_start(msg, self._key)
        except ValueError as exc:
            self._refused[topics.TRIAL_START].refuse(str(exc))
            return
        k, seq = start.trial, start.seq
        if start.phase not in _PHASES_RUN:
            self.get_logger().error(
                f'trial/start {k} refused: phase {start.phase} '
                f'({PHASE_NAMES.get(start.phase, "unknown")}); pd_controller runs '
                + ', '.join(f'{int(p)} ({PHASE_NAMES[p]})' for p in _PHASES_RUN))
            return
        if self._key is not None and seq <= self._start_seq:
            self._refused[topics.TRIAL_START].refuse(f'trial {k}: seq {seq} already used '
                                                     '(a replay)')
            return
        self._start_seq = seq
        tc = self._tc
        if tc.active:
            self.get_logger().warn(f'trial {k} starts while trial {tc.trial} was at sample '
                                   f'{tc.next_sample}: abandoned')
            tc.abandon()
        self._pending_trial = k
        self._pending_phase = Phase(start.phase)
        self._attempt = seq
        self.late_states = 0
        self._try_arm()

    def _try_arm(self) -> None:
        """Start the pending trial once the reference and Δu tagged k are here."""
        k = self._pending_trial
        if k is None or self._tc.active:
            return
        ref = self._ref
        if ref is None:
            self.get_logger().info(f'trial {k}: waiting for the reference')
            return
        ff = self._ff.get(k)
        if ff is None:
            # info, not warn: the learner's Δu may simply not be here yet (the
            # orchestrator saw it first); a wrong tag arriving is warned in
            # _on_feedforward.
            self.get_logger().info(f'trial {k}: waiting for the feed-forward tagged {k} '
                                   f'(have {sorted(self._ff)}); states are ignored until it '
                                   'arrives')
            return
        self._pending_trial = None
        for old in [j for j in self._ff if j < k]:
            del self._ff[old]
        # The trial captures its data: later reference / Δu messages apply to the next trial.
        phase = self._pending_phase
        try:
            self._tc.arm(k, ref, ff, phase)
        except ValueError as exc:
            self.get_logger().error(f'trial {k} not armed: {exc}')
            return
        if phase is Phase.LFFC:
            self.get_logger().info(
                f'trial {k}: LFFC + PD (phase lffc in trial/start): the LFFC '
                f'feed-forward replaces Δu_{k} in this trial (Δu_{k} is not applied); '
                f'start parameters {self._lffc_text()}')
        self.ignored_states = 0
        self.get_logger().info(f'trial {k} armed: {ref.n} samples, feed-forward tagged {k}, '
                               f'phase {PHASE_NAMES[phase]}')

    def _publish_trial_data(self) -> None:
        rec = self._tc.record()
        signals = rec.signals
        c = rec.health
        e = signals['e']
        peaks = {j: float(np.nanmax(np.abs(row))) if np.any(np.isfinite(row)) else math.nan
                 for j, row in zip(self._joints, e)}
        peak = max(peaks.values())  # the overall max|e|: the largest over the joints
        stamp_ns = self._tc.n_samples * self._tc.dt_ns
        stamp = Time(sec=stamp_ns // _NS_PER_S, nanosec=stamp_ns % _NS_PER_S)
        health = c.health()
        self._data_pub.publish(trial_data_msg(RCLPY, rec.trial, rec.phase, rec.dt, signals,
                                              health, self._key, stamp, self._joints))
        self._diag_pub.publish(lockstep_diagnostics(
            rec.trial, rec.phase, health, peak, self.get_clock().now().to_msg(),
            ','.join(self._joints), peaks,
            {'feedforwards_refused': self._ff_conflicts.get(rec.trial, 0),
             'feedforwards_repeated': self._ff_repeats.get(rec.trial, 0),
             'late_states_dropped': self.late_states,
             'messages_refused': sum(log.count for log in self._refused.values())}))
        for counts in (self._ff_conflicts, self._ff_repeats):
            for old in [j for j in counts if j < rec.trial]:
                del counts[old]
        if rec.phase is Phase.LFFC:
            self.get_logger().info(f'trial {rec.trial}: LFFC parameters at the end: '
                                   f'{self._lffc_text()}')
        if not self._one:
            peak_text = ', '.join(f'{j} {v:.3e} m' for j, v in peaks.items())
            self.get_logger().info(f'trial {rec.trial}: max |e| per joint: {peak_text}')
        if c.valid:
            # One call site per severity: rclpy refuses a second severity at one site.
            text = f'trial {rec.trial} done: max |e| {peak:.3e} m; lockstep: {c.summary()}'
            if c.clean:
                self.get_logger().info(text)
            else:
                self.get_logger().warn(text)
        else:
            self.get_logger().error(
                f'trial {rec.trial} INVALID (published with health.valid false, lost samples are '
                f'NaN; '
                f'the learner will not learn from it): max |e| {peak:.3e} m over the '
                f'received samples; lockstep: {c.summary()}')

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
        if attempt and attempt != self._attempt:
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
        a = self._attempt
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
                                  msg.velocity[0], msg.effort[0], self._attempt)
            else:
                ok = key.joints_state_ok(tag, self._tc.trial, stamp_ns, msg.position,
                                        msg.velocity, msg.effort, self._attempt)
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
            f'attempt {self._attempt}; {self.late_states} dropped this trial',
            throttle_duration_sec=1.0)

    def _refuse_state(self, what: str) -> None:
        """A state that is malformed or does not name the controller's joints: refused,
        counted bad, logged.
        """
        self._tc.bad_state(what)
        self._log_faults(self._tc.faults)

    def _lffc_text(self) -> str:
        """The LFFC parameters of every joint, for the log."""
        parts = []
        for joint, lffc in zip(self._joints, self._lffcs):
            a, b, c, d = lffc.parameters
            parts.append(('' if self._one else f'{joint}: ')
                         + f'a_m {a:.6g} A·s²/m, b_m {b:.6g} A·s/m, c_m {c:.6g} A, '
                         f'd_m {d:.6g} A')
        return '; '.join(parts)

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
