"""The default design model of a run: the rigid slider with the run's own slider_sim
parameters (mass, motor constant, friction, its slope) and the PD gains pd_controller
uses, written as a ``rigid_slider`` model file (``ilc_model.model_file``) into the
run folder and given to ilc_learner as its ``model_file``. So a run with ``--set
slider_sim.mass_kg=0.39`` designs for 0.39 kg (norm_optimal: the friction linearised
along every trial, LTV), and the design check, which reads params.yaml, analyses the
same file. A ``model_file`` the experiment sets (e.g. a design 30 % off) is kept.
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
    returns the file, or None when nothing was done. With several joints it uses the
    plain ``<name>`` values (every joint's default).
    """
    from ilc_controller.laws import MODEL_LAWS
    from ilc_model.model_file import write_rigid_slider_model
    learner = effective.get('ilc_learner', {})
    if learner.get('law') not in MODEL_LAWS or learner.get('model_file'):
        return None
    path = write_rigid_slider_model(Path(run_dir) / DESIGN_MODEL_FILE,
                                    effective['slider_sim'],
                                    effective['pd_controller']).resolve()
    learner['model_file'] = str(path)
    for spec in specs:
        if spec.name == 'ilc_learner':
            spec.parameters['model_file'] = str(path)
    return path
