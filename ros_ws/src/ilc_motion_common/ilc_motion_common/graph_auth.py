"""Authentication of the messages that steer the machine (pure Python, no rclpy).

Why: Fast DDS in the PyPI wheels is built without DDS security, and rclpy 7.1.6's
message info carries no publisher GID (only timestamps and sequence numbers), so a
subscriber cannot tell which publisher sent a message. Any node in the domain could
otherwise publish a feed-forward of 1e6 A, a command, or a ``trial/start``.

How: the orchestrator makes a random 256-bit key per run, writes it to a file only
its user can read (:func:`create_key_file`) and gives every node its path in the
parameter ``graph_key_file``. Each steering message then carries a tag: keyed
BLAKE2b(kind | content) with an 8-byte digest, hex (BLAKE2's keyed mode is a MAC;
about a quarter of HMAC-SHA256's cost). A receiver with the key
refuses a message whose tag is missing or wrong. The key never travels over DDS.

Where the tag is: always in ``header.frame_id``:

- ``slider/state``, ``slider/command`` (JointState): ``header.frame_id =
  "<k>:<tag>"`` (``"<k>"`` without a key), k the trial index; the tag covers the
  trial index, the stamp and the values, so a replayed message of another trial is
  refused; with n joints the tag covers the n values of each field
  (:meth:`GraphKey.joints_state_tag`, :meth:`GraphKey.joints_command_tag`, the same
  bytes as the one-joint tags for n = 1). A sample of attempt a > 0 of trial k (the
  seq of the ``trial/start`` that began it; a rerun is a new attempt) has
  ``"<k>.<a>:<tag>"``, the tag covering a too (``attempt=`` of the tag methods), so a
  late sample of an aborted attempt is told from the rerun's. ``reference`` (JointTrajectory):
  ``header.frame_id = "<tag>"``, over dt and every joint's r, ṙ, r̈.
- ``trial/start`` (ilc_interfaces/TrialStart), ``ilc/trial_data`` (TrialData),
  ``ilc/feedforward`` (Feedforward): ``header.frame_id = "<k>:<tag>"``, the tag over
  the fields that steer (:mod:`ilc_motion_common.array_codec` packs them: trial, seq,
  samples and phase of a start; trial, phase, dt, health, every signal's name, unit
  and values of trial data; trial, values, learning state and best trial of a
  feed-forward). A start's seq grows with every start the orchestrator sends, and a
  node refuses a seq it has already seen (a replayed start cannot reset a trial).

A node without ``graph_key_file`` (run by hand with ``ros2 run``) neither signs nor
checks, as any ROS node, and says so at start.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import struct
from pathlib import Path
from typing import Any, Iterable, Sequence

from .joint_state_cdr import STAMP, STAMP_OFFSET, JointStateCdrError, JointStateChecker

#: The node parameter holding the key file's path ('' = no authentication).
KEY_PARAMETER = 'graph_key_file'
_DIGEST_BYTES = 8
TAG_HEX_CHARS = 2 * _DIGEST_BYTES

# One byte per message kind, so a tag of one kind is never valid for another.
STATE = b'S'
COMMAND = b'C'
REFERENCE = b'R'
TRIAL_START = b'T'
TRIAL_DATA = b'D'
FEEDFORWARD = b'F'
COMMAND_TIMING = b'W'

_STATE = struct.Struct('<IQddd')    # trial, stamp [ns], position [m], velocity [m/s], effort [N]
_COMMAND = struct.Struct('<IQd')    # trial, stamp [ns], current [A]
_SAMPLE_HEAD = struct.Struct('<IQ')  # trial, stamp [ns]: what every sample tag starts with
_ATTEMPT = struct.Struct('<I')       # the attempt a > 0, after the head (none for a = 0)

#: The JointState fields (0 position, 1 velocity, 2 effort) a sample's tag covers after
#: trial and stamp, in order, per kind: a state's n positions [m], n velocities [m/s] and
#: n efforts [N]; a command's efforts (motor currents [A]).
SAMPLE_FIELDS = {STATE: (0, 1, 2), COMMAND: (2,)}


class KeyFileError(ValueError):
    """The key file is missing, unreadable, malformed or readable by others."""


def create_key_file(path: Path | str) -> 'GraphKey':
    """Write a new random key (64 hex digits) to ``path``, mode 0600; return it."""
    path = Path(path)
    raw = secrets.token_bytes(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'w') as handle:
        handle.write(raw.hex() + '\n')
    return GraphKey(raw)


def load_key(path: str) -> 'GraphKey | None':
    """The key in ``path`` (None for ''). KeyFileError with the reason otherwise."""
    if not path:
        return None
    try:
        st = os.stat(path)
        text = Path(path).read_text().strip()
    except OSError as exc:
        raise KeyFileError(f'{KEY_PARAMETER} {path!r}: {exc.strerror}') from None
    if st.st_mode & 0o077:
        raise KeyFileError(f'{KEY_PARAMETER} {path!r} is readable by other users '
                           f'(mode {st.st_mode & 0o777:o}); it must be 0600')
    try:
        raw = bytes.fromhex(text)
    except ValueError:
        raw = b''
    if not 16 <= len(raw) <= 64:
        raise KeyFileError(f'{KEY_PARAMETER} {path!r} does not hold a hex key of 16 to 64 '
                           'bytes')
    return GraphKey(raw)


class GraphKey:
    """Signs and checks the tags of one graph's messages (see the module docstring)."""

    def __init__(self, raw: bytes) -> None:
        if not 16 <= len(raw) <= 64:
            raise KeyFileError(f'a graph key has 16 to 64 bytes, got {len(raw)}')
        self._key = bytes(raw)

    def tag(self, kind: bytes, *parts: bytes | memoryview) -> str:
        """Tag of a message of ``kind`` (one byte) whose content is ``parts``."""
        mac = hashlib.blake2b(kind, key=self._key, digest_size=_DIGEST_BYTES)
        for part in parts:
            mac.update(part)
        return mac.hexdigest()

    @staticmethod
    def same(tag: str, expected: str) -> bool:
        """Constant-time comparison of two tags."""
        return hmac.compare_digest(tag, expected)

    # -- per sample (hot path: one struct.pack and one BLAKE2b, ~1 µs) -------------------
    def state_tag(self, trial: int, stamp_ns: int, position_m: float, velocity_mps: float,
                  effort_n: float, attempt: int = 0) -> str:
        if attempt:
            return self.sample_tag(STATE, trial, stamp_ns, struct.pack(
                '<3d', position_m, velocity_mps, effort_n), attempt)
        return hashlib.blake2b(STATE + _STATE.pack(trial, stamp_ns, position_m, velocity_mps,
                                                   effort_n),
                               key=self._key, digest_size=_DIGEST_BYTES).hexdigest()

    def command_tag(self, trial: int, stamp_ns: int, current_a: float,
                    attempt: int = 0) -> str:
        if attempt:
            return self.sample_tag(COMMAND, trial, stamp_ns, struct.pack('<d', current_a),
                                   attempt)
        return hashlib.blake2b(COMMAND + _COMMAND.pack(trial, stamp_ns, current_a),
                               key=self._key, digest_size=_DIGEST_BYTES).hexdigest()

    # -- several joints: the same bytes as above for one joint (n values of each) -------
    def joints_state_tag(self, trial: int, stamp_ns: int, positions_m: Sequence[float],
                         velocities_mps: Sequence[float], efforts_n: Sequence[float],
                         attempt: int = 0) -> str:
        """Tag of a state of n joints: trial, stamp, the n positions, the n velocities,
        the n efforts; for one joint equal to :meth:`state_tag`.
        """
        n = len(positions_m)
        if not len(velocities_mps) == len(efforts_n) == n:
            raise ValueError(f'state of {n} position(s), {len(velocities_mps)} velocity(ies), '
                             f'{len(efforts_n)} effort(s): give n of each')
        return self.sample_tag(STATE, trial, stamp_ns, struct.pack(
            f'<{3 * n}d', *positions_m, *velocities_mps, *efforts_n), attempt)

    def joints_command_tag(self, trial: int, stamp_ns: int,
                           currents_a: Sequence[float], attempt: int = 0) -> str:
        """Tag of a command of n joints' currents; for one joint equal to
        :meth:`command_tag`.
        """
        return self.sample_tag(COMMAND, trial, stamp_ns,
                               struct.pack(f'<{len(currents_a)}d', *currents_a), attempt)

    def sample_tag(self, kind: bytes, trial: int, stamp_ns: int, values: bytes,
                   attempt: int = 0) -> str:
        """Tag of a state or command (``kind`` STATE or COMMAND) of trial ``trial``
        stamped ``stamp_ns`` [ns], whose :data:`SAMPLE_FIELDS` are ``values``:
        little-endian float64 bytes, field after field, of attempt ``attempt`` (0: the
        bytes of a sample without an attempt). Every sample tag is this one.
        """
        head = _SAMPLE_HEAD.pack(trial, stamp_ns)
        if attempt:
            head += _ATTEMPT.pack(attempt)
        return hashlib.blake2b(kind + head + values,
                               key=self._key, digest_size=_DIGEST_BYTES).hexdigest()

    def joints_state_ok(self, tag: str, trial: int, stamp_ns: int,
                        positions_m: Sequence[float], velocities_mps: Sequence[float],
                        efforts_n: Sequence[float], attempt: int = 0) -> bool:
        return self.same(tag, self.joints_state_tag(trial, stamp_ns, positions_m,
                                                     velocities_mps, efforts_n, attempt))

    def joints_command_ok(self, tag: str, trial: int, stamp_ns: int,
                          currents_a: Sequence[float], attempt: int = 0) -> bool:
        return self.same(tag, self.joints_command_tag(trial, stamp_ns, currents_a, attempt))

    def state_ok(self, tag: str, trial: int, stamp_ns: int, position_m: float,
                 velocity_mps: float, effort_n: float, attempt: int = 0) -> bool:
        return self.same(tag, self.state_tag(trial, stamp_ns, position_m, velocity_mps,
                                              effort_n, attempt))

    def command_ok(self, tag: str, trial: int, stamp_ns: int, current_a: float,
                   attempt: int = 0) -> bool:
        return self.same(tag, self.command_tag(trial, stamp_ns, current_a, attempt))

    # -- once per trial --------------------------------------------------------------------
    def reference_tag(self, dt_ns: int, arrays: Iterable[bytes | memoryview]) -> str:
        """Tag of a reference: dt [ns] and the r, ṙ, r̈ arrays as float64 bytes."""
        return self.tag(REFERENCE, struct.pack('<Q', dt_ns), *arrays)


