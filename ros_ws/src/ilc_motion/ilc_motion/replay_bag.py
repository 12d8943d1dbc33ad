#!/usr/bin/env python3
"""Replay ilc-motion trial bags onto live ROS 2 topics (for Foxglove / PlotJuggler).

    scripts/ros_env.sh python scripts/replay_bag.py PATH [--rate 1.0] [--topics T ...]
        [--domain-id D] [--wait-subscribers S] [--linger S] [--quiet]

Input: PATH, one bag directory (metadata.yaml + .mcap) or a run folder, whose trial bags
(``bags/trial_NNNN``) are replayed one after the other in trial order.

- ``--rate 1.0`` keeps the original timing, by the bag's receive timestamps
  (``--rate 2`` twice as fast, ``--rate 0`` as fast as possible). Each bag starts
  right after the previous one (the gaps between trials are not replayed).
- The CDR bytes of the bag are published unchanged (rclpy ``Publisher.publish``
  takes ``bytes`` and publishes them raw), under the bag's topic names.
- QoS: the contract's profiles (``ilc_motion_common.qos.BY_TOPIC``): the latched
  topics (reference, ilc/feedforward, ilc/trial_data) are reliable +
  transient_local, so a viewer started later still gets the last one; stream
  topics are reliable + volatile with a writer history as deep as the topic's
  message count (capped by ``--depth``) so a fast replay overwrites nothing not
  yet acknowledged. Topics outside the contract use the offered QoS recorded in
  the bag (durability), else reliable + volatile.
- ``--wait-subscribers S``: before publishing, wait up to S seconds until every
  replayed topic has a subscriber (discovery of viewers started beforehand).
- At the end, waits (up to 5 s) until reliable subscribers acknowledged
  everything, then keeps the latched topics up for ``--linger`` seconds.
- ``--restamp S``: every trajectory_msgs/JointTrajectory gets ``header.stamp`` = now +
  S seconds when it is published (a JointTrajectoryController starts it then), so a
  trial written by scripts/learn_from_bag.py is sent with a start in the future and
  the recorded trial carries its real start: replay -> record -> learn iterates.
- Ctrl-C or SIGTERM stops cleanly (exit code 130). Discovery stays on this machine:
  ROS_AUTOMATIC_DISCOVERY_RANGE is set to LOCALHOST when unset.

Output: the bags' messages on their topics (SI units as recorded: positions [m],
currents [A], stamps [s]); a progress bar on stderr and a closing count on stdout
(``--quiet``: neither).

Exit codes: 0 done, 1 no such PATH / unreadable bag / no topic to replay, 2 bad
arguments (argparse: an unknown option, --rate < 0, --restamp <= 0), 130 Ctrl-C.

Example: scripts/ros_env.sh python scripts/replay_bag.py runs/<run>/bags/trial_0005 --rate 1
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ilc_motion.recorder_topics import message_class


#: Pause after the subscribers were discovered [s]: DDS matches the two sides of a
#: reliable connection separately, a volatile reader may miss the first samples.
SETTLE_S = 0.3


class ReplayError(Exception):
    """Replay impossible (message says why)."""


@dataclass(frozen=True)
class TopicPlan:
    """A topic to replay: bag name, ROS type, message count, latched, recorded durability."""

    name: str
    msgtype: str
    count: int
    offered_transient_local: bool | None


def _norm(topic: str) -> str:
    return topic.strip().lstrip('/')


def find_bags(path: Path) -> list[Path]:
    """The bag directories under PATH: PATH itself if it is a bag, else the trial bags."""
    if (path / 'metadata.yaml').is_file():
        return [path]
    from ilc_motion.bags import trial_bags
    found = trial_bags(path) or sorted(p for p in path.glob('trial_*') if p.is_dir())
    return found


def plan_topics(bags: Sequence[Path], wanted: Sequence[str] | None
                ) -> tuple[list[Path], dict[str, TopicPlan]]:
    """Readable bags and their topics (filtered by ``wanted``, names with or without a
    leading /). An unreadable bag is skipped with a warning naming it.

    Raises:
        ReplayError: no bag readable, or a wanted topic is in no bag.
    """
    from rosbags.highlevel import AnyReader
    plans: dict[str, TopicPlan] = {}
    readable: list[Path] = []
    for bag in bags:
        try:
            found: dict[str, TopicPlan] = {}
            with AnyReader([bag]) as reader:
                for c in reader.connections:
                    tl = None
                    qos = getattr(c.ext, 'offered_qos_profiles', None) or []
                    for q in qos if isinstance(qos, list) else []:
                        dur = getattr(getattr(q, 'durability', None), 'name', '')
                        tl = bool(tl) or dur == 'TRANSIENT_LOCAL'
                    found[c.topic] = TopicPlan(c.topic, c.msgtype, c.msgcount, tl)
        except Exception as exc:  # noqa: BLE001 - any rosbags error: name the bag
            print(f'warning: skipping unreadable bag {bag}: {type(exc).__name__}: {exc}',
                  file=sys.stderr)
            continue
        readable.append(bag)
        for topic, plan in found.items():
            old = plans.get(topic)
            plans[topic] = plan if old is None else TopicPlan(
                topic, old.msgtype, old.count + plan.count, old.offered_transient_local)
    if not readable:
        raise ReplayError(f'none of the {len(bags)} bag(s) is readable')
    if wanted:
        want = {_norm(t) for t in wanted}
        missing = want - {_norm(t) for t in plans}
        if missing:
            raise ReplayError(f'topic(s) not in the bag(s): {", ".join(sorted(missing))}; '
                              f'available: {", ".join(sorted(plans))}')
        plans = {t: p for t, p in plans.items() if _norm(t) in want}
    if not plans:
        raise ReplayError('no topic to replay')
    return readable, plans


def topic_qos(plan: TopicPlan, depth_cap: int) -> Any:
    """Publisher QoS of a replayed topic (see the module doc)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from ilc_motion_common import qos as ilc_qos
    name = _norm(plan.name)
    profile = ilc_qos.BY_TOPIC.get(name)
    if profile is None:  # a namespaced graph: match the contract's relative names
        profile = next((p for t, p in ilc_qos.BY_TOPIC.items() if name.endswith('/' + t)), None)
    if profile is not None and profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        return profile
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if plan.offered_transient_local
                  else DurabilityPolicy.VOLATILE)
    depth = max(10, min(plan.count, depth_cap))
    if durability == DurabilityPolicy.TRANSIENT_LOCAL:
        depth = 1
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description='Replay ilc-motion bags onto ROS 2 topics.',
                                epilog=__doc__.split('\n\n', 2)[2],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('path', type=Path, help='a bag directory or a run folder')
    p.add_argument('--rate', type=float, default=1.0,
                   help='playback speed: 1 = original timing, 0 = as fast as possible')
    p.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                   help='replay only these topics (e.g. reference slider/state)')
    p.add_argument('--domain-id', type=int, default=None,
                   help="ROS_DOMAIN_ID (default: the environment's, else 0)")
    p.add_argument('--wait-subscribers', type=float, default=1.0, metavar='S',
                   help='wait up to S s for a subscriber on every topic first (default 1)')
    p.add_argument('--linger', type=float, default=0.5, metavar='S',
                   help='keep the publishers up S s after the last message (default 0.5)')
    p.add_argument('--depth', type=int, default=20000,
                   help="cap of the stream topics' writer history depth (default 20000)")
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--restamp', type=float, default=None, metavar='S',
                   help='JointTrajectory header.stamp = now + S s when published (> 0)')
    args = p.parse_args(argv)
    if args.restamp is not None and not args.restamp > 0.0:
        p.error('--restamp must be > 0')
    if not args.rate >= 0.0:
        p.error('--rate must be >= 0')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        p.error('--domain-id must be in 0..232')
    return args


