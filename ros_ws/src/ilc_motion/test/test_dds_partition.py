"""The run's DDS partition profile (ilc_motion.dds_partition): the name's check, the XML
Fast DDS reads (parsed back here), the merge with a profile already in use, and the
refusals (another partition in the same process, another RMW, a profile with default
writer profiles of its own).
"""
from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from ilc_motion import dds_partition as dp
from ilc_motion.errors import ExperimentError

ROOT = Path(__file__).resolve().parents[4]
DISCOVERY = ROOT / 'scripts' / 'config' / 'fastdds_discovery.xml'


@pytest.fixture(autouse=True)
def fresh_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """As in a process that has made no ROS context yet, with no profile."""
    monkeypatch.setattr(dp, '_first_context', [])
    monkeypatch.setattr(dp, '_outside_profile', [])
    monkeypatch.delenv(dp.PROFILE_ENV, raising=False)
    monkeypatch.delenv('RMW_IMPLEMENTATION', raising=False)


def _partitions(xml: str) -> dict[str, list[str]]:
    """{'data_writer': [names], 'data_reader': [names]} of the default profiles."""
    root = ET.fromstring(xml)
    out: dict[str, list[str]] = {}
    for el in root.iter():
        kind = el.tag.split('}')[-1]
        if kind in ('data_writer', 'data_reader') and el.get('is_default_profile') == 'true':
            out.setdefault(kind, []).extend(n.text or '' for n in el.iter()
                                            if n.tag.split('}')[-1] == 'name')
    return out


@pytest.mark.parametrize('name', ['ilc_run', 'a.b-c_9', 'x' * 64])
def test_a_plain_name_is_taken(name: str) -> None:
    dp.check_partition_name(name)
    assert _partitions(dp.profile_xml(name)) == {'data_writer': [name], 'data_reader': [name]}


@pytest.mark.parametrize('name', ['run*', 'a?', '[ab]', 'a b', 'x' * 65, 'ü'])
def test_a_wildcard_or_odd_name_is_refused(name: str) -> None:
    with pytest.raises(ExperimentError, match='dds_partition'):
        dp.check_partition_name(name)


def test_the_profile_in_use_keeps_its_settings() -> None:
    merged = dp.profile_xml('p1', DISCOVERY.read_text())
    assert _partitions(merged) == {'data_writer': ['p1'], 'data_reader': ['p1']}
    assert 'leaseAnnouncement' in merged and 'ilc_motion_participant' in merged
    again = dp.profile_xml('p2', merged)        # an earlier run's partition is replaced
    assert _partitions(again) == {'data_writer': ['p2'], 'data_reader': ['p2']}


def test_a_default_writer_profile_of_the_users_is_refused() -> None:
    own = ('<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">'
           '<data_writer profile_name="mine" is_default_profile="true"/></profiles>')
    with pytest.raises(ValueError, match='mine'):
        dp.profile_xml('p', own)


def test_join_writes_the_profile_and_points_children_at_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(dp.PROFILE_ENV, str(DISCOVERY))
    path = dp.join_partition('run1', tmp_path)
    assert path == (tmp_path / dp.PROFILE_FILE).resolve()
    assert dp.joined_partition() == 'run1'
    assert _partitions(path.read_text())['data_reader'] == ['run1']
    outside = dp.outside_environment()
    assert outside[dp.PROFILE_ENV] == str(DISCOVERY) and dp.joined_partition(outside) == ''
    dp.note_context()                            # this process's participant: in run1
    assert dp.join_partition('run1', tmp_path / '..') is not None   # the same: fine
    with pytest.raises(ExperimentError, match="partition 'run1' already"):
        dp.join_partition('run2', tmp_path)
    with pytest.raises(ExperimentError, match='already'):
        dp.join_partition('', tmp_path)


def test_no_partition_leaves_the_environment(tmp_path: Path) -> None:
    assert dp.join_partition('', tmp_path) is None
    assert dp.joined_partition() == '' and not list(tmp_path.iterdir())
    dp.note_context()
    with pytest.raises(ExperimentError, match="'\\(none\\)' already"):
        dp.join_partition('late', tmp_path)


def test_another_rmw_or_a_broken_profile_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_cyclonedds_cpp')
    with pytest.raises(ExperimentError, match='needs Fast DDS'):
        dp.join_partition('p', tmp_path)
    monkeypatch.delenv('RMW_IMPLEMENTATION')
    bad = tmp_path / 'bad.xml'
    bad.write_text('<profiles')
    monkeypatch.setenv(dp.PROFILE_ENV, str(bad))
    with pytest.raises(ExperimentError, match='cannot add the partition'):
        dp.join_partition('p', tmp_path)


def test_the_experiment_and_the_cli_check_the_name() -> None:
    from ilc_motion.experiment import ExperimentConfig
    from ilc_motion.run_experiment import build_parser, experiment_config
    with pytest.raises(ExperimentError, match='dds_partition'):
        ExperimentConfig(dds_partition='a*').validate()
    args = build_parser().parse_args(['--dds-partition', 'cli_run'])
    assert experiment_config(args).dds_partition == 'cli_run'
    with pytest.raises(ExperimentError, match='dds_partition'):
        experiment_config(build_parser().parse_args(['--dds-partition', 'no good']))
