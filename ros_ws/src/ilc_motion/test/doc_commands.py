r"""The commands the user docs show, found and checked as shown (the docs-commands tests).

Where: README.md, benchmarks/README.md, docs/*.md (docs/WALKTHROUGH.md aside: its own
test runs it as one shell session) and ros_ws/src/*/README.md.

What is a command (the rule):

- a line of a code block (fenced, info string empty, ``bash``, ``sh`` or ``console``; or
  indented by 4 spaces after a blank line), continuation lines (``\``) joined, whose
  first word is a command of this repository: ``make``, ``scripts/...``,
  ``benchmarks/...``, ``python``, ``ros2 run``, ``colcon``, ``bash``; the shell lines of a
  block (``printf``, ``cd``, ``export``, ``ls``, ...) are kept as its set-up, not checked;
- an inline code span (it may wrap) that starts with ``make WORD``, a
  ``scripts/X.py`` or ``benchmarks/X.py`` followed by arguments, or ``ros2 run PACKAGE
  EXECUTABLE``; there a tool named without arguments is a mention of the tool (only
  its existence is checked); or ``cd ...`` / ``source ...`` chained with ``&&`` or ``;``
  to a command (``cd ros_ws && colcon build``). A lone ``colcon build`` span is prose.

``a && b`` and ``a; b`` are checked part by part. A ``[...]`` group is optional (a
synopsis): the command is checked without the groups and with each, the ``A | B`` of a
group one at a time.

Placeholders (the docs' convention): a word with a part in CAPITALS (``BAG``,
``RUN_DIR``, ``PLANT.yaml``, ``trial_NNNN``; parts split at ``/ . _ - :``) or in
``<angle brackets>`` (``runs/<run>``) stands for the user's own value.

What is checked (:func:`problems`): the tool exists (a script file, executable when
called directly; an installed ``ros2 run`` executable; a Makefile target; a colcon
verb); its argparse parser accepts the arguments (the tool's ``main`` is stopped at
``parse_args``, which hands over its parser; nothing runs), then run_experiment's own
checks of ``--config`` / ``--set`` / law flags (its ``experiment_config``), a
``--laws`` list of known laws; ``make TARGET ARGS=...``: ARGS parsed by the script the
target's recipe runs; ``ros2 run ... -p NAME:=VALUE``: a declared parameter of that node
with a valid value (its ParamSpecs, as the node checks them); ``python -c``: the code
compiles; ``make`` with the ARGS of ``make test`` / ``unit`` / ``integration`` (pytest's)
is not parsed. Every word that names a file (a ``/`` or a file suffix) exists in the
repository (or in ros_ws, where ``cd ros_ws`` leads; an absolute path is the user's),
unless it is a placeholder, the value of an option that writes
(:data:`OUTPUT_OPTIONS`), under ``runs/`` (run folders are outputs), or named by an
earlier line of the same block (which made it). Which commands also run: :data:`RUN`.
"""
from __future__ import annotations

import contextlib
import dataclasses
import re
import shlex
from pathlib import Path
from typing import Iterator

from doc_command_checks import OUTPUT_OPTIONS, is_placeholder, word_problems  # noqa: F401

ROOT = Path(__file__).resolve().parents[4]
DOCS = [ROOT / 'README.md', ROOT / 'benchmarks' / 'README.md',
        *sorted(p for p in (ROOT / 'docs').glob('*.md') if p.name != 'WALKTHROUGH.md'),
        *sorted((ROOT / 'ros_ws' / 'src').glob('*/README.md'))]
#: first words of a command of this repository (a code block's line)
COMMANDS = ('make', 'scripts/', 'benchmarks/', 'python', 'ros2 run', 'colcon', 'bash')
#: first words of a block's shell lines: run before its commands, not checked
SHELL = ('printf', 'cd', 'export', 'ls', 'cat', 'echo', 'mkdir', 'head', 'source')
_FENCE = re.compile(r'^```(\w*)[^\n]*\n(.*?)^```', re.M | re.S)
_INLINE = re.compile(r'(?<!`)`([^`]+)`(?!`)')
_INLINE_COMMAND = re.compile(r'make [\w-]+|(scripts|benchmarks)/\S+\.(py|sh) |ros2 run \S+ \S+'
                             r'|(cd|source) [^;&]+(;|&&)')


