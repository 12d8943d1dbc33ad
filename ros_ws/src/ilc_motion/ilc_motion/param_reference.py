"""Write docs/PARAMETERS.md, the parameter reference, from the nodes' ParamSpecs.

    scripts/ros_env.sh python scripts/param_reference.py            # (re)write the file
    scripts/ros_env.sh python scripts/param_reference.py --check    # exit 1 if it is stale

Input: each node's ``PARAMETERS`` (``ilc_motion_common.params.ParamSpec``: name, default,
description with its unit, range, choices, per joint, read-only), the one declaration of
every parameter. Output: one Markdown table per node (default, range or choices, per
joint, description). Exit codes: 0 written or up to date; 1 ``--check`` found the file
stale (it names the file and the command that rewrites it).
"""
from __future__ import annotations

import argparse
import importlib
from pathlib import Path
import sys
from typing import Any, Sequence

from ilc_motion.repo import REPO_ROOT

#: node (executable) → (package, module whose ``PARAMETERS`` it declares).
NODES: tuple[tuple[str, str, str], ...] = (
    ('trajectory_server', 'trajectory_server',
     'trajectory_server.trajectory_server_node'),
    ('slider_sim', 'slider_sim', 'slider_sim.slider_sim_node'),
    ('pd_controller', 'ilc_controller', 'ilc_controller.pd_controller_params'),
    ('ilc_learner', 'ilc_controller', 'ilc_controller.learner_params'),
    ('jtc_learner', 'ilc_controller', 'ilc_controller.jtc_learner_params'),
    ('jtc_sim', 'slider_sim', 'slider_sim.jtc_sim_node'),
)

DOC = REPO_ROOT / 'docs' / 'PARAMETERS.md'
COMMAND = 'scripts/ros_env.sh python scripts/param_reference.py'

HEADER = f"""# Node parameters

Generated from the nodes' ParamSpecs by `{COMMAND}`
(do not edit; a unit test fails when this file is stale). Rules that hold for every
node ([GRAPH.md](GRAPH.md#parameters)): an unknown parameter or a value out of range
stops the node at start-up (exit 1); in an experiment file or `--set` it is refused
before anything starts (exit 2). A parameter marked *per joint* may also be set for one
joint as `<joint>.<name>` (params file `<joint>: {{<name>: value}}`); the plain name is
every joint's default. Units are in the names and descriptions. Set them with
`--ros-args -p name:=value`, a `--params-file` (templates in each package's `config/`),
or, in an experiment, `--set node.name=value`.
"""


def _value(v: Any) -> str:
    text = repr(v) if isinstance(v, str) else str(v).replace("'", '')
    return '`' + text.replace('|', '\\|') + '`'


def _cell(text: str) -> str:
    return ' '.join(text.split()).replace('|', '\\|')


def _row(spec: Any) -> str:
    if spec.choices is not None:
        allowed = ', '.join(f'`{c}`' for c in spec.choices)
    elif spec.min_value is not None:
        allowed = f'{spec.min_value} .. {spec.max_value}'
    else:
        allowed = ''
    flags = ', '.join(f for f, on in (('per joint', spec.per_joint),
                                        ('changeable', not spec.read_only)) if on)
    return (f'| `{spec.name}` | {_value(spec.default)} | {allowed} | {flags} | '
            f'{_cell(spec.description)} |')


def node_section(node: str, package: str, module: str) -> str:
    """The Markdown section of one node: its parameters in declaration order."""
    specs = importlib.import_module(module).PARAMETERS
    lines = [f'## {node}', '',
             f'`ros2 run {package} {node}`; declared in `{module}`.', '',
             '| parameter | default | range / choices | notes | description |',
             '|---|---|---|---|---|']
    lines += [_row(s) for s in specs]
    if node == 'jtc_sim':
        lines += ['', 'Also, per joint of `joint_names`, the JTC gains `gains.<joint>.p` [N/m], '
                  '`gains.<joint>.d` [N·s/m] and `gains.<joint>.ff_velocity_scale` [N·s/m] '
                  '(`slider_sim.jtc_sim_node.GAINS`).']
    return '\n'.join(lines) + '\n'


def render() -> str:
    """The whole reference, as written to docs/PARAMETERS.md."""
    return HEADER + ''.join('\n' + node_section(*n) for n in NODES)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split('\n\n')[0],
        epilog=f"Input: the nodes' ParamSpecs (no file); with --check, the file --out.\n"
               f'Output: docs/PARAMETERS.md (Markdown), or with --check nothing.\n'
               f'Exit codes: 0 written or up to date, 1 stale (--check), 2 bad arguments.\n'
               f'Example: {COMMAND} --check',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--check', action='store_true',
                        help='do not write; exit 1 when the file differs from the code')
    parser.add_argument('--out', type=Path, default=DOC,
                        help='file to write (default: %(default)s)')
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not args.out.exists() or args.out.read_text(encoding='utf-8') != text:
            print(f'{args.out} is stale: run {COMMAND}', file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
