"""The run's DDS partition (experiment setting ``dds_partition``): with a name, the
graph's data flows only between participants in that partition, so a node of the domain
that is not in it never matches a reader of the graph and costs it nothing (a flood from
a foreign node is dropped by DDS before any receive; issue 24, item 3). Discovery is not
partitioned: ``ros2 node list`` and ``ros2 topic list`` still show the graph.

Fast DDS (the default RMW) takes the partition from an XML profile named by
``FASTRTPS_DEFAULT_PROFILES_FILE``, read once per process, when its first participant is
made. :func:`join_partition` writes that profile (``<run folder>/dds_partition.xml``) and
points this process and every node process it starts (they inherit the environment) at it;
a tool that should see the run's data (Foxglove's bridge, ``ros2 topic echo``,
PlotJuggler) is started with the same variable. The partition is not a secret (discovery
shows it): a node that joins it is still refused by the graph key.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from xml.etree import ElementTree as ET

from .errors import ExperimentError

#: the environment variable Fast DDS reads its default XML profiles from
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: the profile's file name in the run folder
PROFILE_FILE = 'dds_partition.xml'
#: the RMW implementations whose XML profiles this writes
FAST_DDS_RMWS = ('rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')
_NAME = re.compile(r'[A-Za-z0-9_.-]{1,64}')
_PROFILES_NS = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'
_MARK = re.compile(r'<!-- ilc_motion dds_partition: ([A-Za-z0-9_.-]+) -->')
#: the partition of this process's first ROS context ('' none; empty list: none made yet)
_first_context: list[str] = []
#: the profile in use before :func:`join_partition` added the partition ('' none)
_outside_profile: list[str] = []


def check_partition_name(name: str) -> None:
    """ExperimentError unless ``name`` is '' (no partition) or 1-64 letters, digits,
    ``_``, ``.`` or ``-`` (no DDS wildcards ``*``, ``?``, ``[``).
    """
    if name and not _NAME.fullmatch(name):
        raise ExperimentError(f'dds_partition must be 1-64 letters, digits, "_", "." or '
                              f'"-" (no wildcards), got {name!r}')


def profile_xml(name: str, base: str | None = None) -> str:
    """A Fast DDS XML profile that puts every writer and reader in partition ``name``:
    ``base`` (the text of a profile already in use, e.g. the participant settings of
    ``scripts/config/fastdds_discovery.xml``) with a default ``data_writer`` and
    ``data_reader`` profile added. ValueError when ``base`` has a default writer or
    reader profile of its own (ET.ParseError when it is not XML).
    """
    root = ET.fromstring(base or f'<profiles xmlns="{_PROFILES_NS}"/>')
    ns = root.tag[1:].split('}')[0] if root.tag.startswith('{') else ''

    def tag(local: str) -> str:
        return f'{{{ns}}}{local}' if ns else local
    profiles = root if root.tag == tag('profiles') else root.find(tag('profiles'))
    if profiles is None:
        raise ValueError('it has no <profiles> element')
    for kind in ('data_writer', 'data_reader'):
        for old in profiles.findall(tag(kind)):
            if old.get('profile_name') == f'ilc_motion_{kind}':   # an earlier run's
                profiles.remove(old)
            elif old.get('is_default_profile') == 'true':
                raise ValueError(f'it has a default <{kind}> profile of its own '
                                 f'({old.get("profile_name")}): add the partition there')
        profile = ET.SubElement(profiles, tag(kind), profile_name=f'ilc_motion_{kind}',
                                is_default_profile='true')
        names = ET.SubElement(ET.SubElement(ET.SubElement(profile, tag('qos')),
                                            tag('partition')), tag('names'))
        ET.SubElement(names, tag('name')).text = name
    ET.register_namespace('', ns)
    return ('<?xml version="1.0" encoding="UTF-8" ?>\n'
            f'<!-- ilc_motion dds_partition: {name} -->\n'
            + ET.tostring(root, encoding='unicode') + '\n')


def joined_partition(environ: dict[str, str] | None = None) -> str:
    """The partition the profile ``PROFILE_ENV`` names puts a process in: the name for
    one :func:`profile_xml` wrote, '' for none (no profile, or one without a partition).
    """
    env = os.environ if environ is None else environ
    try:
        found = _MARK.search(Path(env.get(PROFILE_ENV, '')).read_text(errors='replace'))
    except OSError:
        return ''
    return found.group(1) if found else ''


def join_partition(name: str, run_dir: Path) -> Path | None:
    """Put this process and the node processes it starts in DDS partition ``name``
    (before this process's first ROS context): writes the profile in use
    (``PROFILE_ENV``, if any) with the partition added to ``run_dir`` and points
    ``PROFILE_ENV`` at it; returns it (None: no partition). ExperimentError when the RMW
    is not Fast DDS, when the profile in use cannot take the partition, or when this
    process made a ROS context in another partition (Fast DDS reads its profile once).
    """
    check_partition_name(name)
    if _first_context and _first_context[0] != name:
        raise ExperimentError(
            f'dds_partition {name!r}: this process is in DDS partition '
            f'{_first_context[0] or "(none)"!r} already (Fast DDS reads its profile once per '
            'process); run each partition from a process of its own')
    if not name:
        return None
    rmw = os.environ.get('RMW_IMPLEMENTATION', '') or FAST_DDS_RMWS[0]
    if rmw not in FAST_DDS_RMWS:
        raise ExperimentError(f'dds_partition needs Fast DDS (RMW_IMPLEMENTATION '
                              f'{" or ".join(FAST_DDS_RMWS)}), not {rmw}')
    in_use = os.environ.get(PROFILE_ENV, '')
    if not joined_partition():
        _outside_profile[:] = [in_use]
    try:
        text = profile_xml(name, Path(in_use).read_text() if in_use else None)
    except (OSError, ValueError, ET.ParseError) as exc:
        raise ExperimentError(f'dds_partition {name!r}: cannot add the partition to '
                              f'{PROFILE_ENV}={in_use}: {exc}') from None
    path = (Path(run_dir) / PROFILE_FILE).resolve()
    path.write_text(text)
    os.environ[PROFILE_ENV] = str(path)
    return path


def note_context(environ: dict[str, str] | None = None) -> None:
    """Record that this process makes a ROS context now, in the partition its
    environment names: from then on only that partition can be joined.
    """
    if not _first_context:
        _first_context.append(joined_partition(environ))


def outside_environment(environ: dict[str, str] | None = None) -> dict[str, str]:
    """``environ`` (default: this process's) with the profile in use before
    :func:`join_partition` instead of the partition's: the environment of a process that
    stays outside the run's partition.
    """
    env = dict(os.environ if environ is None else environ)
    if joined_partition(env):
        env.pop(PROFILE_ENV, None)
        if _outside_profile and _outside_profile[0]:
            env[PROFILE_ENV] = _outside_profile[0]
    return env
