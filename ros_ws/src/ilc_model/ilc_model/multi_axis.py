"""Several slider axes in lockstep with a force coupling between them (pure numpy)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .simulation import SliderSimulation

__all__ = ['MultiAxisSimulation', 'coupling_problems']


def coupling_problems(coupling: ArrayLike, n_joints: int) -> list[str]:
    """Why ``coupling`` cannot be the force coupling of ``n_joints`` joints (empty =
    fine): n×n (nested or flat row-major, n² values), finite, zero diagonal.
    """
    try:
        c = np.asarray(coupling, dtype=np.float64)
    except (TypeError, ValueError):
        return [f'force_coupling = {coupling!r}: not a matrix of numbers']
    n = int(n_joints)
    if c.size != n * n or (c.ndim == 2 and c.shape != (n, n)) or c.ndim > 2:
        return [f'force_coupling has {c.size} value(s) (shape {c.shape}); {n} joint(s) need '
                f'a {n}x{n} matrix, {n * n} values row-major (entry (i, j) = fraction of '
                "joint j's motor force acting on joint i)"]
    c = c.reshape(n, n)
    if not np.all(np.isfinite(c)):
        return [f'force_coupling = {c.ravel().tolist()!r} holds non-finite values']
    diag = np.flatnonzero(np.diag(c))
    if diag.size:
        i = int(diag[0])
        return [f'force_coupling entry ({i}, {i}) = {float(c[i, i])!r}: the diagonal must be 0 '
                "(a joint's own motor force is its motor constant's business)"]
    return []


class MultiAxisSimulation:
    """n axes in lockstep: one :class:`SliderSimulation` per joint plus an optional
    force coupling between them.

    Coupling (a physical force, not a signal): entry (i, j) of ``force_coupling`` (n×n,
    zero diagonal) is the fraction of joint j's motor force km_j·i_j (after joint j's
    current limit) that acts on joint i's slider, as an external force (where the
    disturbance acts), held over the sample with the currents (exact under ZOH for the
    linear part, as the disturbance). Example: an XY gantry whose Y rail is out of
    square with X by an angle θ pushes the Y carriage with sin θ of the X motor's
    force and vice versa, ``[[0, sin θ], [sin θ, 0]]`` (the cos θ ≈ 1 − θ²/2 left on
    each axis belongs in its own motor constant). Joint i's motor force ``last_force_n``
    is its own km_i·i_i only.

    Each joint keeps its own parameters, disturbance, noise and current limit; joint j
    is built with ``joint_index=j`` (see :class:`SliderSimulation`): with equal seeds,
    joint 0 draws what a lone axis draws and joint j > 0 draws from streams that append
    j, so the joints' noises are independent. One joint without coupling gives exactly
    (bit for bit) what its :class:`SliderSimulation` gives alone.

    Parameters
    ----------
    joints : one SliderSimulation per joint, all with the same dt.
    joint_names : the joints' names, in order (distinct).
    force_coupling : n×n fractions (nested or n² values row-major); None or all zero
        = no coupling.

    Attributes
    ----------
    dt, n_joints, joint_names, joints, force_coupling ((n, n) array or None), n,
    time_s; ``last_force_n`` / ``last_current_a``: (n,) arrays of the previous step.
    """

    def __init__(self, joints: 'list[SliderSimulation] | tuple[SliderSimulation, ...]',
                 joint_names: 'list[str] | tuple[str, ...]',
                 force_coupling: ArrayLike | None = None) -> None:
        joints = tuple(joints)
        names = tuple(str(n) for n in joint_names)
        if not joints or len(joints) != len(names):
            raise ValueError(f'{len(joints)} simulation(s) for joint_names {list(names)}: '
                             'give one SliderSimulation per joint')
        if len(set(names)) != len(names):
            raise ValueError(f'joint_names {list(names)}: a joint is named twice')
        dts = {j.dt for j in joints}
        if len(dts) != 1:
            raise ValueError(f'the joints have different sample times {sorted(dts)} s')
        self.joints = joints
        self.joint_names = names
        self.n_joints = len(joints)
        self.dt = joints[0].dt
        self.force_coupling: np.ndarray | None = None
        if force_coupling is not None and np.size(force_coupling):
            problems = coupling_problems(force_coupling, self.n_joints)
            if problems:
                raise ValueError(problems[0])
            c = np.asarray(force_coupling, dtype=np.float64).reshape(self.n_joints,
                                                                     self.n_joints)
            if np.any(c):
                self.force_coupling = c
        self._single = joints[0] if self.n_joints == 1 else None
        self._limits = [j.current_limit_a for j in joints]
        self._kms = [j._km for j in joints]
        self._rows = (None if self.force_coupling is None else
                      [[(k, float(c)) for k, c in enumerate(row) if c]
                       for row in self.force_coupling.tolist()])

    def reset(self, trial: int = 0) -> None:
        """Every joint to rest at its initial position, n = 0 (see SliderSimulation)."""
        for j in self.joints:
            j.reset(trial)

    @property
    def n(self) -> int:
        """Current sample index (0 after ``reset``)."""
        return self.joints[0].n

    @property
    def trial(self) -> int:
        return self.joints[0].trial

    @property
    def time_s(self) -> float:
        """Trial time of the current sample, n*dt [s]."""
        return self.joints[0].time_s

    @property
    def last_force_n(self) -> np.ndarray:
        """Each joint's own motor force km·i of the previous step [N], (n,)."""
        return np.array([j.last_force_n for j in self.joints])

    @property
    def last_current_a(self) -> np.ndarray:
        """Each joint's motor current of the previous step after its limit [A], (n,)."""
        return np.array([j.last_current_a for j in self.joints])

    def measurement(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (positions [m], velocities [m/s]) of every joint at sample n, (n,)
        each; positions include each joint's measurement noise.
        """
        if self._single is not None:
            y, v = self._single.measurement()
            return np.array([y]), np.array([v])
        yv = [j.measurement() for j in self.joints]
        return np.array([p[0] for p in yv]), np.array([p[1] for p in yv])

    def sample(self) -> tuple[list[float], list[float], list[float]]:
        """What a state message carries, as plain lists (cheaper than arrays on the
        node's per-sample path): measured positions [m], velocities [m/s] (as
        :meth:`measurement`) and the motor forces of the previous step [N] (as
        ``last_force_n``).
        """
        single = self._single
        if single is not None:
            y, v = single.measurement()
            return [y], [v], [single.last_force_n]
        yv = [j.measurement() for j in self.joints]
        return ([p[0] for p in yv], [p[1] for p in yv],
                [j.last_force_n for j in self.joints])

    def true_output(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free (positions [m], velocities [m/s]) of every joint, (n,) each."""
        yv = [j.true_output() for j in self.joints]
        return np.array([p[0] for p in yv]), np.array([p[1] for p in yv])

    def step(self, currents_a: ArrayLike) -> None:
        """Apply one motor current per joint [A] (each saturated at its limit) over one
        sample, with the coupling forces; n += 1. ValueError (nothing stepped) for a
        wrong number of currents or a non-finite one.
        """
        if type(currents_a) is list:          # the node's effort list: no array round trip
            currents = [float(i) for i in currents_a]
        else:
            currents = np.asarray(currents_a, dtype=np.float64).ravel().tolist()
        if len(currents) != self.n_joints:
            raise ValueError(f'{len(currents)} motor current(s) for {self.n_joints} joint(s) '
                             f'{list(self.joint_names)}')
        for name, i in zip(self.joint_names, currents):
            if not math.isfinite(i):
                raise ValueError(f'motor current of joint {name!r} must be finite, got {i!r}')
        single = self._single
        if single is not None:
            single.step(currents[0])
            return
        rows = self._rows
        if rows is None:
            for j, i in zip(self.joints, currents):
                j.step(i)
            return
        forces = []
        for i, lim, km in zip(currents, self._limits, self._kms):
            forces.append(km * (lim if i > lim else -lim if i < -lim else i))
        for j, i, row in zip(self.joints, currents, rows):
            ext = 0.0
            for k, c in row:
                ext += c * forces[k]
            j.step(i, ext)
