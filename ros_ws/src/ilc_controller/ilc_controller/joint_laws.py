"""The learning law over the joints: one per joint, decoupled, or one MIMO law over
all of them (pure numpy, no rclpy). :func:`joint_laws` decides which.

Several joints (docs/ARCHITECTURE.md, "Several joints"): the laws of
:mod:`ilc_controller.laws` stay one-joint (1-D signals); the learner applies one law
instance per joint, each on its joint's row of the trial's (n_joints, N) signals
(``t`` (N,) shared), and stacks the results: Δu_{k+1} is (n_joints, N) [A].

A law that needs an excitation trial (``needs_excitation``, model_free) is driven the
same way, joint by joint: :meth:`excitation_input` after trial k, :meth:`set_excitation`
with the excitation trial's data, then :meth:`update` with trial k's Δu and data.

A MIMO law (``laws.MIMO_LAWS``) for several joints is one law over all of them
(:class:`CoupledLaw`, the same interface): it takes the (n_joints, N) rows at once, on
the coupled model of those joints (a ``MimoModel`` naming them, e.g. from a coupled
model file, ``ilc_model.coupled_file``).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Sequence

import numpy as np

from .laws import MIMO_LAWS, MODEL_LAWS, JointModels, LearningLaw, law_class, make_law

__all__ = ['JointLaws', 'CoupledLaw', 'joint_laws', 'mimo_joint_law']


class JointLaws:
    """The laws of joints ``joint_names`` (one each, in order), applied row by row."""

    def __init__(self, laws: Sequence[LearningLaw], joint_names: Sequence[str]) -> None:
        if not laws or len(laws) != len(joint_names):
            raise ValueError(f'{len(laws)} laws for joints {list(joint_names)}: give one per '
                             'joint')
        self.laws = list(laws)
        self.joint_names = tuple(joint_names)

    @property
    def needs_excitation(self) -> bool:
        """The laws need an excitation trial before each update (model_free)."""
        return any(getattr(law, 'needs_excitation', False) for law in self.laws)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_{k+1} (n_joints, N) [A] from the Δu_k applied (n_joints, N) and the trial's
        signals (``t`` (N,), the others (n_joints, N)); law j sees joint j's 1-D rows.
        ValueError (from a law, or for a shape that does not fit) names the joint.
        """
        return self._per_joint('update', trial, delta_u)

    def excitation_input(self, delta_u: np.ndarray,
                         trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """The excitation trial's feed-forward (n_joints, N) [A] after trial k (Δu_k and
        its data, as :meth:`update`); ValueError if a law has no excitation trial.
        """
        if not self.needs_excitation:
            raise ValueError('the learning law needs no excitation trial')
        return self._per_joint('excitation_input', trial, delta_u)

    def set_excitation(self, trial_exc: Mapping[str, np.ndarray]) -> None:
        """The excitation trial's data (its signals as :meth:`update`'s)."""
        if not self.needs_excitation:
            raise ValueError('the learning law needs no excitation trial')
        self._per_joint('set_excitation', trial_exc)

    def _per_joint(self, method: str, trial: Mapping[str, np.ndarray],
                   delta_u: np.ndarray | None = None) -> np.ndarray:
        """``law.<method>([Δu row,] joint signals)`` for every joint, results stacked."""
        nj = len(self.laws)
        du = None
        if delta_u is not None:
            du = np.asarray(delta_u, dtype=np.float64)
            if du.ndim != 2 or du.shape[0] != nj:
                raise ValueError(f'Δu has shape {du.shape}, expected ({nj}, N) for joints '
                                 f'{list(self.joint_names)}')
        rows = []
        for j, (law, joint) in enumerate(zip(self.laws, self.joint_names)):
            signals = {name: np.asarray(v) if np.ndim(v) == 1 else np.asarray(v)[j]
                       for name, v in trial.items()}
            call = getattr(law, method)
            try:
                rows.append(call(signals) if du is None else call(du[j], signals))
            except ValueError as exc:
                raise ValueError(f'joint {joint}: {exc}' if nj > 1 else str(exc)) from None
        return np.empty((0, 0)) if du is None else np.vstack(rows)

    @property
    def limit_active(self) -> bool:
        """The last update of some joint was projected onto the current limit."""
        return any(law.limit_active for law in self.laws)

    @property
    def limited_samples(self) -> int:
        """Samples clipped in the last update, summed over the joints."""
        return sum(int(law.limited_samples) for law in self.laws if law.limit_active)


class CoupledLaw:
    """One MIMO law over all the joints ``joint_names`` (:class:`JointLaws`' interface):
    ``update`` gives it the trial's (n_joints, N) rows at once.
    """

    needs_excitation = False

    def __init__(self, law: LearningLaw, joint_names: Sequence[str]) -> None:
        self.laws = [law]
        self.joint_names = tuple(joint_names)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_{k+1} (n_joints, N) [A] from Δu_k (n_joints, N) and trial k's ``e`` rows
        (n_joints, N) [m], e = r − y, all joints at once.
        """
        return np.asarray(self.laws[0].update(delta_u, trial), dtype=np.float64)

    def excitation_input(self, delta_u: np.ndarray,
                         trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """A MIMO law has no excitation trial: ValueError."""
        raise ValueError('the learning law needs no excitation trial')

    def set_excitation(self, trial_exc: Mapping[str, np.ndarray]) -> None:
        """A MIMO law has no excitation trial: ValueError."""
        raise ValueError('the learning law needs no excitation trial')

    @property
    def limit_active(self) -> bool:
        """The last update was projected onto the current limit (some joint)."""
        return bool(self.laws[0].limit_active)

    @property
    def limited_samples(self) -> int:
        """Samples clipped in the last update, over every joint."""
        return int(self.laws[0].limited_samples) if self.limit_active else 0


#: The weight fields of ``mimo_norm_optimal`` that may differ per joint: the joint's
#: value over the first joint's is its factor (``joint_error_scale``, ``joint_change_scale``).
_JOINT_WEIGHTS = {'error_weight': 'joint_error_scale', 'change_weight': 'joint_change_scale'}


def mimo_joint_law(name: str, settings: Sequence[Any], joint_names: Sequence[str],
                   model: Any, dt: float, current_limit_a: float) -> LearningLaw:
    """MIMO law ``name`` over all ``joint_names`` from their settings (one each, in order):
    the first joint's, with each joint's ``error_weight`` / ``change_weight`` (of
    ``mimo_norm_optimal``) as its factor over the first's; every other field must agree.
    ``model``: a ``MimoModel`` of those joints (its ``joint_names``, when named, in the
    same order). ValueError naming what does not fit.
    """
    from ilc_model.mimo_model import MimoModel
    joints = list(joint_names)
    if not isinstance(model, MimoModel) or model.n_inputs != len(joints) \
            or (model.joint_names and list(model.joint_names) != joints):
        got = (f'{type(model).__name__}' if not isinstance(model, MimoModel)
               else f'a model of joints {list(model.joint_names) or model.n_inputs}')
        raise ValueError(f'law {name} learns joints {joints} at once on their coupled model, '
                         f'got {got}: give a coupled model file of those joints '
                         '(ilc_model.coupled_file; the experiment writes one)')
    first = settings[0]
    scales: dict[str, list[float]] = {}
    if name == 'mimo_norm_optimal':
        scales = {kw: [getattr(s, f) / getattr(first, f) for s in settings]
                  for f, kw in _JOINT_WEIGHTS.items()}
    same = {f: getattr(first, f) for f in _JOINT_WEIGHTS} if scales else {}
    for joint, st in zip(joints, settings):
        if dataclasses.replace(st, **same) != first:
            differ = [f.name for f in dataclasses.fields(st)
                      if f.name not in same and getattr(st, f.name) != getattr(first, f.name)]
            raise ValueError(f'law {name} has one {", ".join(differ)} for all joints: joint '
                             f'{joint} differs from joint {joints[0]}')
    law_cls: Any = law_class(name)
    return law_cls(first, model, dt, current_limit_a, **scales)


def joint_laws(name: str, settings: Sequence[Any], joint_names: Sequence[str], model: Any,
               dt: float, current_limit_a: float) -> JointLaws | CoupledLaw:
    """The law ``name`` over ``joint_names`` (settings one per joint, in order): a MIMO
    law for several joints once over all of them (:func:`mimo_joint_law`), every other
    law (and one joint) one instance per joint, on ``model`` or, for ``laws.JointModels``,
    on its joint's model. ValueError for a model that does not fit the joints.
    """
    if name in MIMO_LAWS and len(joint_names) > 1:
        return CoupledLaw(mimo_joint_law(name, settings, joint_names, model, dt,
                                         current_limit_a), joint_names)
    models = [model] * len(settings)
    if isinstance(model, JointModels):
        if list(model.joint_names) != list(joint_names):
            raise ValueError(f'the model file has joints {list(model.joint_names)}, the '
                             f'learner {list(joint_names)}')
        models = list(model.models)
    elif name in MODEL_LAWS and len(joint_names) > 1:
        raise ValueError(f'law {name} for joints {list(joint_names)} needs a model of each '
                         'joint: give their coupled model file (ilc_model.coupled_file)')
    return JointLaws([make_law(name, st, m, dt, current_limit_a)
                      for st, m in zip(settings, models)], joint_names)
