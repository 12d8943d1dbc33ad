"""The default design model of a run: the rigid slider with the run's own slider_sim
parameters (mass, motor constant, friction, its slope) and the PD gains pd_controller
uses, written as a ``rigid_slider`` model file (``ilc_model.model_file``) into the
run folder and given to ilc_learner as its ``model_file``. So a run with ``--set
slider_sim.mass_kg=0.39`` designs for 0.39 kg (norm_optimal: the friction linearised
along every trial, LTV), and the design check, which reads params.yaml, analyses the
same file. A ``model_file`` the experiment sets (e.g. a design 30 % off) is kept.

With several joints the file is a coupled model file (``ilc_model.coupled_file``):
every joint's rigid slider and PD and slider_sim's ``force_coupling``. A MIMO law
(``laws.MIMO_LAWS``) learns on the coupled model, a one-joint law each joint on its own.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

#: The file in the run folder.
DESIGN_MODEL_FILE = 'design_model.yaml'


def provide_design_model(run_dir: Path, specs: Sequence[Any],
                         effective: dict[str, dict[str, Any]]) -> Path | None:
    """Write ``run_dir/design_model.yaml`` and set it as ilc_learner's ``model_file`` (in
    its launch spec and in ``effective``) when its law needs a model and it has none;
    returns the file, or None when nothing was done. Several joints: the coupled model
    file of every joint (:func:`coupled_run_document`); one: the plain ``<name>`` values.
    """
    from ilc_controller.laws import MODEL_LAWS
    from ilc_model.coupled_file import write_coupled_model
    from ilc_model.model_file import write_rigid_slider_model
    learner = effective.get('ilc_learner', {})
    if learner.get('law') not in MODEL_LAWS or learner.get('model_file'):
        return None
    out = Path(run_dir) / DESIGN_MODEL_FILE
    joints = list(learner.get('joint_names') or [])
    if len(joints) > 1:
        path = write_coupled_model(out, coupled_run_document(effective)).resolve()
    else:
        path = write_rigid_slider_model(out, effective['slider_sim'],
                                        effective['pd_controller']).resolve()
    learner['model_file'] = str(path)
    for spec in specs:
        if spec.name == 'ilc_learner':
            spec.parameters['model_file'] = str(path)
    return path


def coupled_run_document(effective: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The coupled model document (``ilc_model.coupled_file``) of a run's effective
    parameters: slider_sim's and pd_controller's values of each of ilc_learner's
    ``joint_names`` (``<joint>.<name>`` applied) and slider_sim's ``force_coupling``.
    """
    from ilc_model.coupled_file import coupled_document
    from ilc_motion_common.params import joint_values
    joints = [str(j) for j in effective['ilc_learner']['joint_names']]
    sim, pd = effective['slider_sim'], effective['pd_controller']
    return coupled_document(joints, [joint_values(sim, j) for j in joints],
                            [joint_values(pd, j) for j in joints],
                            list(sim.get('force_coupling') or []))
