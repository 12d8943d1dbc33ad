"""Bag-completeness policy: when a trial's bag counts as whole, and what happens when
it is not (``strict_bags``: the run fails; default: a warning, the run goes on and
ends with exit code 3).

A trial's bag is whole with states 0..N, commands 0..N−1 and, of every other
recorded topic, the messages its trial publishes
(:func:`~ilc_motion.bag_rules.trial_message_counts`: the trial start, the reference,
the trial data, the feed-forwards and learner statuses, an LFFC trial's LFFC
parameters, a wall-clock trial's two ``slider/command_timing`` messages). In a
wall-clock trial (slider_sim ``clock_mode: wall_clock``) commands the plant counted
missing are missing from the bag too: reported, not a lost bag.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from rich.markup import escape

from .errors import ExperimentError
from .bag_rules import count_on_grid, short_counts, trial_message_counts


def bag_holds_trial(recorder: Any, dt_ns: int, n: int, needed: Mapping[str, int],
                    wall_clock: bool = False) -> bool:
    """Whether the open bag holds the whole trial of N samples.

    That is: states 0..N and commands 0..N−1 on the trial's grid (``dt_ns`` [ns];
    ``wall_clock``: the commands the plant's command timing counts instead), and at
    least ``needed[topic]`` messages of every once-per-trial topic
    (:func:`~ilc_motion.bag_rules.trial_message_counts`).
    """
    from ilc_motion_common import topics
    return ((wall_clock or recorder.bag_on_grid(topics.SLIDER_COMMAND, dt_ns, n) >= n)
            and recorder.bag_on_grid(topics.SLIDER_STATE, dt_ns, n + 1) >= n + 1
            and not short_counts(recorder.bag_count, needed))


def trial_needs(n: int, replayed: Mapping[str, int], phase: int | None,
                pd_params: Mapping[str, Any], wall_clock: bool = False) -> dict[str, int]:
    """:func:`~ilc_motion.bag_rules.trial_message_counts` of a trial of N = ``n``
    samples in ``phase`` (``PHASE_*``, as its trial data echoes it): an LFFC trial's
    ``lffc/parameters`` every pd_controller ``lffc_publish_every`` samples (from
    ``pd_params``, its effective parameters; else the parameter's default).
    """
    from ilc_motion_common.array_codec import PHASE_LFFC
    every = None
    if phase == PHASE_LFFC:
        every = pd_params.get('lffc_publish_every')
        if every is None:
            from ilc_controller.pd_controller_params import PARAMETERS
            every = next(p.default for p in PARAMETERS if p.name == 'lffc_publish_every')
    return trial_message_counts(n, replayed, None if every is None else int(every),
                                wall_clock)


def check_bag(k: int, bag_path: Path, summary: Any, n: int, dt_ns: int,
              resolve_topic_name: Any, strict: bool,
              console: Any, needed: Mapping[str, int],
              wall_clock: bool = False) -> tuple[bool, int, str | None]:
    """Does the closed bag of trial k hold every message of every topic: states 0..N,
    commands 0..N−1 (distinct stamps on the trial's grid, ``dt_ns`` [ns]: repeats are
    duplicates, not extra samples; foreign stamps off the grid do not count) and at
    least ``needed[topic]`` messages of each once-per-trial topic (relative name;
    :func:`~ilc_motion.bag_rules.trial_message_counts`)? A topic on which DDS
    reported messages lost is whole only by these counts (Fast DDS cannot say whose
    message was lost). Prints what it holds on top. ``wall_clock``: commands absent
    from the bag are reported (the plant's command timing counts them), they do not
    make the bag incomplete.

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
                         wall_clock, needed)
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
              needed: Mapping[str, int]) -> list[str]:
    """What trial k's bag lacks (states, commands, the ``needed`` messages of each
    once-per-trial topic, with the topic and both counts named); a wall-clock trial's
    missing commands are printed, not a problem.
    """
    problems = list(summary.errors)
    if states != n + 1:
        problems.append(f'{n + 1 - states} of the N + 1 = {n + 1} states are not in it')
    if wall_clock:
        if commands != n:
            console.print(f'[yellow]trial {k}: {n - commands} of the N = {n} commands are '
                          'not in the bag (wall-clock plant: see its command timing)[/]')
    elif commands != n:
        problems.append(f'{n - commands} of the N = {n} commands are not in it')
    for topic, got, want in short_counts(summary.count, needed):
        lost = summary.messages_lost.get(resolve_topic_name(topic), 0)
        problems.append(f'{got} of the {want} {topic} message(s) are in it'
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
