"""Graph-key tags (ilc_motion_common.graph_auth) and the orchestrator's pure checks
that go with them: shared parameters, samples on the trial grid, the applied
feed-forward.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from ilc_motion_common import joint_state_cdr as cdr
from ilc_motion_common.graph_auth import (COMMAND, STATE, GraphKey, KeyFileError,
                                          SampleTagVerifier, create_key_file, load_key,
                                          sample_frame_id)

KEY = GraphKey(bytes(range(32)))
OTHER = GraphKey(bytes(range(1, 33)))


def test_key_file_is_private_and_round_trips(tmp_path: Path) -> None:
    path = tmp_path / 'graph.key'
    key = create_key_file(path)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    loaded = load_key(str(path))
    assert loaded is not None
    assert loaded.command_tag(3, 1_000_000, 0.5) == key.command_tag(3, 1_000_000, 0.5)
    assert load_key('') is None


@pytest.mark.parametrize('content, mode, match', [
    ('00' * 32, 0o644, 'readable by other users'),
    ('not hex', 0o600, 'hex key'),
    ('00' * 8, 0o600, 'hex key'),  # 8 bytes: too short
])
def test_bad_key_files_are_refused(tmp_path: Path, content: str, mode: int,
                                   match: str) -> None:
    path = tmp_path / 'k'
    path.write_text(content)
    os.chmod(path, mode)
    with pytest.raises(KeyFileError, match=match):
        load_key(str(path))
    with pytest.raises(KeyFileError, match='graph_key_file'):
        load_key(str(tmp_path / 'missing'))


def test_stream_tags_bind_trial_stamp_and_values() -> None:
    tag = KEY.state_tag(2, 5_000_000, 0.01, 0.2, 1.5)
    assert len(tag) == 16
    assert KEY.state_ok(tag, 2, 5_000_000, 0.01, 0.2, 1.5)
    assert not KEY.state_ok(tag, 3, 5_000_000, 0.01, 0.2, 1.5)   # another trial: replay
    assert not KEY.state_ok(tag, 2, 6_000_000, 0.01, 0.2, 1.5)   # another sample
    assert not KEY.state_ok(tag, 2, 5_000_000, 0.02, 0.2, 1.5)   # other values
    assert not OTHER.state_ok(tag, 2, 5_000_000, 0.01, 0.2, 1.5)  # another graph
    assert not KEY.state_ok('', 2, 5_000_000, 0.01, 0.2, 1.5)
    cmd = KEY.command_tag(2, 5_000_000, 1e6)
    assert KEY.command_ok(cmd, 2, 5_000_000, 1e6)
    assert not KEY.command_ok(cmd, 2, 5_000_000, 1e6 + 1)
    assert cmd != KEY.tag(b'T', b'\x02')  # kinds never share a tag


def test_joint_tags_cover_every_joint_and_equal_the_one_joint_tags() -> None:
    assert KEY.joints_state_tag(2, 5_000_000, [0.01], [0.2], [1.5]) == \
        KEY.state_tag(2, 5_000_000, 0.01, 0.2, 1.5)
    assert KEY.joints_command_tag(2, 5_000_000, [1e6]) == KEY.command_tag(2, 5_000_000, 1e6)
    tag = KEY.joints_state_tag(2, 5_000_000, [0.01, 0.02], [0.2, 0.3], [1.5, 2.5])
    assert KEY.joints_state_ok(tag, 2, 5_000_000, [0.01, 0.02], [0.2, 0.3], [1.5, 2.5])
    assert not KEY.joints_state_ok(tag, 2, 5_000_000, [0.01, 0.02], [0.2, 0.3], [1.5, 2.6])
    assert not KEY.joints_state_ok(tag, 2, 5_000_000, [0.02, 0.01], [0.3, 0.2], [2.5, 1.5])
    cmd = KEY.joints_command_tag(2, 5_000_000, [0.5, -0.5])
    assert KEY.joints_command_ok(cmd, 2, 5_000_000, [0.5, -0.5])
    assert not KEY.joints_command_ok(cmd, 2, 5_000_000, [-0.5, 0.5])
    assert not KEY.joints_command_ok(cmd, 2, 5_000_000, [0.5])
    with pytest.raises(ValueError, match='give n of each'):
        KEY.joints_state_tag(2, 5_000_000, [0.01, 0.02], [0.2], [1.5, 2.5])


def _state(k: int, n: int, y, v, f, key: GraphKey | None = KEY, tag: str | None = None,
           names=None) -> bytes:
    """A serialized state of trial k, sample n (1 ms), tagged as slider_sim tags it."""
    if tag is None and key is not None:
        tag = key.joints_state_tag(k, n * 1_000_000, y, v, f)
    names = names or [f'j{i}' for i in range(len(y))]
    return cdr.encode(*divmod(n * 1_000_000, 1_000_000_000), sample_frame_id(k, tag), names,
                      y, v, f)


def _command(k: int, n: int, currents, key: GraphKey | None = KEY) -> bytes:
    tag = None if key is None else key.joints_command_tag(k, n * 1_000_000, currents)
    return cdr.encode(0, n * 1_000_000, sample_frame_id(k, tag),
                      [f'm{i}' for i in range(len(currents))], (), (), currents)


def test_the_sample_verifier_accepts_the_graphs_samples_only() -> None:
    """SampleTagVerifier on the CDR bytes agrees with the nodes' checks on the decoded
    values: the graph's own states (1 and 3 joints, stamps past 1 s) and commands pass;
    any change of trial, stamp, a value, the tag, the kind or the key, an untagged or a
    broken message does not.
    """
    states, commands = SampleTagVerifier(KEY, STATE), SampleTagVerifier(KEY, COMMAND)
    for k, n, y, v, f in [(0, 0, [0.0], [0.0], [0.0]), (2, 5, [0.01], [0.2], [1.5]),
                          (7, 1234, [0.1, -0.2, 0.3], [1.0, 2.0, 3.0], [-4.0, 5.0, 6.5])]:
        good = _state(k, n, y, v, f)
        assert states.ok(good) and states.ok(good)            # learned layout, then cached
        tag = cdr.decode(good).frame_id.partition(':')[2]
        assert KEY.joints_state_ok(tag, k, n * 1_000_000, y, v, f)
        assert not commands.ok(good)                           # a state is no command
        assert not SampleTagVerifier(OTHER, STATE).ok(good)    # another graph's key
        assert not states.ok(_state(k + 1, n, y, v, f, tag=tag))           # replayed trial
        assert not states.ok(_state(k, n + 1, y, v, f, tag=tag))           # another stamp
        assert not states.ok(_state(k, n, [*y[:-1], y[-1] + 1e-9], v, f, tag=tag))
        assert not states.ok(_state(k, n, y, v, [*f[:-1], f[-1] * 2 + 1], tag=tag))
        assert not states.ok(_state(k, n, y, v, f, key=None))              # untagged "k"
        assert not states.ok(_state(k, n, y, v, f, tag=tag[:-1] + ('0' if tag[-1] != '0'
                                                                       else '1')))
        assert not states.ok(_state(k, n, y, v, f, tag=tag.upper() + 'x'))
        assert not states.ok(good[:-1]) and not states.ok(good[:-8])       # truncated
        assert not states.ok(b'\x00\x01\x00\x00' + bytes(8)) and not states.ok(b'')
        # the same values under another joint name: the tag does not cover the names
        assert states.ok(_state(k, n, y, v, f, names=[f'x{i}' for i in range(len(y))]))
    assert not states.ok(_state(1, 1, [0.0, 1.0], [0.0], [0.0, 0.0], tag='0' * 16))
    cmd = _command(3, 17, [2.5])
    assert commands.ok(cmd) and not states.ok(cmd)
    assert commands.ok(_command(3, 17, [2.5, -1.0, 0.0]))
    assert not commands.ok(_command(3, 17, [2.5], key=None))
    tag = cdr.decode(cmd).frame_id.partition(':')[2]
    forged = cdr.encode(0, 17_000_000, f'3:{tag}', ['m0'], (), (), [2.6])
    assert not commands.ok(forged)
    huge = cdr.encode(0, 0, f'{1 << 40}:{tag}', ['m0'], (), (), [2.5])  # trial past uint32
    assert not commands.ok(huge)
    with pytest.raises(ValueError, match='not a sample kind'):
        SampleTagVerifier(KEY, b'T')


def test_typed_messages_carry_their_tag_in_the_frame_id() -> None:
    """Trial start, trial data and feed-forward (ilc_interfaces, rclpy): the tag in
    header.frame_id "<k>:<tag>" covers the fields that steer; a change to any refuses.
    """
    pytest.importorskip('rclpy')
    from ilc_motion_common.array_codec import (PHASE_ILC, PHASE_LFFC, PHASE_PD, TRIAL_SIGNALS,
                                               Feedforward, Health, feedforward_authentic,
                                               feedforward_msg, read_feedforward,
                                               read_trial_data, read_trial_start,
                                               trial_data_authentic, trial_data_msg)
    from ilc_motion_common.graph_guard import trial_start_msg
    from ilc_motion_common.messages import RCLPY
    from ilc_motion_common.reference_msg import (ReferenceAuthError, reference_from_msg,
                                                 reference_to_msg)
    msg = trial_start_msg(3, 9, 1000, KEY, PHASE_LFFC)
    assert msg.header.frame_id.startswith('3:')
    start = read_trial_start(msg, KEY)
    assert (start.trial, start.seq, start.samples, start.phase) == (3, 9, 1000, PHASE_LFFC)
    with pytest.raises(ValueError, match='tag'):
        read_trial_start(msg, OTHER)
    for field, value in (('seq', 10), ('phase', PHASE_ILC), ('samples', 999),
                         ('trial', 4294967295)):
        forged = trial_start_msg(3, 9, 1000, KEY, PHASE_LFFC)
        setattr(forged, field, value)
        with pytest.raises(ValueError, match='tag'):
            read_trial_start(forged, KEY)
    assert read_trial_start(trial_start_msg(3, 0), None).phase == PHASE_PD
    assert trial_start_msg(3, 0).header.frame_id == '3'

    ff = feedforward_msg(RCLPY, Feedforward(2, np.ones(4)), KEY)
    assert feedforward_authentic(ff, KEY) and not feedforward_authentic(ff, OTHER)
    got = read_feedforward(ff)
    assert got.trial == 2 and got.values.tolist() == [[1.0] * 4]
    ff.values[1] = 1e6
    assert not feedforward_authentic(ff, KEY)
    assert feedforward_authentic(ff, None)   # no key: nothing is checked
    ff = feedforward_msg(RCLPY, Feedforward(2, np.ones(4)), KEY)
    ff.trial = 3                             # a Δu replayed for another trial
    assert not feedforward_authentic(ff, KEY)

    signals = {name: np.arange(5, dtype=float) for name in TRIAL_SIGNALS}
    data = trial_data_msg(RCLPY, 4, PHASE_ILC, 1e-3, signals, Health(), KEY)
    assert trial_data_authentic(data, KEY)
    data.health.valid = False
    assert not trial_data_authentic(data, KEY)
    data = trial_data_msg(RCLPY, 4, PHASE_ILC, 1e-3, signals, Health(), KEY)
    data.phase = PHASE_LFFC
    assert not trial_data_authentic(data, KEY)
    data = trial_data_msg(RCLPY, 4, PHASE_ILC, 1e-3, signals, Health(), KEY)
    data.signals[2].values[0] = 1.0
    assert not trial_data_authentic(data, KEY)
    assert read_trial_data(data).signals['y'][0, 0] == 1.0

    r = np.linspace(0.0, 0.1, 5)
    ref = reference_to_msg(1e-3, r, np.zeros(5), np.zeros(5), KEY)
    assert np.array_equal(reference_from_msg(ref, KEY).position, [r])
    ref.points[2].positions = [0.5]
    with pytest.raises(ReferenceAuthError):
        reference_from_msg(ref, KEY)


def test_shared_parameters_are_set_once_and_drifted_defaults_refused() -> None:
    from ilc_motion.orchestrator import ExperimentError, resolve_shared
    defaults = {'trajectory_server': {'dt_s': 0.001}, 'slider_sim': {'dt_s': 0.001,
                                                                      'current_limit_a': 10.0},
                'pd_controller': {'current_limit_a': 10.0},
                'ilc_learner': {'current_limit_a': 10.0}}
    assert resolve_shared({}, defaults) == {'dt_s': 0.001, 'current_limit_a': 10.0}
    # set once (experiment shared:): every node gets it
    assert resolve_shared({'dt_s': 0.002}, defaults)['dt_s'] == 0.002
    drifted = dict(defaults, pd_controller={'current_limit_a': 5.0})
    with pytest.raises(ExperimentError, match='current_limit_a'):
        resolve_shared({}, drifted)


def test_samples_on_the_grid_count_distinct_stamps_of_the_trial_only() -> None:
    from ilc_motion.bag_rules import count_on_grid
    dt = 1_000_000
    stamps = {(0, n * dt) for n in range(10)}
    assert count_on_grid(stamps, dt, 10) == 10
    # a resent sample is one stamp; a foreign stamp off the grid or past the end is not one
    stamps |= {(0, 5 * dt), (0, 3 * dt + 7), (0, 10 * dt), (4294, 0)}
    assert count_on_grid(stamps, dt, 10) == 10
    assert count_on_grid({(0, n * dt) for n in range(9)}, dt, 10) == 9


def test_applied_feedforward_that_is_not_the_learners_is_an_event(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from rich.console import Console

    from ilc_motion.orchestrator import ExperimentConfig, Orchestrator
    from ilc_motion_common.array_codec import PHASE_ILC, PHASE_LFFC
    orch = Orchestrator(ExperimentConfig(), run_dir=tmp_path, console=Console(quiet=True))
    learned = np.full(6, 0.25)
    orch._control = SimpleNamespace(
        feedforwards={1: learned, 2: learned, 3: learned},
        trial_phase={1: PHASE_LFFC, 2: PHASE_ILC, 3: PHASE_ILC},
        trial_data={1: {'u_ff': np.zeros(6)},          # LFFC: its own u_lffc
                    2: {'u_ff': learned.copy()},       # the learner's: fine
                    3: {'u_ff': np.full(6, 1e6)}})     # foreign
    for k in (1, 2, 3):
        orch._check_applied_feedforward(k)
    assert orch.foreign_feedforward_trials == [3]
    assert [e['event'] for e in orch.events] == ['foreign_feedforward_applied']
    assert '1.000e+06' in orch.events[0]['detail']


def test_command_timing_carries_its_tag_in_the_frame_id() -> None:
    """slider/command_timing decides whether the learner learns a wall-clock trial: a
    foreign publisher must not make it refuse a good trial (counts raised) or learn a bad
    one (counts lowered), nor announce a lockstep trial as wall-clock.
    """
    pytest.importorskip('rclpy')
    from ilc_interfaces.msg import CommandTiming

    from ilc_motion_common.array_codec import command_timing_authentic, sign_command_timing

    def timing(**fields: object) -> CommandTiming:
        base = dict(trial=4, complete=True, dt_s=1e-3, samples=1000, commands_on_time=990,
                    commands_late=10, latency_p50_s=4e-4, latency_p99_s=2e-3,
                    latency_max_s=5e-3, wake_late_max_s=1e-4)
        base.update(fields)
        return CommandTiming(**base)

    msg = sign_command_timing(timing(), KEY)
    assert msg.header.frame_id.startswith('4:')
    assert command_timing_authentic(msg, KEY) and not command_timing_authentic(msg, OTHER)
    for field, value in (('commands_late', 0), ('commands_on_time', 1000), ('trial', 5),
                         ('complete', False), ('latency_max_s', 0.0)):
        forged = sign_command_timing(timing(), KEY)
        setattr(forged, field, value)
        assert not command_timing_authentic(forged, KEY), field
    unsigned = timing()
    unsigned.header.frame_id = '4'
    assert not command_timing_authentic(unsigned, KEY)
    assert command_timing_authentic(unsigned, None)   # no key: nothing is checked
    nan = sign_command_timing(timing(latency_p50_s=float('nan')), KEY)
    assert command_timing_authentic(nan, KEY)         # NaN (none arrived) signs as bytes


def test_the_verdict_goes_by_the_learners_store_not_the_last_feedforward(
        tmp_path: Path) -> None:
    """A keyed node's second Δu_3 (1e6 A, refused by the controller) arrived last: the
    trial applied the learner's Δu_3, as its store records it, so no event (an early
    main compared with the last Δu received and exited 4); a trial that applied
    something else than the store's is still an event.
    """
    from types import SimpleNamespace

    from rich.console import Console

    from ilc_controller.trial_store import TrialStore
    from ilc_motion.control import learners_record
    from ilc_motion.orchestrator import ExperimentConfig, Orchestrator
    from ilc_motion_common.array_codec import PHASE_ILC
    store = TrialStore(tmp_path / 'learner')
    learned = np.full((1, 6), 0.25)
    store.save(2, {'e': np.zeros((1, 6))}, learned)
    assert learners_record('', 3, (1, 6)) is None
    assert learners_record(str(store.directory), 4, (1, 6)) is None   # trial 3 not stored
    np.testing.assert_array_equal(learners_record(str(store.directory), 0, (1, 6)), 0.0)
    np.testing.assert_array_equal(learners_record(str(store.directory), 3, (1, 6)), learned)
    orch = Orchestrator(ExperimentConfig(), run_dir=tmp_path / 'run',
                        console=Console(quiet=True))
    orch.effective_params = {'ilc_learner': {'storage_dir': str(store.directory)}}
    orch._control = SimpleNamespace(feedforwards={3: np.full((1, 6), 1e6)},
                                    trial_phase={3: PHASE_ILC},
                                    trial_data={3: {'u_ff': learned.copy()}})
    orch._check_applied_feedforward(3)
    assert orch.foreign_feedforward_trials == [] and not orch.events
    orch._control.trial_data[3]['u_ff'] = learned + 9.0
    orch._check_applied_feedforward(3)
    assert orch.foreign_feedforward_trials == [3]
    assert '9.000e+00' in orch.events[0]['detail']


def test_an_attempt_is_in_the_frame_id_and_under_the_tag() -> None:
    """A sample of attempt a > 0 of trial k is named "<k>.<a>:<tag>", its tag covers a:
    a late sample of an aborted attempt (a = 3) is no sample of the rerun (a = 4), for
    the nodes' checks and for the recorder's verifier on the CDR bytes; attempt 0 keeps
    the bytes and the frame_id of a sample without one.
    """
    from ilc_motion_common.graph_auth import sample_attempt, sample_trial
    assert KEY.state_tag(2, 5_000_000, 0.01, 0.2, 1.5, 0) == \
        KEY.state_tag(2, 5_000_000, 0.01, 0.2, 1.5)
    assert KEY.state_tag(2, 5_000_000, 0.01, 0.2, 1.5, 3) == \
        KEY.joints_state_tag(2, 5_000_000, [0.01], [0.2], [1.5], 3)
    assert KEY.command_tag(2, 5_000_000, 0.5, 3) == KEY.joints_command_tag(2, 5_000_000,
                                                                            [0.5], 3)
    tag = KEY.state_tag(2, 5_000_000, 0.01, 0.2, 1.5, 3)
    assert KEY.state_ok(tag, 2, 5_000_000, 0.01, 0.2, 1.5, 3)
    assert not KEY.state_ok(tag, 2, 5_000_000, 0.01, 0.2, 1.5, 4)
    assert not KEY.state_ok(tag, 2, 5_000_000, 0.01, 0.2, 1.5)
    assert not KEY.command_ok(KEY.command_tag(2, 5_000_000, 0.5, 3), 2, 5_000_000, 0.5, 4)
    assert sample_frame_id(2, tag, 3) == f'2.3:{tag}' and sample_frame_id(2, None, 3) == '2.3'
    assert sample_frame_id(2, tag, 0) == f'2:{tag}'
    assert [sample_attempt(f) for f in (f'2.3:{tag}', '2.3', f'2:{tag}', '2', '', '2.x:y')] \
        == [3, 3, 0, 0, 0, 0]
    assert [sample_trial(f) for f in (f'2.3:{tag}', '2.3', f'2:{tag}', 'x.3')] == \
        [2, 2, 2, None]
    states = SampleTagVerifier(KEY, STATE)
    y, v, f = [0.01], [0.2], [1.5]

    def state(a: int, named: int) -> bytes:
        t = KEY.joints_state_tag(2, 5_000_000, y, v, f, a)
        return cdr.encode(0, 5_000_000, sample_frame_id(2, t, named), ['j0'], y, v, f)
    assert states.ok(state(3, 3)) and states.ok(state(0, 0))
    assert not states.ok(state(3, 4)) and not states.ok(state(3, 0))
    assert not states.ok(state(0, 3))
