"""The closed loop in pure numpy: a :class:`TrialController` against the plant simulator.

The numpy twin of slider_sim + pd_controller in lockstep: for n = 0 .. N−1 the
simulator's measurement (y_n, v_n) stamped n·dt goes to
:meth:`ilc_controller.trial_controller.TrialController.receive` (the very code
pd_controller runs for every state), and the command u_n it returns is applied over
one sample (``sim.step``). So a trial here applies exactly what the nodes apply: in
PD and ILC trials u = u_fb + Δu_k, in LFFC trials u = u_fb + u_lffc (Δu_k not applied).

``sim`` is a ``ilc_model.simulation.SliderSimulation`` (or anything with ``dt``,
``reset(trial)``, ``measurement() -> (m, m/s)`` and ``step(current_a)``), or an
n-joint simulator with ``measurement() -> (positions (n,), velocities (n,))`` and
``step(currents (n,))``; the plant package does not depend on this one
(ilc_controller depends on slider_sim). A one-joint simulator runs the controller's
scalar path (:meth:`TrialController.receive_one`).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .lffc import MRASFeedforward
from .trial_controller import TrialController
from .trial_record import CommandLaw, Phase, TrialRecord

__all__ = ['run_trial', 'simulate_closed_loop']


def run_trial(sim: Any, controller: TrialController, reference: Any,
              delta_u: np.ndarray | None = None, trial: int = 0,
              phase: Phase = Phase.ILC) -> TrialRecord:
    """Run trial ``trial`` of ``controller`` on ``sim`` (reset to trial ``trial`` first).

    ``reference``: dt [s] (equal to ``sim.dt``), position [m], velocity [m/s] and, for
    an LFFC trial, acceleration [m/s²]; ``delta_u``: Δu_k [A] (None = zeros). A state
    the controller does not answer (a non-finite measurement) raises ValueError.
    """
    if abs(float(reference.dt) - sim.dt) > 1e-12 * sim.dt:
        raise ValueError(f'reference dt {reference.dt} differs from the simulator dt {sim.dt}')
    sim.reset(trial)
    controller.arm(trial, reference, delta_u, phase)
    measure, step = sim.measurement, sim.step
    dt_ns = controller.dt_ns
    scalar = np.ndim(measure()[0]) == 0
    if scalar and controller.n_joints != 1:
        raise ValueError(f'a one-joint simulator for a controller of joints '
                         f'{list(controller.joint_names)}')
    receive = controller.receive_one if scalar else controller.receive
    for n in range(controller.n_samples):
        y, v = measure()
        u = receive(n * dt_ns, (y,), (v,)) if scalar else receive(n * dt_ns, y, v)
        if u is None:
            text = controller.faults[-1].text if controller.faults else 'not answered'
            raise ValueError(f'closed loop stopped: {text}')
        step(u)
    return controller.record()


def simulate_closed_loop(sim: Any, reference: Any, pd: CommandLaw | Sequence[CommandLaw],
                         delta_u: np.ndarray | None = None, trial: int = 0,
                         lffc: MRASFeedforward | Sequence[MRASFeedforward] | None = None,
                         phase: Phase | None = None, current_limit_a: float = math.inf,
                         joint_names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """One trial's signals (:class:`TrialRecord` ``signals``) with PD law ``pd``.

    ``phase`` None: LFFC with ``lffc`` (then Δu is not applied; the LFFC is not
    reset, its parameters carry over from trial to trial), else PD in trial 0, ILC
    after. ``current_limit_a``: refuse a Δu above it [A] as pd_controller does
    (default none: a diverging law's simulation goes on; the drive's saturation is
    the simulator's ``current_limit_a``).

    One PD law (the one-joint call): the signals are 1-D (N,) arrays, as the
    one-joint analysis and laws take them. A sequence of laws, one per joint
    (``joint_names``, ``lffc`` one per joint): (n_joints, N) arrays, ``t`` (N,).
    """
    if phase is None:
        phase = Phase.LFFC if lffc is not None else (Phase.PD if trial == 0 else Phase.ILC)
    controller = TrialController(pd, lffc, current_limit_a, joint_names)
    record = run_trial(sim, controller, reference, delta_u, trial, phase)
    if isinstance(pd, (list, tuple)):
        return record.signals
    return record.joint_signals(0)
