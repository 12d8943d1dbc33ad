"""The coupled model of several joints as a model file (pure numpy / PyYAML).

The MIMO laws (``mimo_norm_optimal``, ``mimo_gradient``, ``mimo_inverse``) learn all
joints at once on their coupled closed loop (``mimo_model.coupled_closed_loop``). This
file kind holds what that model is built from: each joint's rigid slider and PD (as a
``rigid_slider`` model file, ``ilc_model.model_file``) and slider_sim's
``force_coupling``:

    joints:
      - name: gantry_x
        rigid_slider: {mass_kg: 0.9, viscous_friction_ns_per_m: 6.0}
        pd: {kp_a_per_m: 623.3, kd_as_per_m: 12.84}
      - name: gantry_y
        rigid_slider: {}
        pd: {kp_a_per_m: 207.8, kd_as_per_m: 4.10}
    force_coupling: [0.0, 0.07, 0.07, 0.0]   # n×n row-major, entry (i, j): the fraction
                                             # of joint j's motor force acting on joint i

The experiment writes one into the run folder from the run's slider_sim and
pd_controller parameters (``coupled_document``), so the learner's model is the
simulated gantry's. The MIMO laws take ``coupled_model`` (LTI, Coulomb friction left
out); the one-joint laws on several joints take each joint's own document
(``joint_documents``, the coupling left out: they learn it as a repeating disturbance).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from .errors import ModelFileError

__all__ = ['COUPLED_KEYS', 'is_coupled', 'coupled_document', 'write_coupled_model',
           'coupled_model', 'coupled_joint_names', 'read_coupled',
           'joint_documents']

#: The top-level keys of a coupled model file.
COUPLED_KEYS = ('joints', 'force_coupling')


def is_coupled(doc: Any) -> bool:
    """``doc`` (a parsed model file) is a coupled model file (it has ``joints``)."""
    return isinstance(doc, Mapping) and 'joints' in doc


def coupled_document(joint_names: Sequence[str], slider_params: Sequence[Mapping[str, Any]],
                     pd_params: Sequence[Mapping[str, Any]],
                     force_coupling: Sequence[float] | None) -> dict[str, Any]:
    """The coupled model document of ``joint_names``: joint j's slider_sim values
    ``slider_params[j]`` and pd_controller values ``pd_params[j]`` (plain names, other
    keys ignored) and slider_sim's ``force_coupling`` (n² values row-major, or empty).
    """
    from .model_file import rigid_slider_document
    if not (len(joint_names) == len(slider_params) == len(pd_params)):
        raise ValueError(f'{len(slider_params)} slider and {len(pd_params)} PD parameter '
                         f'sets for joints {list(joint_names)}: give one each')
    joints = [{'name': str(name), **rigid_slider_document(sim, pd)}
              for name, sim, pd in zip(joint_names, slider_params, pd_params)]
    return {'joints': joints,
            'force_coupling': [float(c) for c in (force_coupling or [])]}


def write_coupled_model(path: str | Path, doc: Mapping[str, Any]) -> Path:
    """Write the coupled model document ``doc`` as YAML at ``path``."""
    import yaml
    out = Path(path)
    out.write_text('# design model: the coupled joints and PDs of this run '
                   '(ilc_model.coupled_file)\n' + yaml.safe_dump(dict(doc), sort_keys=False))
    return out


def _joint_entries(doc: Mapping[str, Any], where: str) -> list[Mapping[str, Any]]:
    """The ``joints`` list of ``doc``, checked (ModelFileError)."""
    unknown = sorted(set(doc) - set(COUPLED_KEYS))
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} (known: '
                             f'{", ".join(COUPLED_KEYS)})')
    joints = doc['joints']
    if not isinstance(joints, list) or not joints \
            or not all(isinstance(j, Mapping) and 'name' in j for j in joints):
        raise ModelFileError(f'{where}: joints must be a list of mappings, each with a '
                             'name, rigid_slider and pd')
    return joints


def coupled_joint_names(doc: Mapping[str, Any], where: str = 'model') -> tuple[str, ...]:
    """The joint names of a coupled model document, in order."""
    return tuple(str(j['name']) for j in _joint_entries(doc, where))


def coupled_model(doc: Mapping[str, Any], dt: float, where: str = 'model') -> Any:
    """The ``mimo_model.MimoModel`` Δu (n_joints) [A] → y (n_joints) [m] of a coupled
    model document at sample time ``dt`` [s]: each joint's rigid plant (Coulomb friction
    left out) under its PD, coupled by ``force_coupling``. ModelFileError naming the
    joint for a bad entry.
    """
    from .mimo_model import coupled_closed_loop
    from .model_file import rigid_slider_loop
    from .multi_axis import MultiAxisSimulation
    from .simulation import SliderSimulation
    sims, kps, kds = [], [], []
    names = coupled_joint_names(doc, where)
    for name, joint_doc in zip(names, joint_documents(doc, where)):
        plant, kp, kd = rigid_slider_loop(joint_doc, f'{where}: joint {name}')
        sims.append(SliderSimulation(plant, dt))
        kps.append(kp)
        kds.append(kd)
    try:
        sim = MultiAxisSimulation(sims, names, doc.get('force_coupling') or None)
        return coupled_closed_loop(sim, kps, kds, dt)
    except ValueError as exc:
        raise ModelFileError(f'{where}: {exc}') from None


def read_coupled(path: str | Path) -> Any:
    """The parsed coupled model document of the model file ``path``, None when the file
    is another kind (a pickle, a measured frequency response, a one-joint file).
    """
    from .frequency_response import FREQUENCY_RESPONSE_SUFFIX
    from .model_file import PICKLE_SUFFIXES, read_document
    p = Path(path)
    if p.suffix.lower() in (*PICKLE_SUFFIXES, FREQUENCY_RESPONSE_SUFFIX):
        return None
    doc = read_document(p)
    return doc if is_coupled(doc) else None


def joint_documents(doc: Mapping[str, Any], where: str = 'model') -> list[dict[str, Any]]:
    """Each joint's ``rigid_slider`` model document (``ilc_model.model_file``) of a
    coupled model document, in order (the coupling left out).
    """
    return [{k: v for k, v in entry.items() if k != 'name'}
            for entry in _joint_entries(doc, where)]
