"""pd_controller: PD feedback plus learned feed-forward, in lockstep with slider_sim.

u_n = Kp·e_n + Kd·ė_n + u_ff[n] [A], e = r − y, ė = ṙ − v (thin adapter over
:class:`ilc_controller.pd.PDController`), where the feed-forward u_ff is

- Δu_k[n], the learner's feed-forward tagged k, in trial 0 (PD only, Δu_0 = 0) and
  in every trial k > ``lffc_trials`` (ILC + PD);
- u_lffc[n], the MRAS-based learning feed-forward (paper section 3,
  :class:`ilc_controller.lffc.MRASFeedforward`) in the LFFC trials
  1 ≤ k ≤ ``lffc_trials``: u_lffc = a_m·r̈ + b_m·ṙ + c_m·tanh(slope·ṙ) + d_m with the
  reference inputs computed once per trial at arming, and the parameters adapted
  each sample with the PD output (θ += dt·γ·φ·u_fb). The parameters persist from
  one LFFC trial to the next (in this process). Δu_k tagged k is still needed to
  arm the trial (unchanged protocol) but is not applied.

Topics (relative names, see docs/ARCHITECTURE.md):
- sub ``reference`` (latched JointTrajectory): r, ṙ and N, dt.
- sub ``ilc/feedforward`` (latched Float64MultiArray): Δu_k tagged ``trial=<k>``.
- sub ``trial/start`` (UInt32MultiArray ``[k, seq, N]``): reset the buffers for trial k.
- sub ``slider/state`` (JointState): answer state n with command n (same stamp).
- pub ``slider/command`` (JointState, effort [i] A).
- pub ``ilc/trial_data`` (latched Float64MultiArray): the whole trial k after sample N−1,
  its label ending in the lockstep counters ``valid=1;lost=0;dup=0;stale=0;bad=0``
  (:mod:`ilc_motion_common.lockstep`). ``u_ff`` is the feed-forward applied. An LFFC
  trial adds ``;lffc=1`` to the label and the signals ``u_lffc``, ``lffc_a_m``,
  ``lffc_b_m``, ``lffc_c_m``, ``lffc_d_m`` (the parameters used at each sample,
  A·s²/m, A·s/m, A, A) after the standard ones.
- pub ``lffc/parameters`` (latched Float64MultiArray, LFFC trials only): (a_m, b_m,
  c_m, d_m) after m samples of adaptation (the ones sample m uses), label
  ``trial=<k>;sample=<m>;names=a_m,b_m,c_m,d_m``, every ``lffc_publish_every``
  samples and at the end of the trial (m = N: the parameters the next LFFC trial
  starts with).

Faults are detected on the cold path only (the expected state costs one stamp
compare and one finiteness test): a state with a gap in its stamp (lost states),
a duplicate, a stale state or a bad state (non-finite, missing values, stamp off
the n·dt grid) is counted, logged, and never integrated silently; a trial with
lost samples (NaN in its data) is marked ``valid=0``. A feed-forward tagged for
another trial than the pending one is held for that trial and never displaces the
one the pending trial needs (one Δu per tag, the newest few tags). A feed-forward
whose magnitude exceeds ``current_limit_a`` is refused.

With ``graph_key_file`` set (the orchestrator sets it), every input that steers the
machine (reference, feed-forward, ``trial/start``, state) must carry the graph key's
tag (:mod:`ilc_motion_common.graph_auth`); others are refused with an error naming
the topic's other publishers. Commands and trial data are tagged.
"""
from __future__ import annotations

import array
import math
import struct
import sys

import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt32MultiArray
from trajectory_msgs.msg import JointTrajectory

from ilc_controller.lffc import PARAMETER_NAMES, LFFCSettings, MRASFeedforward
from ilc_controller.pd import PDController
from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import CodecError, decode_feedforward, encode_trial
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_auth import sample_frame_id, sample_tag
from ilc_motion_common.graph_guard import (KEY_PARAM_SPEC, RefusalLog, checked_multiarray,
                                           load_node_key, read_trial_start, sign_multiarray)
from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
from ilc_motion_common.lockstep import LockstepCounters
from ilc_motion_common.messages import to_multiarray
from ilc_motion_common.params import ParameterError, ParamSpec, declare_parameters
from ilc_motion_common.reference_msg import (ReferenceArrays, ReferenceAuthError,
                                               ReferenceMessageError, reference_from_msg)

_LFFC = LFFCSettings()  # the LFFC defaults (ilc_controller.lffc)