@dataclasses.dataclass(frozen=True)
class Command:
    """One command as a doc shows it: ``text`` (lines joined), where, and its block."""

    text: str
    doc: str         # path relative to the repository
    line: int
    block: int       # index of its code block in the doc; -1 inline
    shell: bool = False  # a shell line of a block (set-up, not checked)

    @property
    def where(self) -> str:
        return f'{self.doc}:{self.line}'


def _joined(lines: list[tuple[int, str]]) -> Iterator[tuple[int, str]]:
    r"""(first line number, text) of each logical line: ``\`` continuations joined."""
    start, parts = 0, []
    for number, line in lines:
        if not parts:
            start = number
        text = line.strip()
        if text.endswith('\\'):
            parts.append(text[:-1].strip())
            continue
        parts.append(text)
        yield start, ' '.join(p for p in parts if p)
        parts = []
    if parts:
        yield start, ' '.join(parts)


def _blocks(text: str) -> Iterator[tuple[int, list[tuple[int, str]]]]:
    """(block index, [(line number, line)]) of every shell code block of ``text``."""
    lines = text.split('\n')
    fenced = set()
    index = 0
    for m in _FENCE.finditer(text):
        first = text[:m.start()].count('\n') + 2
        body = m.group(2).split('\n')[:-1]
        fenced.update(range(first - 1, first + len(body) + 1))
        if m.group(1) in ('', 'bash', 'sh', 'console'):
            yield index, list(enumerate(body, first))
        index += 1
    block: list[tuple[int, str]] = []
    for number, line in enumerate(lines + [''], 1):
        indented = line.startswith('    ') and number not in fenced
        if indented and (block or not lines[number - 2].strip() or number == 1):
            block.append((number, line))
        elif block and not line.strip() and number < len(lines):
            continue
        else:
            if block:
                yield index, block
                index += 1
            block = []


def _starts(text: str, words: tuple[str, ...]) -> bool:
    return any(text == w or text.startswith(w if w.endswith('/') else w + ' ')
               for w in words)


def commands(doc: Path, root: Path = ROOT) -> list[Command]:
    """Every command ``doc`` shows (the module's rule), in the order of the file."""
    text = doc.read_text(encoding='utf-8')
    rel = str(doc.relative_to(root))
    out = []
    for index, block in _blocks(text):
        for number, line in _joined(block):
            if _starts(line, COMMANDS):
                out.append(Command(line, rel, number, index))
            elif _starts(line, SHELL):
                out.append(Command(line, rel, number, index, shell=True))
    prose = _FENCE.sub(lambda m: '\n' * m.group(0).count('\n'), text)
    prose = '\n'.join('' if line.startswith('    ') else line for line in prose.split('\n'))
    for paragraph in re.finditer(r'(?:.+\n?)+', prose):     # an inline span may wrap
        first = prose[:paragraph.start()].count('\n') + 1
        for m in _INLINE.finditer(paragraph.group(0)):
            span = ' '.join(m.group(1).split())
            if _INLINE_COMMAND.match(span):
                number = first + paragraph.group(0)[:m.start()].count('\n')
                out.append(Command(span, rel, number, -1))
    return sorted(out, key=lambda c: c.line)


def all_commands() -> list[Command]:
    return [c for doc in DOCS for c in commands(doc)]


# ---- placeholders, synopsis groups, compound commands ----

def variants(text: str) -> list[str]:
    """``text`` without its ``[...]`` groups, then with each group (each ``A | B`` alone)."""
    group = re.compile(r'(?<!\S)\[([^\[\]]*)\](?!\S)')
    bare = re.sub(r'\s+', ' ', group.sub('', text)).strip()
    out = [bare]
    for m in group.finditer(text):
        for alternative in m.group(1).split(' | '):
            out.append(re.sub(r'\s+', ' ', group.sub(
                lambda g, m=m, a=alternative: a if g.start() == m.start() else '', text)).strip())
    return out


