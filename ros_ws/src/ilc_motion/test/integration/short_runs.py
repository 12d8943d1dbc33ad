"""A short run of an experiment file for the integration tests: 1 s trials, a chosen
law and number of ILC iterations, generous time-outs for a loaded 2-core machine.
"""
from __future__ import annotations

from pathlib import Path

from ilc_motion.experiment import ExperimentConfig
from ilc_motion.orchestrator import Orchestrator


def short_run(config_file: Path, run_dir: Path, law: str, iterations: int) -> Orchestrator:
    """Run ``config_file`` with 1 s trials and ``law`` for ``iterations`` ILC iterations
    in ``run_dir``; the finished orchestrator (results, events) is returned.
    """
    from rich.console import Console
    config = ExperimentConfig.from_yaml(config_file)
    config.iterations = iterations
    config.trial_timeout_s = 30.0
    config.ready_timeout_s = 30.0
    config.nodes['trajectory_server']['duration_s'] = 1.0
    config.nodes['ilc_learner']['law'] = law
    orch = Orchestrator(config, run_dir=run_dir, console=Console(width=120, highlight=False))
    orch.run()
    return orch
