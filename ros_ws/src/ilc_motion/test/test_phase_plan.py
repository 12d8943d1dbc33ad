"""The experiment plan owns the phase of each trial (orchestrator.trial_phase)."""
from __future__ import annotations

import pytest

from ilc_motion.experiment import ExperimentConfig, ExperimentError, trial_phase
from ilc_motion_common.array_codec import PHASE_ILC, PHASE_LFFC, PHASE_PD


def test_pd_then_lffc_trials_then_ilc() -> None:
    assert [trial_phase(k, 2) for k in range(5)] == [PHASE_PD, PHASE_LFFC, PHASE_LFFC,
                                                     PHASE_ILC, PHASE_ILC]
    assert [trial_phase(k, 0) for k in range(3)] == [PHASE_PD, PHASE_ILC, PHASE_ILC]
    assert [trial_phase(k, 1, pd_only=True) for k in range(3)] == [PHASE_PD] * 3


def test_the_default_experiment_plans_one_lffc_trial() -> None:
    from pathlib import Path
    config = ExperimentConfig.from_yaml(Path(__file__).resolve().parents[4] / 'scripts'
                                        / 'config' / 'default_experiment.yaml')
    assert config.lffc_trials == 1
    assert 'lffc_trials' not in config.nodes.get('pd_controller', {})


def test_lffc_trials_as_a_controller_parameter_is_refused_with_the_new_home() -> None:
    with pytest.raises(ExperimentError, match='setting of the experiment'):
        ExperimentConfig(nodes={'pd_controller': {'lffc_trials': 1}}).validate()
    with pytest.raises(ExperimentError, match='lffc_trials must be >= 0'):
        ExperimentConfig(lffc_trials=-1).validate()
