"""Every command the user docs show is well-formed as shown (doc_commands: the rule).

Each command (a code block's line or an inline span; ``doc_commands`` says which) must
name a tool that exists, with arguments its parser accepts, parameters that are
declared, and files that exist or are placeholders. doc_commands.RUN lists the ones
integration/test_doc_commands_run.py also runs; this test prints which are run and which
are only checked.
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip('rclpy')   # the tools import the ROS packages (no ROS graph needed)

import doc_commands as dc  # noqa: E402

EVERYTHING = dc.all_commands()


def test_the_docs_show_commands_and_each_doc_is_read() -> None:
    checked = [c for c in EVERYTHING if not c.shell]
    assert len(checked) >= 80, len(checked)
    docs = {c.doc for c in checked}
    for doc in ('README.md', 'docs/RUNNING.md', 'docs/LAWS.md', 'docs/JTC.md',
                'benchmarks/README.md', 'ros_ws/src/slider_sim/README.md'):
        assert doc in docs, f'no command found in {doc}'


@pytest.mark.parametrize('doc', sorted({c.doc for c in EVERYTHING}))
def test_every_command_of_the_doc_is_well_formed(doc: str) -> None:
    bad = []
    for command in (c for c in EVERYTHING if c.doc == doc):
        for problem in dc.problems(command, dc.earlier_lines(command, EVERYTHING)):
            bad.append(f'{command.where}: {command.text}\n    -> {problem}')
    assert not bad, '\n'.join(bad)


def test_run_or_checked_only_is_decided_for_every_command() -> None:
    """Every RUN entry is a command of the docs; the lists are printed (pytest -s)."""
    plan = dc.run_plan(EVERYTHING)
    run = {text for text, _, _ in plan}
    print('\nrun by integration/test_doc_commands_run.py:')
    for text, code, shown in plan:
        print(f'  [exit {code}] {text}  ({", ".join(c.where for c in shown)})')
    print('only checked:')
    for command in EVERYTHING:
        if not command.shell and dc.bare(command.text) not in run:
            print(f'  {command.where}: {command.text}')


@pytest.mark.parametrize(('text', 'wrong'), [
    ('scripts/ros_env.sh python scripts/learn_from_bag.py BAG --out next --jtc-pp 1.0',
     'unrecognized arguments'),
    ('make run ARGS="--set slider_sim.mas_kg=0.3"', 'mas_kg'),
    ('make run ARGS="--law no_such_law"', 'invalid choice'),
    ('make run ARGS="--pd-onl"', 'unrecognized arguments: --pd-onl'),   # no abbreviation
    ('make nosuchtarget', 'no such target'),
    ('cd ros_ws && colcon biuld', 'colcon biuld: no such verb'),
    ('scripts/ros_env.sh python scripts/replay_bag.py nosuchbag', 'nosuchbag: no such file'),
    ('scripts/ros_env.sh python scripts/run_experiment.py --config scripts/config/none.yaml',
     'no such file'),
    ('ros2 run trajectory_server trajectory_server --ros-args -p duration_s:=fast',
     'duration_s'),
    ('ros2 run slider_sim no_such_node', 'no such installed executable'),
    ('scripts/ros_env.sh python scripts/simulate_laws.py --model-file M.yaml --laws a,inverse',
     "'a' is no law"),
    ('scripts/ros_env.sh python scripts/analyze_convergence.py [--lead x]', 'invalid int'),
    ('scripts/uv_index_args.py --x', 'not executable'),
])
def test_a_broken_command_is_found(text: str, wrong: str) -> None:
    """The checks catch what they claim to (each line above is one broken command)."""
    found = dc.problems(dc.Command(text, 'test', 1, -1))
    assert any(wrong in p for p in found), found


def test_a_block_is_read_as_the_docs_write_it(tmp_path: Path) -> None:
    doc = tmp_path / 'x.md'
    doc.write_text('Text `make unit` and `colcon build failed` here.\n\n'
                   '    printf "a" > made.yaml\n'
                   '    scripts/ros_env.sh python scripts/simulate_laws.py '
                   '--model-file made.yaml \\\n'
                   '        --dt 0.001   # comment\n\n'
                   '```yaml\nmake: not a command\n```\n', encoding='utf-8')
    found = dc.commands(doc, tmp_path)
    assert [(c.text, c.line, c.shell) for c in found] == [
        ('make unit', 1, False), ('printf "a" > made.yaml', 3, True),
        ('scripts/ros_env.sh python scripts/simulate_laws.py --model-file made.yaml '
         '--dt 0.001   # comment', 4, False)]
    assert dc.problems(found[2], dc.earlier_lines(found[2], found)) == []
    assert dc.variants('a [--x 1 | --y P] [--z]') == ['a', 'a --x 1', 'a --y P', 'a --z']
    assert dc.is_placeholder('runs/<run>/bags') and dc.is_placeholder('PLANT.yaml')
    assert not dc.is_placeholder('scripts/config/gantry_xy.yaml')
