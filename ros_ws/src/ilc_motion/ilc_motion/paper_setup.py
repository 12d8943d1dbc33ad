"""Is a run the paper's experiment? :func:`paper_setup` compares its settings and every
node's effective parameters with :data:`~ilc_motion.experiment.PAPER_EXPERIMENT`'s
(written to params.yaml; the report judges a run against the paper's figures only when
it is).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import ExperimentError
from .experiment import PAPER_EXPERIMENT, ExperimentConfig, node_specs
from .graph_table import NODE_NAMES

#: Experiment settings that change what a run measures (the others: timeouts,
#: recording, process layout, do not).
_SETUP_KEYS = ('name', 'iterations', 'tolerance_m', 'pd_only', 'lffc_trials')
#: Node parameters that belong to the run, not to the setup.
_RUN_LOCAL = frozenset({'storage_dir', 'graph_key_file', 'resume'})


def paper_setup(config: ExperimentConfig, effective: Mapping[str, Mapping[str, Any]]
                ) -> dict[str, Any]:
    """Is this run the paper's experiment (:data:`PAPER_EXPERIMENT`)? Compares the
    experiment's name, iterations, tolerance and PD-only flag and every effective node
    parameter (but the run-local ones) with the paper file's.

    Returns:
        ``{'is_paper': bool, 'file': path, 'differences': ['<key> = <run> (paper: <value>)']}``
        (written to params.yaml; the report reads it).
    """
    try:
        paper = ExperimentConfig.from_yaml(PAPER_EXPERIMENT)
    except (OSError, yaml.YAMLError, ExperimentError) as exc:
        return {'is_paper': False, 'file': str(PAPER_EXPERIMENT),
                'differences': [f'the paper experiment file cannot be read: {exc}']}
    _, paper_effective = node_specs(paper, Path('.'))
    diffs = [f'{key} = {getattr(config, key)!r} (paper: {getattr(paper, key)!r})'
             for key in _SETUP_KEYS if getattr(config, key) != getattr(paper, key)]
    for node in NODE_NAMES:
        run, ref = effective.get(node, {}), paper_effective[node]
        for key in sorted((set(run) | set(ref)) - _RUN_LOCAL):
            if run.get(key) != ref.get(key):
                diffs.append(f'{node}.{key} = {run.get(key)!r} (paper: {ref.get(key)!r})')
    return {'is_paper': not diffs, 'file': str(PAPER_EXPERIMENT), 'differences': diffs}