#: Parameters of pd_controller: the one home of their defaults (config/pd_controller.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('kp_a_per_m', 207.8, 'proportional gain Kp [A/m]', 0.0, 1e9),
    ParamSpec('kd_as_per_m', 4.10, 'derivative gain Kd [A·s/m]', 0.0, 1e9),
    ParamSpec('lffc_trials', 0, 'trials 1..lffc_trials run LFFC + PD (MRAS learning '
              'feed-forward replaces Δu_k; its parameters carry over); trial 0 is PD only, '
              'later trials PD + Δu_k (0 = no LFFC)', 0, 1_000_000),
    ParamSpec('lffc_gain_acceleration', _LFFC.gain_acceleration,
              'LFFC adaptation gain γ_a of the normalised acceleration parameter [1/s] '
              '(0 freezes it)', 0.0, 1e9),
    ParamSpec('lffc_gain_velocity', _LFFC.gain_velocity,
              'LFFC adaptation gain γ_b of the normalised viscous parameter [1/s]', 0.0, 1e9),
    ParamSpec('lffc_gain_coulomb', _LFFC.gain_coulomb,
              'LFFC adaptation gain γ_c of the Coulomb parameter [1/s]', 0.0, 1e9),
    ParamSpec('lffc_gain_bias', _LFFC.gain_bias,
              'LFFC adaptation gain γ_d of the constant (bias) parameter [1/s]', 0.0, 1e9),
    ParamSpec('lffc_acceleration_scale_mps2', _LFFC.acceleration_scale_mps2,
              'LFFC regressor scale r̈_s: typical reference acceleration [m/s²]', 1e-9, 1e9),
    ParamSpec('lffc_velocity_scale_mps', _LFFC.velocity_scale_mps,
              'LFFC regressor scale ṙ_s: typical reference velocity [m/s]', 1e-9, 1e9),
    ParamSpec('lffc_coulomb_slope_s_per_m', _LFFC.coulomb_slope_s_per_m,
              'slope of the LFFC Coulomb regressor tanh(slope·ṙ) [s/m] (paper eq. 1: 1000)',
              1e-9, 1e9),
    ParamSpec('lffc_publish_every', 100, 'samples between lffc/parameters messages in an '
              'LFFC trial (one more at its end)', 1, 1_000_000_000),
    ParamSpec('current_limit_a', DEFAULT_CURRENT_LIMIT_A, 'refuse a feed-forward with '
              '|Δu| above this motor current [A] (the drive limit, as slider_sim\'s; '
              '0 = none)', 0.0, 1e9),
    KEY_PARAM_SPEC,
)

#: Feed-forwards held at once, one per trial tag (the newest tags are kept).
_FEEDFORWARDS_HELD = 4

_NS_PER_S = 1_000_000_000


