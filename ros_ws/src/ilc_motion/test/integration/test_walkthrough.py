"""docs/WALKTHROUGH.md: every command it shows runs, as shown, in one shell session.

The ```bash blocks are extracted in order and run as one ``bash -euo pipefail`` script
from the repository's root (small sizes: 1 s trials). A block whose info string is
``bash no-test`` is the documented opt-out: it must follow a paragraph saying
"Not run by the docs test" and why, so that a reader sees which commands are not tested.
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess

ROOT = Path(__file__).resolve().parents[5]
WALKTHROUGH = ROOT / 'docs' / 'WALKTHROUGH.md'
_BLOCK = re.compile(r'^```(bash[^\n]*)\n(.*?)^```\s*$', re.M | re.S)
OPT_OUT = 'Not run by the docs test'


def blocks(text: str) -> list[tuple[str, str, str]]:
    """(info string, body, the text before the block) of every ```bash block."""
    out, last = [], 0
    for m in _BLOCK.finditer(text):
        out.append((m.group(1).strip(), m.group(2), text[last:m.start()]))
        last = m.end()
    return out


def test_every_opt_out_is_documented_where_it_is() -> None:
    found = blocks(WALKTHROUGH.read_text(encoding='utf-8'))
    assert len([b for b in found if b[0] == 'bash']) >= 8, 'the walk-through lost its commands'
    for info, body, before in found:
        assert info in ('bash', 'bash no-test'), f'unknown block kind {info!r}'
        if info == 'bash no-test':
            paragraph = ' '.join(before.strip().split('\n\n')[-1].split())
            assert OPT_OUT in paragraph, f'opt-out without a visible reason before:\n{body}'


def test_every_command_of_the_walkthrough_runs(tmp_path: Path) -> None:
    script = '\n'.join(body for info, body, _ in blocks(WALKTHROUGH.read_text(encoding='utf-8'))
                       if info == 'bash')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', TMPDIR=str(tmp_path),
               COLUMNS='1000')
    env.pop('ROS_STATIC_PEERS', None)
    proc = subprocess.run(['bash', '-euo', 'pipefail', '-c', script], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (
        f'a walk-through command failed (exit {proc.returncode}):\n'
        f'{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}')
    out = proc.stdout
    assert 'done: 2 trials' in out, out[-2000:]           # the short experiment's last line
    assert 'design OK (inverse: monotonic)' in out, out[-2000:]
    first, second = (float(x) for x in re.findall(r'one trial, \d+ joint states, '
                                                    r'max\|e\| = (\S+) m', out))
    assert second < first / 2, f'the learned feed-forward did not help: {first} -> {second}'
