"""Bag-completeness policy: when a trial's bag counts as whole, and what happens when
it is not (``strict_bags``: the run fails; default: a warning, the run goes on and
ends with exit code 3).

A wall-clock trial (slider_sim ``clock_mode: wall_clock``) is whole with states
0..N, the trial data, the feed-forward and its two ``slider/command_timing``
messages (announcement and final counts); commands the plant counted missing are
missing from the bag too, reported, not a lost bag.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.markup import escape

from .errors import ExperimentError
from .bag_rules import count_on_grid


def bag_holds_trial(recorder: Any, dt_ns: int, n: int, ff_replayed: int,
                    wall_clock: bool = False) -> bool:
    """Whether the open bag holds the whole trial of N samples.

    That is: states 0..N and commands 0..N−1 on the trial's grid (``dt_ns`` [ns]), the
    trial data and a feed-forward more than the ``ff_replayed`` latched one(s) written
    at bag start; ``wall_clock``: the trial's two command-timing messages instead of
    every command.
    """
    from ilc_motion_common import topics
    commands_in = (recorder.bag_count(topics.COMMAND_TIMING) >= 2 if wall_clock
                   else recorder.bag_on_grid(topics.SLIDER_COMMAND, dt_ns, n) >= n)
    return (recorder.bag_on_grid(topics.SLIDER_STATE, dt_ns, n + 1) >= n + 1
            and commands_in
            and recorder.bag_count(topics.TRIAL_DATA) >= 1
            and recorder.bag_count(topics.FEEDFORWARD) >= ff_replayed + 1)


def check_bag(k: int, bag_path: Path, summary: Any, n: int, dt_ns: int,
              resolve_topic_name: Any, strict: bool,
              console: Any, wall_clock: bool = False,
              feedforwards: int = 1) -> tuple[bool, int, str | None]:
    """Does the closed bag of trial k hold every message of every topic: states 0..N,
    commands 0..N−1 (distinct stamps on the trial's grid, ``dt_ns`` [ns]: repeats are
    duplicates, not extra samples; foreign stamps off the grid do not count), the
    trial data and ``feedforwards`` feed-forwards (the latched Δu_k replayed at bag
    start and Δu_{k+1})? A topic on which DDS reported messages lost is whole only by
    these counts (Fast DDS cannot say whose message was lost). Prints what it holds
    on top. ``wall_clock``: commands absent from the bag are reported
    (the plant's command timing counts them), they do not make the bag incomplete; the
    bag must hold the trial's final command timing.

    Returns:
        (complete, distinct states, the message of a bag that lost samples or None).
    Raises:
        ExperimentError: the bag lost samples and ``strict`` is set.
    """
    from ilc_motion_common import topics
    sets = {topic: summary.stamp_sets.get(resolve_topic_name(topic), set())
            for topic in (topics.SLIDER_STATE, topics.SLIDER_COMMAND)}
    states = count_on_grid(sets[topics.SLIDER_STATE], dt_ns, n + 1)
    commands = count_on_grid(sets[topics.SLIDER_COMMAND], dt_ns, n)
    problems = _problems(k, summary, n, states, commands, resolve_topic_name, console,
                         wall_clock, feedforwards)
    message = None
    if problems:
        message = (f'trial {k}: bag {bag_path} lost samples: ' + '; '.join(problems)
                   + " (the recorder did not get them before the writers' history "
                   'moved on, e.g. starved of CPU)')
        if strict:
            raise ExperimentError(message)
        console.print(f'[red]{escape(message)}[/] (the trial itself is fine: its '
                      "figures come from the controller's trial data)")
    _print_extras(k, summary, sets, states, commands, console)
    return not problems, states, message


def _problems(k: int, summary: Any, n: int, states: int, commands: int,
              resolve_topic_name: Any, console: Any, wall_clock: bool,
              feedforwards: int) -> list[str]:
    """What trial k's bag lacks (states, commands, command timing, trial data,
    feed-forwards); a wall-clock trial's missing commands are printed, not a problem.
    """
    from ilc_motion_common import topics
    problems = list(summary.errors)
    if states != n + 1:
        problems.append(f'{n + 1 - states} of the N + 1 = {n + 1} states are not in it')
    if wall_clock:
        if summary.count(topics.COMMAND_TIMING) < 2:
            problems.append('the command timing of the trial is not in it')
        if commands != n:
            console.print(f'[yellow]trial {k}: {n - commands} of the N = {n} commands are '
                          'not in the bag (wall-clock plant: see its command timing)[/]')
    elif commands != n:
        problems.append(f'{n - commands} of the N = {n} commands are not in it')
    for topic, needed in ((topics.TRIAL_DATA, 1), (topics.FEEDFORWARD, feedforwards)):
        got = summary.count(topic)
        if got < needed:
            lost = summary.messages_lost.get(resolve_topic_name(topic), 0)
            problems.append(f'{got} of the {needed} {topic} message(s) are in it'
                            + (f' (DDS reported {lost} lost)' if lost else ''))
    return problems


def _print_extras(k: int, summary: Any, sets: dict[str, Any], states: int, commands: int,
                  console: Any) -> None:
    """Print what trial k's bag holds on top: repeats, foreign stamps, refused batches,
    unauthenticated messages, DDS losses.
    """
    from ilc_motion_common import topics
    extra = {topic: summary.count(topic) - count for topic, count in
             ((topics.SLIDER_STATE, states), (topics.SLIDER_COMMAND, commands))}
    off_grid = {topic: len(sets[topic]) - count for topic, count in
                ((topics.SLIDER_STATE, states), (topics.SLIDER_COMMAND, commands))}
    for topic in extra:
        dups = extra[topic] - off_grid[topic]
        if dups or off_grid[topic]:
            console.print(
                f'[yellow]trial {k}: {topic}: {dups} repeated sample(s) (resent: the '
                'start-up handshake, a stall or a restart; not extra samples)'
                + (f', {off_grid[topic]} message(s) stamped outside this trial'
                   if off_grid[topic] else '') + '[/]')
    if summary.refused_batches:  # foreign or broken: a lost sample of ours shows above
        console.print(f'[yellow]trial {k}: {len(summary.refused_batches)} sample batch(es) '
                      f'refused: {escape(summary.refused_batches[0])}[/]')
    for topic, count in summary.unauthenticated.items():   # a foreign publisher's
        console.print(f'[yellow]trial {k}: {count} {topic} message(s) without the graph '
                      f"key's tag kept out of the bag; "
                      f'{escape(summary.refused_from.get(topic, ""))}[/]')
    dds_lost = {topic: lost for topic, lost in summary.messages_lost.items() if lost}
    if dds_lost:  # the recorder's message_lost events: said, whatever the stamps show
        console.print(f'[yellow]trial {k}: DDS reported messages lost to the recorder while '
                      'the bag was open: ' + ', '.join(f'{t} {n_lost}' for t, n_lost
                                                        in dds_lost.items())
                      + ' (samples of this trial missing from the bag are counted above)[/]')
