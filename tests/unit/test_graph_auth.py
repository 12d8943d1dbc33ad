"""Graph-key tags (ilc_motion_common.graph_auth) and the orchestrator's pure checks
that go with them: shared parameters, samples on the trial grid, the applied
feed-forward."""
from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from ilc_motion_common.graph_auth import (GraphKey, KeyFileError, create_key_file,
                                          load_key, strip_label_tag)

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
    assert cmd != KEY.start_tag(2, 5)  # kinds never share a tag


def test_trial_start_tags_bind_the_sequence_number() -> None:
    tag = KEY.start_tag(4, 7)
    assert KEY.start_ok(tag, 4, 7)
    assert not KEY.start_ok(tag, 4, 8) and not KEY.start_ok(tag, 4294967295, 7)


def test_label_tags_cover_label_and_data() -> None:
    data = np.arange(5, dtype=np.float64)
    signed = KEY.sign_label('trial=3', data.tobytes())
    assert signed.startswith('trial=3;auth=')
    assert KEY.check_label(signed, data.tobytes()) == 'trial=3'
    assert strip_label_tag(signed) == 'trial=3' and strip_label_tag('trial=3') == 'trial=3'
    tampered = data.copy()
    tampered[2] = 1e6
    assert KEY.check_label(signed, tampered.tobytes()) is None
    assert KEY.check_label(signed.replace('trial=3', 'trial=4'), data.tobytes()) is None
    assert KEY.check_label('trial=3', data.tobytes()) is None          # no tag
    assert OTHER.check_label(signed, data.tobytes()) is None


def test_messages_round_trip_through_the_node_helpers() -> None:
    pytest.importorskip('rclpy')
    from ilc_motion_common.graph_guard import (checked_multiarray, read_trial_start,
                                               sign_multiarray, trial_start_msg)
    from ilc_motion_common.messages import to_multiarray
    from ilc_motion_common.reference_msg import (ReferenceAuthError, reference_from_msg,
                                                 reference_to_msg)
    msg = trial_start_msg(3, 9, 1000, KEY)
    assert read_trial_start(msg, KEY) == (3, 9, 1000)
    with pytest.raises(ValueError, match='tag'):
        read_trial_start(msg, OTHER)
    msg.data[0] = 4294967295
    with pytest.raises(ValueError, match='tag'):
        read_trial_start(msg, KEY)
    assert read_trial_start(trial_start_msg(3, 0), None) == (3, 0, 0)

    ff = sign_multiarray(to_multiarray([('trial=2', 4, 4)], np.ones(4)), KEY)
    dims, values = checked_multiarray(ff, KEY)
    assert dims == [('trial=2', 4, 4)] and list(values) == [1.0] * 4
    ff.data[1] = 1e6
    assert checked_multiarray(ff, KEY) is None
    assert checked_multiarray(ff, None) is not None   # no key: nothing is checked

    r = np.linspace(0.0, 0.1, 5)
    ref = reference_to_msg(1e-3, r, np.zeros(5), np.zeros(5), KEY)
    assert np.array_equal(reference_from_msg(ref, KEY).position, r)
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
    from ilc_motion.recorder import count_on_grid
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
    orch = Orchestrator(ExperimentConfig(), run_dir=tmp_path, console=Console(quiet=True))
    learned = np.full(6, 0.25)
    orch._control = SimpleNamespace(
        feedforwards={1: learned, 2: learned, 3: learned},
        trial_fields={1: {'lffc': '1'}, 2: {}, 3: {}},
        trial_data={1: {'u_ff': np.zeros(6)},          # LFFC: its own u_lffc
                    2: {'u_ff': learned.copy()},       # the learner's: fine
                    3: {'u_ff': np.full(6, 1e6)}})     # foreign
    for k in (1, 2, 3):
        orch._check_applied_feedforward(k)
    assert orch.foreign_feedforward_trials == [3]
    assert [e['event'] for e in orch.events] == ['foreign_feedforward_applied']
    assert '1.000e+06' in orch.events[0]['detail']