def _progress(quiet: bool) -> Any:
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn)
    return Progress(TextColumn('[bold]{task.description}'), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=Console(stderr=True), disable=quiet,
                    transient=False)


def replay(args: argparse.Namespace) -> int:
    """Replay per ``args``; returns the exit code."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    if not args.path.exists():
        raise ReplayError(f'{args.path} does not exist')
    bags = find_bags(args.path)
    if not bags:
        raise ReplayError(f'no bag in {args.path} (expected a bag directory or a run folder '
                          'with bags/trial_NNNN/)')
    bags, plans = plan_topics(bags, args.topics)

    import rclpy
    from rclpy.duration import Duration

    from ilc_motion.ros_context import new_context

    context = new_context(domain)
    node = None
    sent = [0]  # messages published so far (updated while replaying)
    try:
        node = rclpy.create_node('bag_replay', context=context)
        pubs = _publishers(node, plans, args.depth)
        _wait_for_subscribers(pubs, args.wait_subscribers)
        with _progress(args.quiet) as progress:
            _replay_bags(bags, pubs, plans, args, domain, progress, node, sent)
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=5.0))
        time.sleep(max(0.0, args.linger))
        if not args.quiet:
            print(f'replayed {sent[0]} messages on {len(pubs)} topics from {len(bags)} bag(s)',
                  file=sys.stderr)
        return 0
    except KeyboardInterrupt:
        print(f'\ninterrupted after {sent[0]} messages', file=sys.stderr)
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _publishers(node: Any, plans: dict[str, Any], depth: int) -> dict[str, Any]:
    """One publisher per planned topic whose message type is installed (the others are
    skipped with a warning); ReplayError when none is.
    """
    pubs: dict[str, Any] = {}
    for topic, plan in plans.items():
        try:
            cls = message_class(plan.msgtype)
        except (ImportError, AttributeError):
            print(f'warning: {topic}: type {plan.msgtype} not installed, skipped',
                  file=sys.stderr)
            continue
        pubs[topic] = node.create_publisher(cls, topic, topic_qos(plan, depth))
    if not pubs:
        raise ReplayError('no replayable topic (message types not installed)')
    return pubs


def _wait_for_subscribers(pubs: dict[str, Any], wait_s: float) -> None:
    """Wait up to ``wait_s`` [s] until every publisher has a subscriber."""
    deadline = time.monotonic() + max(0.0, wait_s)
    waited = False
    while time.monotonic() < deadline and not all(
            p.get_subscription_count() > 0 for p in pubs.values()):
        waited = True
        time.sleep(0.02)
    if waited and any(p.get_subscription_count() > 0 for p in pubs.values()):
        time.sleep(SETTLE_S)  # the subscribers' side of the match completes too


def _replay_bags(bags: list[Path], pubs: dict[str, Any], plans: dict[str, Any],
                 args: argparse.Namespace, domain: int, progress: Any, node: Any,
                 sent: list[int]) -> None:
    """Publish every bag's messages in turn (``sent[0]`` counts them); ReplayError for
    a bag that breaks off.
    """
    from rosbags.highlevel import AnyReader
    total = sum(plans[t].count for t in pubs)
    task = progress.add_task(f'replay (domain {domain}, rate '
                             f'{args.rate:g}{" = max" if args.rate == 0 else ""})',
                             total=total)
    for bag in bags:
        progress.update(task, description=f'{bag.name} (domain {domain})')
        try:
            _replay_bag(bag, pubs, args.rate, progress, task, AnyReader, sent,
                        _restamper(node, args.restamp))
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - a bag broken mid-way
            raise ReplayError(f'bag {bag} broke off after {sent[0]} messages: '
                              f'{type(exc).__name__}: {exc}') from None
    progress.update(task, completed=sent[0])


#: The message type ``--restamp`` restamps.
JOINT_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'


def _restamper(node: Any, restamp_s: float | None) -> Any:
    """None, or ``f(msgtype, raw) -> message`` setting a JointTrajectory's
    header.stamp to the node clock's now + ``restamp_s`` (other types: raw unchanged).
    """
    if restamp_s is None:
        return None
    from rclpy.serialization import deserialize_message
    cls = message_class(JOINT_TRAJECTORY)

    def restamp(msgtype: str, raw: bytes) -> Any:
        if msgtype != JOINT_TRAJECTORY:
            return raw
        msg = deserialize_message(raw, cls)
        start = node.get_clock().now().nanoseconds + int(restamp_s * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start, 1_000_000_000)
        return msg
    return restamp


def _replay_bag(bag: Path, pubs: dict[str, Any], rate: float, progress: Any, task: Any,
                reader_cls: Any, total: list[int], restamp: Any = None) -> int:
    """Publish one bag's messages (raw CDR) with the given timing (``rate`` × original
    speed by receive time, 0 = as fast as possible); adds to ``total[0]`` as it goes and
    returns the bag's count.
    """
    sent = 0
    with reader_cls([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in pubs]
        first_ns: int | None = None
        wall0 = time.monotonic()
        for conn, stamp_ns, raw in reader.messages(connections=conns):
            if rate > 0.0:
                if first_ns is None:
                    first_ns, wall0 = stamp_ns, time.monotonic()
                delay = wall0 + (stamp_ns - first_ns) * 1e-9 / rate - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
            pubs[conn.topic].publish(bytes(raw) if restamp is None
                                     else restamp(conn.msgtype, bytes(raw)))
            sent += 1
            total[0] += 1
            if sent % 50 == 0:
                progress.update(task, advance=50)
        progress.update(task, advance=sent % 50)
    return sent


def _stop_on_signals() -> None:
    """Ctrl-C (SIGINT, even if the parent shell ignored it) and SIGTERM raise
    KeyboardInterrupt, so the replay stops cleanly.
    """
    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point."""
    args = _parse(argv)
    _stop_on_signals()
    try:
        return replay(args)
    except ReplayError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('\ninterrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