def simple_commands(text: str) -> list[list[str]]:
    """The words of each simple command of ``text`` (split at ``&&``, ``||``, ``;``,
    ``|``), a trailing comment and redirections (``> FILE``) dropped.
    """
    text = re.sub(r'<([\w.-]+)>', r'‹\1›', text)    # runs/<run>: a placeholder, no redirection
    lexer = shlex.shlex(text, posix=True, punctuation_chars=';&|<>')
    lexer.whitespace_split = True
    lexer.commenters = '#'
    out: list[list[str]] = [[]]
    skip = False
    for word in lexer:
        if word in (';', '&&', '||', '|'):
            out.append([])
        elif word in ('>', '>>', '<', '2>'):
            skip = True
        elif skip:
            skip = False
        else:
            out[-1].append(word)
    return [c for c in out if c]


def problems(command: Command, earlier: str = '') -> list[str]:
    """What is wrong with ``command`` as shown (every synopsis variant, every part)."""
    if command.shell:
        return []
    out: list[str] = []
    with contextlib.chdir(ROOT):    # the docs' commands run at the repository's root
        for text in variants(command.text):
            for words in simple_commands(text):
                out += [p for p in word_problems(words, earlier, command.block < 0)
                        if p not in out]
    return out


def earlier_lines(command: Command, everything: list[Command]) -> str:
    """The text of the lines before ``command`` in its code block (what they made)."""
    if command.block < 0:
        return ''
    return '\n'.join(c.text for c in everything if c.doc == command.doc
                     and c.block == command.block and c.line < command.line)


def bare(text: str) -> str:
    """``text`` without its trailing ``# comment``."""
    return re.sub(r'\s+#(\s.*)?$', '', text).strip()


# ---- which commands run ----

#: The commands the run test (integration/test_doc_commands_run.py) runs as shown, in this
#: order in one folder (an output of one is the input of a later one), with the exit
#: code each must give: each entry is the start of the command's text. Placeholders it
#: fills: ``BAG`` (a one-trial bag of scripts/demo_jtc_bag.py), ``runs/<run>`` (a run
#: folder of 6 short synthetic trials). Every other command is only checked: a full
#: experiment or more (make run, make test, make bench, make soak, the gantry run, the
#: 32-trial runs of ARGS=...), a robot or the ros2 CLI (ros2 run, ros2 bag record), or
#: tens of seconds of CPU each (--law all and --predict at dt = 1 ms, law_tables gantry,
#: the benchmarks).
RUN: tuple[tuple[str, int], ...] = (
    ('scripts/ros_env.sh python scripts/learn_from_bag.py BAG --out next', 0),
    ('scripts/ros_env.sh python scripts/replay_bag.py next --restamp 2', 0),
    ('scripts/ros_env.sh python scripts/run_experiment.py --help', 0),
    ('scripts/ros_env.sh python scripts/build_report.py runs/<run>', 0),
    ('scripts/ros_env.sh python scripts/replay_bag.py runs/<run>/bags/trial_0005 --rate 1.0', 0),
    ('scripts/ros_env.sh python scripts/replay_bag.py runs/<run> --rate 0', 0),
    ('scripts/ros_env.sh python scripts/analyze_convergence.py --lead 0 --plot lead0.png', 2),
    ('scripts/ros_env.sh python -c "import numpy as np; from trajectory_server.profiles', 0),
    ("printf 'rigid_slider: {}", 0),
    ('scripts/ros_env.sh python scripts/simulate_laws.py --model-file slider.yaml', 0),
    ('scripts/ros_env.sh python scripts/law_tables.py saturated --limit-a 3.0', 0),
)


def run_plan(everything: list[Command]) -> list[tuple[str, int, list[Command]]]:
    """(command text, exit code, the doc lines showing it) of each :data:`RUN` entry;
    AssertionError for an entry that matches no command, or two different ones.
    """
    plan = []
    for start, code in RUN:
        shown = [c for c in everything if bare(c.text).startswith(start)]
        texts = {bare(c.text) for c in shown}
        assert len(texts) == 1, f'RUN entry {start!r} matches {sorted(texts) or "no command"}'
        plan.append((texts.pop(), code, shown))
    return plan
