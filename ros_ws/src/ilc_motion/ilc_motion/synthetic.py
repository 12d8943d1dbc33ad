"""Write small synthetic ilc-motion trial bags without ROS (tests, demos).

The bags follow docs/ARCHITECTURE.md exactly as the recorder writes them:
rosbag2 version 9, MCAP storage, CDR data serialized with the rosbags
``ROS2_JAZZY`` typestore plus the ``ilc_interfaces`` messages
(:mod:`ilc_motion.interfaces`; their ``ros2msg`` schemas embedded), the typed
messages built by the same :mod:`ilc_motion_common.array_codec` functions as the
nodes use, absolute topic names (:mod:`ilc_motion_common.topics`), receive
timestamps in ns. :func:`write_trial_bag` writes one trial: trial start,
reference, Δu_k, the N + 1 states and N commands interleaved, optional LFFC
parameters, the trial data and Δu_{k+1}.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ilc_motion_common import array_codec as codec

from .bags import (FEEDFORWARD, LFFC_PARAMETERS, REFERENCE, SLIDER_COMMAND, SLIDER_STATE,
                   TRIAL_DATA, TRIAL_START)

__all__ = ['write_trial_bag', 'TOPIC_TYPES']

#: Topic -> ROS 2 type of every topic a trial bag may hold.
TOPIC_TYPES: dict[str, str] = {
    TRIAL_START: codec.TRIAL_START_TYPE,
    REFERENCE: 'trajectory_msgs/msg/JointTrajectory',
    FEEDFORWARD: codec.FEEDFORWARD_TYPE,
    SLIDER_STATE: 'sensor_msgs/msg/JointState',
    SLIDER_COMMAND: 'sensor_msgs/msg/JointState',
    LFFC_PARAMETERS: codec.LFFC_PARAMETERS_TYPE,
    TRIAL_DATA: codec.TRIAL_DATA_TYPE,
}


class _Msgs:
    """Message builders on the rosbags Jazzy + ilc_interfaces typestore (also the
    :class:`~ilc_motion_common.array_codec.MessageFactory` of the typed ones).
    """

    def __init__(self) -> None:
        from .interfaces import typestore
        self.ts = typestore()
        self.T = self.ts.types

    def new(self, msgtype: str, **fields: Any) -> Any:
        """A message with ``fields``; the others zero / empty (rosbags needs them all)."""
        cls = self.T[msgtype]
        for name, _ in self.ts.fielddefs[msgtype][1]:
            if name not in fields:
                fields[name] = self._default(cls, name)
        return cls(**fields)

    def _default(self, cls: Any, name: str) -> Any:
        """Zero value of a field (rosbags fielddefs: BASE 1, NAME 2, arrays 3 / 4)."""
        kind, detail = dict(self.ts.fielddefs[cls.__msgtype__][1])[name]
        if kind == 1:
            base = detail[0]
            return '' if base == 'string' else False if base == 'bool' else \
                np.dtype(base).type(0).item()
        if kind == 2:
            return self.new(detail)
        (sub_kind, sub), _count = detail
        if sub_kind == 1 and sub[0] not in ('string', 'bool'):
            return np.array([], dtype=np.dtype(sub[0]))
        return []

    def floats(self, values: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(values, dtype=np.float64)

    def cdr(self, msg: Any) -> bytes:
        """CDR bytes as DDS delivers them: padded to a multiple of 4 bytes, the padding
        counted in the encapsulation options (XCDR; a message ending in a uint8, such as
        TrialStart, is 1-3 bytes longer on the wire than rosbags serializes it).
        """
        data = bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))
        pad = -len(data) % 4
        if pad:
            data = data[:3] + bytes([data[3] | pad]) + data[4:] + bytes(pad)
        return data

    def time(self, ns: int) -> Any:
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return self.T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)

    def header(self, ns: int) -> Any:
        return self.T['std_msgs/msg/Header'](stamp=self.time(ns), frame_id='')

    def joint_state(self, stamp_ns: int, name: str, position: Sequence[float] = (),
                    velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> Any:
        f = np.float64
        return self.T['sensor_msgs/msg/JointState'](
            header=self.header(stamp_ns), name=[name], position=np.array(position, f),
            velocity=np.array(velocity, f), effort=np.array(effort, f))

    def trial_start(self, k: int, n_samples: int, phase: int) -> Any:
        """``trial/start`` k, seq = k + 1, N, phase (no tag)."""
        return codec.trial_start_msg(self, codec.TrialStart(k, k + 1, n_samples, phase))

    def feedforward(self, k: int, values: np.ndarray) -> Any:
        return codec.feedforward_msg(self, codec.Feedforward(k, values))

    def reference(self, dt: float, r: np.ndarray, rd: np.ndarray, rdd: np.ndarray) -> Any:
        point_t = self.T['trajectory_msgs/msg/JointTrajectoryPoint']
        dur_t = self.T['builtin_interfaces/msg/Duration']
        dt_ns = int(round(dt * 1e9))
        pts = []
        for n in range(r.size):
            sec, nsec = divmod(n * dt_ns, 1_000_000_000)
            pts.append(point_t(positions=np.array([r[n]]), velocities=np.array([rd[n]]),
                               accelerations=np.array([rdd[n]]), effort=np.array([], float),
                               time_from_start=dur_t(sec=sec, nanosec=nsec)))
        return self.T['trajectory_msgs/msg/JointTrajectory'](
            header=self.header(0), joint_names=['slider'], points=pts)


def write_trial_bag(path: Path | str, k: int, r: np.ndarray, y: np.ndarray, dt: float = 1e-3,
                    *, delta_u: np.ndarray | None = None, next_delta_u: np.ndarray | None = None,
                    u_fb: np.ndarray | None = None, u_lffc: np.ndarray | None = None,
                    lffc_parameters: Sequence[tuple[float, Sequence[float]]] | None = None,
                    start_ns: int = 1_700_000_000_000_000_000, wall_duration_s: float = 0.5,
                    trial_data: bool = True, n_states: int | None = None,
                    phase: int | None = None) -> Path:
    """Write one trial bag (directory ``path``, must not exist).

    Args:
        k: trial index.
        r, y: reference and measured position, N values [m] (y may have N + 1
            values; else the end state repeats y[N-1]).
        dt: sample time [s].
        delta_u, next_delta_u: Δu_k and Δu_{k+1} [A] (zeros / not written if None).
        u_fb, u_lffc: PD and LFFC currents [A] for the trial data (u_lffc adds the signal).
        lffc_parameters: (trial time [s], (a_m, b_m, c_m, d_m)) messages on
            ``lffc/parameters``, received when the state at that time is.
        start_ns: receive time of the first message [ns since the epoch].
        wall_duration_s: receive-time span of the states [s].
        trial_data: write ``ilc/trial_data`` at the end.
        n_states: write only the first n_states states and commands (a trial that
            broke off; default all N + 1 states).
        phase: the trial's phase (``array_codec.PHASE_*``) in its start and trial data;
            default LFFC with ``u_lffc``, else PD for k = 0 and ILC after (the
            experiment plan's rule).

    Returns:
        The bag directory.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    m = _Msgs()
    r = np.asarray(r, dtype=np.float64)
    n_samples = r.size
    y = np.asarray(y, dtype=np.float64)
    y_states = y if y.size == n_samples + 1 else np.append(y, y[-1])
    rd = np.gradient(r, dt)
    rdd = np.gradient(rd, dt)
    du = np.zeros(n_samples) if delta_u is None else np.asarray(delta_u, dtype=np.float64)
    ufb = np.zeros(n_samples) if u_fb is None else np.asarray(u_fb, dtype=np.float64)
    step_ns = int(wall_duration_s * 1e9 / max(n_samples, 1))
    params = sorted(lffc_parameters or [], key=lambda p: p[0])
    if phase is None:
        phase = (codec.PHASE_LFFC if u_lffc is not None
                 else codec.PHASE_PD if k == 0 else codec.PHASE_ILC)

    path = Path(path)
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        topics = list(TOPIC_TYPES)
        if not params:
            topics.remove(LFFC_PARAMETERS)
        conns = {t: writer.add_connection(t, TOPIC_TYPES[t], typestore=m.ts) for t in topics}

        def put(topic: str, ns: int, msg: Any) -> None:
            writer.write(conns[topic], ns, m.cdr(msg))

        put(TRIAL_START, start_ns, m.trial_start(k, n_samples, phase))
        put(REFERENCE, start_ns + 1, m.reference(dt, r, rd, rdd))
        put(FEEDFORWARD, start_ns + 2, m.feedforward(k, du))
        t0 = start_ns + 1000
        _put_samples(put, m, k, t0, step_ns, dt, n_samples + 1 if n_states is None
                     else n_states, y_states, params, ufb + du + (0.0 if u_lffc is None
                                                                  else u_lffc))
        end = t0 + (n_samples + 1) * step_ns
        if trial_data:
            sig = _trial_signals(dt, r, y_states[:n_samples], ufb, du, u_lffc)
            put(TRIAL_DATA, end, codec.trial_data_msg(m, k, phase, dt, sig, codec.Health()))
        if next_delta_u is not None:
            put(FEEDFORWARD, end + 1, m.feedforward(k + 1, next_delta_u))
    finally:
        writer.close()
    return path


def _put_samples(put: Callable[[str, int, Any], None], m: Any, k: int, t0: int,
                 step_ns: int, dt: float, count: int, y_states: np.ndarray,
                 params: Sequence[tuple[float, Sequence[float]]], u: np.ndarray) -> None:
    """States 0 .. count-1 (position ``y_states`` [m]) received every ``step_ns`` from
    ``t0`` [ns], each with the LFFC parameters due by then and its command ``u`` [A]
    (none after the last sample).
    """
    dt_ns = int(round(dt * 1e9))
    p_i = 0
    for n in range(count):
        recv = t0 + n * step_ns
        put(SLIDER_STATE, recv, m.joint_state(n * dt_ns, 'slider', [y_states[n]],
                                                 [0.0], [0.0]))
        while p_i < len(params) and params[p_i][0] <= n * dt + 1e-12:
            put(LFFC_PARAMETERS, recv + 1, codec.lffc_parameters_msg(m, k, n, params[p_i][1]))
            p_i += 1
        if n < u.size:
            put(SLIDER_COMMAND, recv + 2, m.joint_state(n * dt_ns, 'slider_motor',
                                                            effort=[float(u[n])]))


def _trial_signals(dt: float, r: np.ndarray, y: np.ndarray, ufb: np.ndarray,
                   du: np.ndarray, u_lffc: np.ndarray | None) -> dict[str, np.ndarray]:
    """The trial data's signals: t [s], r, y, v (0), e = r − y [m], u_fb, u_ff (Δu),
    u_lffc (when given) and u [A].
    """
    n = r.size
    sig = {'t': np.arange(n) * dt, 'r': r, 'y': y, 'v': np.zeros(n), 'e': r - y,
           'u_fb': ufb, 'u_ff': du}
    if u_lffc is not None:
        sig['u_lffc'] = np.asarray(u_lffc, dtype=np.float64)
    sig['u'] = ufb + du + (0.0 if u_lffc is None else sig['u_lffc'])
    return sig
