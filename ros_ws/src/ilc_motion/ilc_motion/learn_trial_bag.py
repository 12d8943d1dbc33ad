"""learn_from_bag on a trial bag of this project's own runs (``ilc/trial_data``, e.g.
``runs/<run>/bags/trial_0003``): the live ilc_learner's Δu_{k+1} [A], offline.

The learner is ilc_learner's own (:class:`ilc_controller.learner.Learner`, any law but
model_free, a MIMO law over all joints at once): its parameters are the run's
(``<run>/params.yaml``, ``nodes.ilc_learner``) when the bag sits in a run folder,
else ilc_learner's defaults, then the command's flags; a model-based law's design model
is the run's ``design_model.yaml`` (the one the live learner read) unless --model-file
says otherwise. Learning trial k from its bag gives the Δu_{k+1} the live learner
published (the next trial's ``u_ff``), as long as the live learner's divergence guard
did not freeze it (the guard's history is that of earlier trials, not in one bag).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ilc_motion.bags import BagError

__all__ = ['is_trial_bag', 'learn_trial_bag', 'run_learner_params']


def is_trial_bag(bag: Path) -> Any:
    """The last ``ilc/trial_data`` of ``bag`` (an ``array_codec`` Trial), or None for a
    bag without one (a JTC robot's bag).
    """
    from ilc_motion.bags import read_trial
    try:
        return read_trial(bag)
    except Exception:  # noqa: BLE001 - no trial data, or not a readable bag: the JTC path says why
        return None


def run_learner_params(bag: Path) -> tuple[dict[str, Any], Path | None]:
    """(ilc_learner's parameters of the run the bag belongs to, the run folder), or
    ({}, None) when the bag is not in a run folder (``<run>/bags/<bag>``).
    """
    import yaml

    from ilc_motion.experiment import PARAMS_FILE
    run = bag.resolve().parent.parent
    path = run / PARAMS_FILE
    if not path.is_file():
        return {}, None
    doc = yaml.safe_load(path.read_text()) or {}
    params = dict((doc.get('nodes') or {}).get('ilc_learner') or {})
    return params, run


def learner_parameters(bag: Path, flags: Mapping[str, Any], joints: Sequence[str]
                       ) -> tuple[dict[str, Any], str]:
    """ilc_learner's parameter values for learning offline from ``bag`` (module
    docstring) and where they came from (text).
    """
    from ilc_controller.learner_params import PARAMETERS

    from ilc_motion.design_model import DESIGN_MODEL_FILE
    params: dict[str, Any] = {s.name: s.default for s in PARAMETERS}
    run_params, run = run_learner_params(bag)
    params.update(run_params)
    source = f'the run {run}' if run is not None else "ilc_learner's defaults"
    if run is not None and (run / DESIGN_MODEL_FILE).is_file():
        params['model_file'] = str(run / DESIGN_MODEL_FILE)
    params.update(flags)
    params.update({'joint_names': list(joints), 'resume': False, 'storage_dir': ''})
    return params, source


def learn_trial_bag(bag: Path, trial: Any, out: Path, flags: Mapping[str, Any]) -> str:
    """Learn Δu_{k+1} [A] from the trial of ``bag`` and write OUT.npy ((n_joints, N),
    float64) and OUT.csv (t_s, <joint>_A); the summary to print. ValueError: the
    arguments do not make a learner (the caller's exit 2); BagError: the learner refused
    the trial.
    """
    from ilc_controller.learner import Learner, TrialInput
    from ilc_controller.learner_settings import learner_config
    joints = tuple(trial.joint_names)
    params, source = learner_parameters(bag, flags, joints)
    signals = {k: np.asarray(v, dtype=np.float64) for k, v in trial.signals.items()
               if k != 't'}
    u_ff = np.atleast_2d(signals['u_ff'])
    n = u_ff.shape[1]
    config = learner_config(params)
    learner = Learner(config)
    learner.start(n, float(trial.dt_s), u_ff)
    done = learner.learn(TrialInput(0, signals, joints, trial.phase))
    if not done.accepted:
        raise BagError(f'{bag}: the learner refused trial {trial.trial}: {done.reason}')
    next_du = np.asarray(done.delta_u, dtype=np.float64)
    paths = [out.with_name(out.name + ext) for ext in ('.npy', '.csv')]
    np.save(paths[0], next_du)
    table = np.column_stack([np.arange(n) * float(trial.dt_s), next_du.T])
    np.savetxt(paths[1], table, delimiter=',', comments='',
               header=','.join(['t_s'] + [f'{j}_A' for j in joints]), fmt='%.17g')
    peaks = ', '.join(f'{j} {p:.3e} m' for j, p in zip(joints, done.peaks_m))
    return (f'trial {trial.trial} of {bag} (ilc/trial_data, {len(joints)} joint(s), '
            f'N = {n}): max|e| {peaks}; law {config.law}, learner parameters of {source}'
            + (f', model file {params["model_file"]}' if params['model_file'] else '')
            + f'\nnext feed-forward Δu_{trial.trial + 1}: max|Δu| '
            f'{float(np.max(np.abs(next_du))):.4f} A -> ' + ', '.join(map(str, paths)))