class SampleTagVerifier:
    """Checks the graph key's tag of serialized states or commands (``sensor_msgs/
    JointState`` CDR bytes, as a ``raw=True`` subscription takes them) of one kind,
    without decoding their values: the tag covers the float64 bytes as they lie in the
    little-endian message (:meth:`GraphKey.sample_tag`). The bag recorder keeps what
    other nodes publish on the graph's stream topics out of the bags this way
    (a few µs a message, about a third of it the structure check).

    Args:
        key: the graph's key.
        kind: STATE or COMMAND.
    """

    def __init__(self, key: GraphKey, kind: bytes) -> None:
        if kind not in SAMPLE_FIELDS:
            raise ValueError(f'not a sample kind: {kind!r} (give STATE or COMMAND)')
        self._kind = kind
        self._fields = SAMPLE_FIELDS[kind]
        # keyed once: a copy of this hasher costs less than keying a new one per sample
        self._mac = hashlib.blake2b(kind, key=key._key, digest_size=_DIGEST_BYTES)
        self._whole = JointStateChecker().check
        self._shape: Any = None                 # the last layout seen, and
        self._spans: tuple[slice, ...] | None = None   # where its tagged values are

    def _values(self, shape: Any) -> tuple[slice, ...] | None:
        """Where the tagged fields' float64 bytes are in a message of ``shape``; None
        when they do not hold as many values each (then no tag of ours fits).
        """
        arrays = [shape.arrays[i] for i in self._fields]
        if len({count for count, _ in arrays}) != 1:
            return None
        return tuple(slice(offset, offset + 8 * count) for count, offset in arrays)

    def ok(self, data: bytes) -> bool:
        """``data`` (bytes) is a whole JointState whose ``header.frame_id`` is
        ``"<k>:<tag>"``, the key's tag of trial k over its stamp and values (a state:
        as many positions, velocities and efforts); False for anything else.
        """
        try:
            return self.verify(data)
        except JointStateCdrError:
            return False

    def verify(self, data: bytes) -> bool:
        """:meth:`ok` for a whole JointState.

        Raises:
            JointStateCdrError: ``data`` is not a whole JointState.
        """
        shape = self._whole(data)
        if shape is not self._shape:           # a stream keeps one layout
            self._shape, self._spans = shape, self._values(shape)
        spans = self._spans
        start, end = shape.frame_start, shape.frame_end
        colon = data.find(b':', start, end)
        if spans is None or colon < 0 or end - colon - 1 != TAG_HEX_CHARS:
            return False
        named, dot, attempt = data[start:colon].partition(b'.')
        if not named.isdigit() or (dot and not attempt.isdigit()):
            return False
        sec, nanosec = STAMP.unpack_from(data, STAMP_OFFSET)
        mac = self._mac.copy()
        try:
            mac.update(_SAMPLE_HEAD.pack(int(named), sec * 1_000_000_000 + nanosec))
            if dot:
                mac.update(_ATTEMPT.pack(int(attempt)))
        except struct.error:            # a trial, stamp or attempt out of the tag's range
            return False
        for span in spans:
            mac.update(data[span])
        return hmac.compare_digest(data[colon + 1:end], mac.hexdigest().encode())


def sample_frame_id(trial: int, tag: str | None, attempt: int = 0) -> str:
    """``header.frame_id`` of a state or command: ``"<k>:<tag>"``, or ``"<k>"``; of
    attempt a > 0, ``"<k>.<a>:<tag>"`` or ``"<k>.<a>"``.
    """
    named = f'{trial}.{attempt}' if attempt else str(trial)
    return f'{named}:{tag}' if tag is not None else named


def sample_tag(frame_id: str) -> str:
    """The tag part of a state's or command's ``header.frame_id`` ('' when none)."""
    return frame_id.partition(':')[2]


def sample_trial(frame_id: str) -> int | None:
    """The trial index of a state's or command's ``header.frame_id`` (None when none;
    ``"<k>"`` and ``"<k>.<a>"`` both name trial k).
    """
    head = frame_id.partition(':')[0].partition('.')[0]
    return int(head) if head.isdigit() else None


def sample_attempt(frame_id: str) -> int:
    """The attempt of a state's or command's ``header.frame_id`` (``"<k>.<a>..."``: a;
    0 without one, or when it is not a number).
    """
    attempt = frame_id.partition(':')[0].partition('.')[2]
    return int(attempt) if attempt.isdigit() else 0