class PDControllerNode(Node):
    """Answers every plant state of a trial with a command and records the trial."""

    def __init__(self) -> None:
        super().__init__('pd_controller')
        p = declare_parameters(self, PARAMETERS)
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._current_limit = p['current_limit_a'] or math.inf
        self._refused = {topic: RefusalLog(self, topic, producer) for topic, producer in (
            (topics.REFERENCE, 'trajectory_server'), (topics.FEEDFORWARD, 'ilc_learner'),
            (topics.TRIAL_START, 'ilc_orchestrator'), (topics.SLIDER_STATE, 'slider_sim'))}
        self._start_seq = 0                       # seq of the last trial/start accepted
        self._pd = PDController(p['kp_a_per_m'], p['kd_as_per_m'])
        # LFFC mode (trials 1..lffc_trials): one MRASFeedforward for the node's life,
        # so its parameters carry over from one LFFC trial to the next.
        self._lffc_trials = p['lffc_trials']
        self._lffc: MRASFeedforward | None = None
        if self._lffc_trials > 0:
            try:
                self._lffc = MRASFeedforward(LFFCSettings(
                    gain_acceleration=p['lffc_gain_acceleration'],
                    gain_velocity=p['lffc_gain_velocity'],
                    gain_coulomb=p['lffc_gain_coulomb'],
                    gain_bias=p['lffc_gain_bias'],
                    acceleration_scale_mps2=p['lffc_acceleration_scale_mps2'],
                    velocity_scale_mps=p['lffc_velocity_scale_mps'],
                    coulomb_slope_s_per_m=p['lffc_coulomb_slope_s_per_m']))
            except ValueError as exc:
                raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._lffc_every = p['lffc_publish_every']
        self._lffc_on = False                     # the active trial is an LFFC trial
        self._lffc_rd: list[float] = []           # reference inputs of the LFFC trial
        self._lffc_rdd: list[float] = []
        self._u_lffc = np.empty(0)
        self._lffc_theta: list[tuple[float, ...]] = []  # normalised θ used at sample n
        self._ref: ReferenceArrays | None = None  # latest reference
        # The active trial's reference (python lists: cheapest per-sample indexing).
        self._n_samples = 0
        self._dt = 0.0
        self._dt_ns = 0
        self._r = np.empty(0)
        self._r_list: list[float] = []
        self._rd_list: list[float] = []
        # Feed-forwards Δu_k by tag k (the newest _FEEDFORWARDS_HELD tags).
        self._ff: dict[int, np.ndarray] = {}
        self._trial_ff = np.empty(0)
        self._ff_list: list[float] = []
        # Trial state.
        self._pending_trial: int | None = None   # trial/start seen, not yet armed
        self._trial = -1
        self._active = False
        self._next = 0                            # next sample to answer
        self._y = self._v = self._u_fb = self._u = np.empty(0)
        self.ignored_states = 0
        self.counters = LockstepCounters()        # this trial's unexpected states
        self._faults_logged: set[str] = set()

        self._cmd = JointState()
        self._cmd.name = [topics.MOTOR_JOINT]
        self._cmd_pub = self.create_publisher(JointState, topics.SLIDER_COMMAND,
                                              qos.SAMPLE_WRITER)
        self._data_pub = self.create_publisher(Float64MultiArray, topics.TRIAL_DATA,
                                               qos.LATCHED)
        self._lffc_pub = None
        self._lffc_msg = Float64MultiArray()
        if self._lffc is not None:
            self._lffc_pub = self.create_publisher(Float64MultiArray, topics.LFFC_PARAMETERS,
                                                   qos.LFFC_PARAMETERS)
            self._lffc_msg.layout.dim = [MultiArrayDimension(label='', size=4, stride=4)]
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos.LATCHED)
        self.create_subscription(Float64MultiArray, topics.FEEDFORWARD, self._on_feedforward,
                                 qos.LATCHED)
        self.create_subscription(UInt32MultiArray, topics.TRIAL_START, self._on_trial_start,
                                 qos.STREAM)
        self.create_subscription(JointState, topics.SLIDER_STATE, self._on_state, qos.STREAM)
        lffc = (f'; LFFC + PD in trials 1..{self._lffc_trials} ({self._lffc.settings})'
                if self._lffc is not None else '; no LFFC')
        self.get_logger().info(f"ready: Kp {p['kp_a_per_m']} A/m, Kd {p['kd_as_per_m']} A·s/m"
                               + lffc)

    # ------------------------------------------------------ once per trial
    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            ref = reference_from_msg(msg, self._key)
        except ReferenceAuthError as exc:
            self._refused[topics.REFERENCE].refuse(str(exc))
            return
        except ReferenceMessageError as exc:
            self.get_logger().error(f'reference rejected: {exc}')
            return
        self._ref = ref
        n = ref.n
        for k in [k for k, ff in self._ff.items() if ff.size != n]:
            self.get_logger().error(f'feed-forward tagged {k} has {self._ff[k].size} '
                                    f'values but the new reference has {n}: dropped')
            del self._ff[k]
        self.get_logger().info(f'reference: {n} samples, dt {ref.dt} s')
        self._try_arm()

    def _on_feedforward(self, msg: Float64MultiArray) -> None:
        held = f'keeping the ones tagged {sorted(self._ff)}'
        checked = checked_multiarray(msg, self._key)
        if checked is None:
            self._refused[topics.FEEDFORWARD].refuse(
                f'label {msg.layout.dim[0].label[:60]!r}' if msg.layout.dim else 'no layout')
            return
        try:
            k, values = decode_feedforward(*checked)
        except CodecError as exc:
            self.get_logger().error(f'feed-forward rejected (malformed: {exc}); {held}')
            return
        if self._ref is not None and values.size != self._ref.n:
            self.get_logger().error(
                f'feed-forward tagged {k} rejected: {values.size} values, the reference has '
                f'{self._ref.n}; {held}')
            return
        if not np.all(np.isfinite(values)):
            self.get_logger().error(f'feed-forward tagged {k} rejected: non-finite values; '
                                    f'{held}')
            return
        peak = float(np.max(np.abs(values), initial=0.0))
        if peak > self._current_limit:
            self.get_logger().error(
                f'feed-forward tagged {k} rejected: max |Δu| {peak:.3e} A exceeds the current '
                f'limit {self._current_limit:g} A (current_limit_a); {held}')
            return
        self._ff[k] = values.copy()
        for old in sorted(self._ff)[:-_FEEDFORWARDS_HELD]:
            del self._ff[old]
        self.get_logger().info(f'feed-forward tagged {k}: {values.size} values, max |Δu| '
                               f'{peak:.3e} A')
        pending = self._pending_trial
        if pending is not None and k != pending:
            self.get_logger().warn(f'feed-forward tagged {k} held; trial {pending} still '
                                   f'waits for the feed-forward tagged {pending}')
        self._try_arm()

    def _on_trial_start(self, msg: UInt32MultiArray) -> None:
        try:
            k, seq, _n = read_trial_start(msg, self._key)
        except ValueError as exc:
            self._refused[topics.TRIAL_START].refuse(str(exc))
            return
        if self._key is not None and seq <= self._start_seq:
            self._refused[topics.TRIAL_START].refuse(f'trial {k}: seq {seq} already used '
                                                     '(a replay)')
            return
        self._start_seq = seq
        if self._active:
            self.get_logger().warn(f'trial {k} starts while trial {self._trial} was at sample '
                                   f'{self._next}: abandoned')
            self._active = False
        self._pending_trial = k
        self._try_arm()

    def _try_arm(self) -> None:
        """Start the pending trial once the reference and Δu tagged k are here."""
        k = self._pending_trial
        if k is None or self._active:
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
        self._trial = k
        self._next = 0
        # Capture this trial's data: later reference / Δu messages apply to the next trial.
        n = ref.n
        self._n_samples, self._dt, self._dt_ns = n, ref.dt, ref.dt_ns
        self._r = ref.position
        self._r_list = ref.position.tolist()
        self._rd_list = ref.velocity.tolist()
        for old in [j for j in self._ff if j < k]:
            del self._ff[old]
        self._trial_ff = ff
        self._ff_list = ff.tolist()
        if self._y.size != n:
            self._y, self._v, self._u_fb, self._u = (np.empty(n) for _ in range(4))
        for buf in (self._y, self._v, self._u_fb, self._u):
            buf.fill(0.0)
        self._lffc_on = self._lffc is not None and 1 <= k <= self._lffc_trials
        if self._lffc_on:
            rd_ff, rdd_ff = self._lffc.reference_inputs(ref.position, ref.velocity,
                                                        ref.acceleration, ref.dt)
            self._lffc_rd, self._lffc_rdd = rd_ff.tolist(), rdd_ff.tolist()
            self._u_lffc = np.zeros(n)
            self._lffc_theta = [(0.0, 0.0, 0.0, 0.0)] * n
            a, b, c, d = self._lffc.parameters
            self.get_logger().info(
                f'trial {k}: LFFC + PD (LFFC trials 1..{self._lffc_trials}): the LFFC '
                f'feed-forward replaces Δu_{k} in this trial (Δu_{k} is not applied); '
                f'start parameters a_m {a:.6g} A·s²/m, b_m {b:.6g} A·s/m, c_m {c:.6g} A, '
                f'd_m {d:.6g} A')
        self.ignored_states = 0
        self.counters.reset()
        self._faults_logged.clear()
        self._active = True
        self.get_logger().info(f'trial {k} armed: {n} samples, feed-forward tagged {k}')

    def _publish_trial_data(self) -> None:
        n = self._n_samples
        signals = {
            't': np.arange(n) * self._dt,
            'r': self._r,
            'y': self._y,
            'v': self._v,
            'e': self._r - self._y,
            'u_fb': self._u_fb,
            'u_ff': self._trial_ff,
            'u': self._u,
        }
        c = self.counters
        fields: dict[str, int] = c.label_fields()
        if self._lffc_on:
            signals['u_ff'] = self._u_lffc
            signals['u_lffc'] = self._u_lffc
            # θ (normalised) -> physical units exactly as MRASFeedforward.parameters does.
            s = self._lffc.settings
            theta = np.array(self._lffc_theta, dtype=np.float64).reshape(n, 4)
            signals['lffc_a_m'] = theta[:, 0] * (1.0 / float(s.acceleration_scale_mps2))
            signals['lffc_b_m'] = theta[:, 1] * (1.0 / float(s.velocity_scale_mps))
            signals['lffc_c_m'] = theta[:, 2].copy()
            signals['lffc_d_m'] = theta[:, 3].copy()
            fields['lffc'] = 1
        self._data_pub.publish(sign_multiarray(
            to_multiarray(*encode_trial(self._trial, signals, fields)), self._key))
        e = signals['e']
        peak = float(np.nanmax(np.abs(e))) if np.any(np.isfinite(e)) else math.nan
        if self._lffc_on:
            a, b, c_m, d = self._lffc.parameters
            self.get_logger().info(
                f'trial {self._trial}: LFFC parameters at the end: a_m {a:.6g} A·s²/m, '
                f'b_m {b:.6g} A·s/m, c_m {c_m:.6g} A, d_m {d:.6g} A')
        if c.valid:
            # One call site per severity: rclpy refuses a second severity at one site.
            text = f'trial {self._trial} done: max |e| {peak:.3e} m; lockstep: {c.summary()}'
            if c.clean:
                self.get_logger().info(text)
            else:
                self.get_logger().warn(text)
        else:
            self.get_logger().error(
                f'trial {self._trial} INVALID (published with valid=0, lost samples are NaN; '
                f'the learner will not learn from it): max |e| {peak:.3e} m over the '
                f'received samples; lockstep: {c.summary()}')

    # ------------------------------------------------------------ hot path
    def _on_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        if not self._active:
            self.ignored_states += 1
            return
        n = self._next
        stamp_ns = stamp.sec * _NS_PER_S + stamp.nanosec
        if self._key is not None and not self._authentic(msg, stamp_ns):
            return
        if stamp_ns != n * self._dt_ns:
            self._unexpected_state(msg, stamp_ns)
            return
        try:
            y = msg.position[0]
            v = msg.velocity[0]
        except IndexError:
            self._bad_state(n, f'{len(msg.position)} position / {len(msg.velocity)} velocity '
                               'values, expected 1 each')
            return
        if self._lffc_on:
            self._on_state_lffc(stamp, stamp_ns, n, y, v)
            return
        u_fb = self._pd.command(self._r_list[n] - y, self._rd_list[n] - v)
        u = u_fb + self._ff_list[n]
        if u - u != 0.0:  # NaN or ±inf: y or v not finite (Δu was checked finite)
            self._bad_state(n, f'non-finite position {y!r} m / velocity {v!r} m/s')
            return
        self._send(stamp, stamp_ns, u)
        self._y[n] = y
        self._v[n] = v
        self._u_fb[n] = u_fb
        self._u[n] = u
        self._next = n + 1
        if n + 1 == self._n_samples:
            self._active = False
            self._publish_trial_data()

    def _on_state_lffc(self, stamp, stamp_ns: int, n: int, y: float, v: float) -> None:
        """The hot path of an LFFC trial (state n checked by ``_on_state``):
        u = u_fb + u_lffc, then θ adapts with u_fb (the same order as
        ``slider_sim.plant.simulate_closed_loop(..., lffc=...)``). Kept separate so
        the ILC / PD path pays one bool test for the LFFC mode."""
        u_fb = self._pd.command(self._r_list[n] - y, self._rd_list[n] - v)
        lffc = self._lffc
        u_ff = lffc.feedforward(self._lffc_rd[n], self._lffc_rdd[n])
        u = u_fb + u_ff
        if u - u != 0.0:  # NaN or ±inf: y or v not finite, or the LFFC blew up
            self._bad_state(n, f'non-finite position {y!r} m / velocity {v!r} m/s or LFFC '
                               f'feed-forward {u_ff!r} A')
            return
        self._send(stamp, stamp_ns, u)
        self._y[n] = y
        self._v[n] = v
        self._u_fb[n] = u_fb
        self._u[n] = u
        self._u_lffc[n] = u_ff
        self._lffc_theta[n] = lffc.normalized_parameters   # the θ u_ff used
        lffc.adapt(u_fb, self._dt)
        m = n + 1
        self._next = m
        if m == self._n_samples:
            self._active = False
            self._publish_lffc_parameters(m)
            self._publish_trial_data()
        elif m % self._lffc_every == 0:
            self._publish_lffc_parameters(m)

    def _send(self, stamp, stamp_ns: int, u: float) -> None:
        """Publish command u [A] for the state stamped ``stamp`` (tagged with the key)."""
        cmd = self._cmd
        cmd.header.stamp = stamp
        cmd.effort = [u]
        key = self._key
        cmd.header.frame_id = sample_frame_id(
            self._trial, None if key is None else key.command_tag(self._trial, stamp_ns, u))
        self._cmd_pub.publish(cmd)

    def _authentic(self, msg: JointState, stamp_ns: int) -> bool:
        """The state carries the graph key's tag for this trial (else refused, logged)."""
        try:
            ok = self._key.state_ok(sample_tag(msg.header.frame_id), self._trial, stamp_ns,
                                    msg.position[0], msg.velocity[0], msg.effort[0])
        except (IndexError, TypeError, struct.error):
            ok = False
        if not ok:
            self._refused[topics.SLIDER_STATE].refuse(
                f'trial {self._trial}, stamp {stamp_ns / 1e9:.6f} s')
        return ok

    def _publish_lffc_parameters(self, m: int) -> None:
        """(a_m, b_m, c_m, d_m) after m samples of this trial's adaptation."""
        msg = self._lffc_msg
        msg.layout.dim[0].label = (f'trial={self._trial};sample={m};names='
                                   + ','.join(PARAMETER_NAMES))
        msg.data = array.array('d', self._lffc.parameters)
        self._lffc_pub.publish(msg)

    # ------------------------------------------------ cold path: faults
    def _bad_state(self, n: int, what: str) -> None:
        c = self.counters
        c.bad += 1
        text = (f'trial {self._trial} sample {n}: bad state ({what}): not answered, not '
                f'stored ({c.bad} bad states this trial); waiting for a good state {n}')
        # Each different fault is logged at once (the first few per trial), repeats of a
        # flood are throttled; the count in the trial data label is always exact.
        if what not in self._faults_logged and len(self._faults_logged) < 10:
            self._faults_logged.add(what)
            self.get_logger().error(text)
        else:
            self.get_logger().error(text, throttle_duration_sec=1.0)

    def _unexpected_state(self, msg: JointState, stamp_ns: int) -> None:
        n = self._next
        dt_ns = self._dt_ns
        c = self.counters
        m, off_grid = divmod(stamp_ns, dt_ns)
        if off_grid:
            self._bad_state(n, f'stamp {stamp_ns / 1e9:.9f} s is not a multiple of dt')
            return
        if n > 0 and m == n - 1:
            # A repeat of the state we answered (the plant resends state 0 while our
            # command may have been lost in discovery): answer it again, identically.
            same = (len(msg.position) == 1 and len(msg.velocity) == 1
                    and msg.position[0] == self._y[n - 1] and msg.velocity[0] == self._v[n - 1])
            if not same:
                c.bad += 1
                c.conflicts += 1
                self.get_logger().error(
                    f'trial {self._trial}: a second state {n - 1} with different values '
                    f'(position {list(msg.position)} vs {self._y[n - 1]!r} m): is a second '
                    'plant publishing? Not answered; the trial is marked invalid')
                return
            c.dup += 1
            self._send(msg.header.stamp, stamp_ns, float(self._u[n - 1]))
            if n > 1:  # a resend of state 0 is part of the start-up handshake
                self.get_logger().warn(
                    f'trial {self._trial}: duplicate state {n - 1} answered again with the '
                    f'same command ({c.dup} duplicates this trial)', throttle_duration_sec=1.0)
            return
        if m < n or m >= self._n_samples:
            c.stale += 1
            self.get_logger().warn(
                f'trial {self._trial}: stale state {m} ({stamp_ns / 1e9:.6f} s) ignored, '
                f'expected state {n}; {c.stale} stale this trial', throttle_duration_sec=1.0)
            return
        # m > n: states n .. m−1 never arrived. Never integrate over the gap: mark the
        # lost samples NaN, the trial invalid, and answer state m so the loop goes on.
        lost = m - n
        c.lost += lost
        for buf in (self._y, self._v, self._u_fb, self._u):
            buf[n:m] = np.nan
        if self._lffc_on:
            self._u_lffc[n:m] = np.nan
            self._lffc_theta[n:m] = [(math.nan,) * 4] * lost
        self.get_logger().error(
            f'trial {self._trial}: state {m} arrived while expecting {n}: {lost} state(s) '
            f'lost ({c.lost} this trial); samples {n}..{m - 1} are NaN and the trial will be '
            'published with valid=0 (not learned)')
        self._next = m
        self._on_state(msg)


def main(args: list[str] | None = None) -> int:
    """Run pd_controller; exit code 1 on a bad configuration."""
    return run_node(PDControllerNode, 'pd_controller', args, lockstep=True)


if __name__ == '__main__':
    sys.exit(main())
