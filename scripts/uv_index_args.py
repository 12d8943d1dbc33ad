#!/usr/bin/env python3
"""Print, one per line, the ``uv pip install`` arguments that give uv the package
indexes pip is configured with here (scripts/setup_venv.sh installs with uv).

uv reads no pip configuration, and these machines keep theirs in pip's files and
``PIP_*`` variables (extra indexes as ``file://`` folders, ``find-links``, a global
constraints file). ``pip config list`` shows every scope in load order, the
environment last, so the last value of a key is the one pip uses. Translated:
``index-url`` → ``--index-url``, each of ``extra-index-url`` → ``--extra-index-url``,
each of ``find-links`` → ``--find-links``, each of ``constraint`` → ``--constraint``.
``--cert`` prints pip's ``cert`` (a CA bundle for SSL_CERT_FILE) instead, or nothing.

Usage: PYTHON uv_index_args.py [--cert]   (PYTHON: the venv's, which has pip)
"""
from __future__ import annotations

import ast
import subprocess
import sys

#: pip option → uv option; pip's lists are whitespace-separated in one value.
OPTIONS = {'index-url': '--index-url', 'extra-index-url': '--extra-index-url',
           'find-links': '--find-links', 'constraint': '--constraint'}


def pip_config(listing: str) -> dict[str, str]:
    """``pip config list`` output → {key: value}, the last scope's value winning."""
    config: dict[str, str] = {}
    for line in listing.splitlines():
        name, sep, value = line.partition('=')
        if not sep or '.' not in name:
            continue
        key = name.rsplit('.', 1)[1]
        try:
            config[key] = str(ast.literal_eval(value))
        except (SyntaxError, ValueError):
            config[key] = value.strip("'\"")
    return config


def uv_args(config: dict[str, str]) -> list[str]:
    """Arguments for uv: pip's index options (see the module docstring)."""
    args: list[str] = []
    for key, option in OPTIONS.items():
        for value in config.get(key, '').split():
            args += [option, value]
    return args


def main(argv: list[str]) -> int:
    listing = subprocess.run([sys.executable, '-m', 'pip', 'config', 'list'],
                             capture_output=True, text=True, check=True).stdout
    config = pip_config(listing)
    if argv[1:] == ['--cert']:
        if config.get('cert'):
            print(config['cert'])
        return 0
    print('\n'.join(uv_args(config)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
