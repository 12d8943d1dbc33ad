"""Offline ILC iterations: a learning law against a simulated loop, no ROS graph.

Pure numpy / scipy / python-control (no rclpy). Two loops run a trial of N samples
at dt [s] for a feed-forward Δu [A] and give the trial data the laws take (keys t
[s], r, y [m], v [m/s], e = r − y [m], u_fb, u_ff = Δu, u = u_fb + u_ff [A]):

- ``LinearLoop``: a model file's plant G (current [A] → position [m]) and optional
  controller C (e [m] → current [A]), discrete at dt (``lti_section.control_system``):
  u = C(r − y_m) + Δu, y = G u, y_m = y + noise (what is recorded and fed back);
  without a controller u = Δu and u_fb = 0. Each channel of the interconnection
  (r, Δu, noise → y, u_fb) runs as ``scipy.signal.lfilter`` of its transfer
  function, O(N) (the state space stepped by ``scipy.signal.dlsim`` instead when
  the transfer functions' impulse responses are not exact to 1e-9); v is the
  central difference of the noise-free y (slider_sim also measures the velocity
  without noise).
- ``SliderLoop``: a ``rigid_slider`` document, run as the project's nonlinear numpy
  loop (``closed_loop.simulate_closed_loop`` on a ``slider_sim`` SliderSimulation:
  Coulomb friction, the default step disturbance, the drive's current limit).

``run_iterations(law, loop, iterations)`` runs trial 0 (Δu = 0), then for each
iteration the law's update and the next trial; a law that needs excitation trials
(model_free) gets one before each update (``excitation_input``, ``set_excitation``).
``lifted_iterations`` runs a law on the design model's lifted recursion
e_k = e_0 − P Δu_k instead of a loop: the prediction the loop is checked against
(``predicted_errors`` from a model file).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Protocol

import numpy as np

from .laws import MODEL_LAWS, LearningLaw, make_law, model_from_file
from .metrics import trial_metrics
from ilc_model.lti_section import control_system
from ilc_model.mimo_file import refuse_mimo
from ilc_model.model_file import (PICKLE_SUFFIXES, ModelFileError, load_control_pickle,
                                  read_document)

__all__ = ['TrialLoop', 'LinearLoop', 'SliderLoop', 'load_loop', 'model_file_dt', 'build_law',
           'TrialResult', 'LawRun', 'run_iterations', 'predicted_errors',
           'DIVERGENCE_FACTOR']

#: A run diverged when a trial's max|e| exceeds this many times trial 0's (or is not finite).
DIVERGENCE_FACTOR = 10.0


class TrialLoop(Protocol):
    """One trial of a loop: ``run(delta_u [A], trial, excitation) -> trial data``."""

    dt: float
    n: int
    r: np.ndarray            # the reference position [m], n samples
    current_limit_a: float

    def run(self, delta_u: np.ndarray, trial: int,
            excitation: bool = False) -> dict[str, np.ndarray]: ...


def _noise(std_m: float, seed: int, trial: int, n: int) -> np.ndarray:
    """White measurement noise [m] of trial ``trial``, seeded with (seed, trial)."""
    if std_m == 0.0:
        return np.zeros(n)
    return std_m * np.random.default_rng([int(seed), int(trial)]).standard_normal(n)


class LinearLoop:
    """The LTI loop of a model file (module docstring); ``plant``/``controller`` are
    discrete python-control systems at the reference's dt (``controller`` None: none).
    """

    current_limit_a = math.inf

    def __init__(self, plant: Any, controller: Any, reference: Any,
                 noise_std_m: float = 0.0, seed: int = 0) -> None:
        import control
        if not (math.isfinite(noise_std_m) and noise_std_m >= 0.0):
            raise ValueError(f'noise_std_m must be finite and >= 0, got {noise_std_m!r}')
        self.dt, self.n = float(reference.dt), int(reference.n)
        self.r = np.asarray(reference.position, dtype=float)
        self.noise_std_m, self.seed = float(noise_std_m), int(seed)
        self.has_controller = controller is not None
        g = control.ss(plant, inputs='u', outputs='y')
        if controller is None:
            loop = g
        else:
            c = control.ss(controller, inputs='w', outputs='u_fb')
            loop = control.interconnect(
                [g, c, control.summing_junction(['r', '-y', '-n'], 'w'),
                 control.summing_junction(['u_fb', 'du'], 'u')],
                inplist=['r', 'du', 'n'], outlist=['y', 'u_fb'])
        poles = np.linalg.eigvals(loop.A) if loop.nstates else np.zeros(0)
        if poles.size and np.max(np.abs(poles)) >= 1.0:
            raise ValueError(f'the loop is not stable (largest pole magnitude '
                             f'{float(np.max(np.abs(poles))):.6g} >= 1)')
        self._ss = tuple(np.asarray(m, dtype=float) for m in (loop.A, loop.B, loop.C, loop.D))
        self._channels = self._transfer_functions()
        self.exact_state_space = not self._transfer_functions_agree()
        self._free = self._response(0, self.r) if self.has_controller else None

    def _transfer_functions(self) -> list[list[tuple[np.ndarray, np.ndarray]]]:
        """[input][output] (num, den) in powers of z⁻¹ of the loop's state space."""
        import scipy.signal
        a, b, c, d = self._ss
        if a.size == 0:   # a static gain
            return [[(d[i, j:j + 1], np.ones(1)) for i in range(c.shape[0])]
                    for j in range(b.shape[1])]
        tfs = [scipy.signal.ss2tf(a, b, c, d, input=j) for j in range(b.shape[1])]
        return [[(np.asarray(num[i], float), np.asarray(den, float)) for i in range(c.shape[0])]
                for num, den in tfs]

    def _transfer_functions_agree(self, samples: int = 400, tol: float = 1e-9) -> bool:
        """The transfer functions' impulse responses equal the state space's Markov
        parameters (D, CB, CAB, ...) over ``samples`` to ``tol`` of their peak (a
        high-order loop's polynomial coefficients can lose that accuracy; then
        ``_response`` steps the state space instead, ``scipy.signal.dlsim``).
        """
        import scipy.signal
        a, b, c, d = self._ss
        impulse = np.zeros(samples)
        impulse[0] = 1.0
        x, markov = b.copy(), [d]
        for _ in range(samples - 1):
            markov.append(c @ x)
            x = a @ x
        want = np.stack(markov)                                  # (samples, out, in)
        got = np.stack([np.stack([scipy.signal.lfilter(num, den, impulse) for num, den in ch])
                        for ch in self._channels], axis=-1)      # (out, samples, in)
        err = np.max(np.abs(got.transpose(1, 0, 2) - want))
        return bool(err <= tol * max(float(np.max(np.abs(want))), 1e-300))

    def _response(self, j: int, x: np.ndarray) -> np.ndarray:
        """(outputs, N) response of the loop's outputs to input j alone."""
        import scipy.signal
        if self.exact_state_space:
            a, b, c, d = self._ss
            return scipy.signal.dlsim((a, b[:, j:j + 1], c, d[:, j:j + 1], self.dt), x)[1].T
        return np.stack([scipy.signal.lfilter(num, den, x) for num, den in self._channels[j]])

    def run(self, delta_u: np.ndarray, trial: int = 0,
            excitation: bool = False) -> dict[str, np.ndarray]:
        """The trial data of trial ``trial`` with feed-forward ``delta_u`` [A] (the loop
        is linear: r's response is computed once; ``excitation`` changes nothing).
        """
        du = np.asarray(delta_u, dtype=float)
        if du.shape != (self.n,):
            raise ValueError(f'delta_u has shape {du.shape}, the reference {self.n} samples')
        noise = _noise(self.noise_std_m, self.seed, trial, self.n)
        with np.errstate(over='ignore', invalid='ignore'):
            if self.has_controller:
                assert self._free is not None
                out = self._free + self._response(1, du)
                if self.noise_std_m > 0.0:
                    out = out + self._response(2, noise)
                y, u_fb = out[0], out[1]
            else:
                y, u_fb = self._response(0, du)[0], np.zeros(self.n)
            y_m = y + noise
            v = np.gradient(y, self.dt) if self.n > 1 else np.zeros(1)
        return {'t': np.arange(self.n) * self.dt, 'r': self.r.copy(), 'y': y_m, 'v': v,
                'e': self.r - y_m, 'u_fb': u_fb, 'u_ff': du.copy(), 'u': u_fb + du}


class SliderLoop:
    """The rigid slider and its PD (a parsed ``rigid_slider`` document) in the
    project's nonlinear numpy loop, with slider_sim's default step disturbance and
    the drive's current limit ``DEFAULT_CURRENT_LIMIT_A`` (also the laws' projection).
    """

    def __init__(self, doc: Mapping[str, Any], reference: Any, noise_std_m: float = 0.0,
                 seed: int = 0, where: str = 'model') -> None:
        from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
        from ilc_model.disturbance import Disturbance
        from ilc_model.simulation import SliderSimulation
        from ilc_model.model_file import rigid_slider_loop
        from .pd import PDController
        plant, kp, kd = rigid_slider_loop(doc, where)
        self.dt, self.n, self.reference = float(reference.dt), int(reference.n), reference
        self.r = np.asarray(reference.position, dtype=float)
        self.current_limit_a = float(DEFAULT_CURRENT_LIMIT_A)
        self.sim = SliderSimulation(plant, self.dt, disturbance=Disturbance(),
                                    noise_std_m=noise_std_m, noise_seed=seed,
                                    current_limit_a=self.current_limit_a)
        self.pd = PDController(kp, kd)

    def run(self, delta_u: np.ndarray, trial: int = 0,
            excitation: bool = False) -> dict[str, np.ndarray]:
        """Trial ``trial``'s data: a PD trial for trial 0, an ILC (or EXCITATION) trial after."""
        from .closed_loop import simulate_closed_loop
        from .trial_record import Phase
        phase = Phase.EXCITATION if excitation else (Phase.PD if trial == 0 else Phase.ILC)
        return simulate_closed_loop(self.sim, self.reference, self.pd, delta_u, trial,
                                    phase=phase)


def model_file_dt(path: str | Path) -> float | None:
    """The sample time [s] a model file fixes (its first discrete section's dt, a
    pickle's too), or None when every section is continuous (or a rigid_slider).
    """
    p = Path(path)
    if p.suffix.lower() in PICKLE_SUFFIXES:
        sections: list[Any] = [{'pickle': str(p)}]
        base = None
    else:
        doc = read_document(p)
        if not isinstance(doc, Mapping) or 'rigid_slider' in doc:
            return None
        sections, base = [doc.get('plant'), doc.get('controller')], p.parent
    for sec in sections:
        if not isinstance(sec, Mapping):
            continue
        if 'pickle' in sec:
            name = Path(str(sec['pickle']))
            ts = load_control_pickle(name if base is None or name.is_absolute() else base / name,
                                     str(p)).dt
        else:
            ts = sec.get('dt')
        if isinstance(ts, (int, float)) and not isinstance(ts, bool) and ts > 0:
            return float(ts)
    return None


def load_loop(path: str | Path, reference: Any, noise_std_m: float = 0.0,
              seed: int = 0) -> LinearLoop | SliderLoop:
    """The loop of model file ``path`` at the reference's dt (a ``rigid_slider``
    document: ``SliderLoop``, else ``LinearLoop``); ModelFileError for a bad file.
    """
    p = Path(path)
    where = f'model file {p}'
    if p.suffix.lower() in PICKLE_SUFFIXES:
        doc: Any = {'plant': {'pickle': str(p)}}
        base = None
    else:
        doc, base = read_document(p), p.parent
    if isinstance(doc, Mapping) and 'rigid_slider' in doc:
        return SliderLoop(doc, reference, noise_std_m, seed, where)
    refuse_mimo(doc, where)
    if not isinstance(doc, Mapping) or 'plant' not in doc:
        raise ModelFileError(f'{where}: top level must be a mapping with plant[, controller] '
                             '(or rigid_slider, pd)')
    dt = float(reference.dt)
    plant = control_system(f'{where}: plant', doc['plant'], dt, base)
    ctrl = doc.get('controller')
    controller = None if ctrl is None else control_system(f'{where}: controller', ctrl, dt, base)
    try:
        return LinearLoop(plant, controller, reference, noise_std_m, seed)
    except ValueError as exc:
        raise ModelFileError(f'{where}: {exc}') from None


def build_law(name: str, settings: Any, model_file: str | Path, dt: float,
              current_limit_a: float = math.inf) -> LearningLaw:
    """Law ``name`` with its design model from ``model_file`` (``laws.model_from_file``; the
    model-free laws need none).
    """
    model = model_from_file(name, model_file, dt) if name in MODEL_LAWS else None
    return make_law(name, settings, model, dt, current_limit_a)


@dataclass(frozen=True)
class TrialResult:
    """One trial of a run: ``kind`` 'pd' (trial 0, Δu = 0), 'ilc' or 'excitation';
    ``iteration`` the number of law updates before it; max|e|, RMS of e = r − y [m]
    (y as measured).
    """

    trial: int
    kind: str
    iteration: int
    max_abs_error_m: float
    rms_error_m: float


@dataclass
class LawRun:
    """The trials of ``run_iterations``, the last Δu [A], why it stopped, the times [s]
    spent simulating (``sim_s``) and in the law (``law_s``: updates and excitation inputs).
    """

    law: str
    trials: list[TrialResult] = field(default_factory=list)
    delta_u: np.ndarray | None = None
    diverged: bool = False
    reason: str = ''
    sim_s: float = 0.0
    law_s: float = 0.0

    @property
    def excitation_trials(self) -> int:
        return sum(t.kind == 'excitation' for t in self.trials)

    def max_errors(self) -> np.ndarray:
        """max|e| [m] of the learning trials (trial 0 and the ILC trials), in order."""
        return np.array([t.max_abs_error_m for t in self.trials if t.kind != 'excitation'])

    def rms_errors(self) -> np.ndarray:
        """RMS of e [m] of the learning trials, in order."""
        return np.array([t.rms_error_m for t in self.trials if t.kind != 'excitation'])


def _figures(data: Mapping[str, np.ndarray]) -> tuple[float, float]:
    with np.errstate(over='ignore', invalid='ignore'):
        m = trial_metrics(data['r'], data['y'])
    return m.max_abs_error_m, m.rms_error_m


def run_iterations(law: LearningLaw, loop: TrialLoop, iterations: int,
                   divergence_factor: float = DIVERGENCE_FACTOR) -> LawRun:
    """Trial 0 with Δu = 0, then ``iterations`` times: (excitation trial,) update,
    trial. Stops early, ``diverged`` set, when a trial's max|e| is not finite or
    exceeds ``divergence_factor`` × trial 0's, or the law refuses the data.
    """
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
        raise ValueError(f'iterations must be an integer >= 0, got {iterations!r}')
    run = LawRun(law.name)
    du = np.zeros(loop.n)
    counter = 0

    def trial(delta_u: np.ndarray, kind: str, k: int) -> dict[str, np.ndarray]:
        nonlocal counter
        t0 = time.perf_counter()
        try:
            data = loop.run(delta_u, counter, excitation=kind == 'excitation')
        except ValueError as exc:   # the slider refuses a non-finite measurement
            data = {'r': np.zeros(1), 'y': np.full(1, math.nan)}
            run.reason = f'trial {counter}: {exc}'
        run.sim_s += time.perf_counter() - t0
        run.trials.append(TrialResult(counter, kind, k, *_figures(data)))
        counter += 1
        return data

    data = trial(du, 'pd', 0)
    first = run.trials[0].max_abs_error_m
    for k in range(1, iterations + 1):
        if not _healthy(run, first, divergence_factor):
            break
        try:
            if law.needs_excitation:
                t0 = time.perf_counter()
                du_exc = law.excitation_input(du, data)  # type: ignore[attr-defined]
                run.law_s += time.perf_counter() - t0
                exc_data = trial(du_exc, 'excitation', k - 1)
                if not math.isfinite(run.trials[-1].max_abs_error_m):
                    run.diverged, run.reason = True, 'the excitation trial is not finite'
                    break
            t0 = time.perf_counter()
            if law.needs_excitation:
                law.set_excitation(exc_data)  # type: ignore[attr-defined]
            du = law.update(du, data)
            run.law_s += time.perf_counter() - t0
        except ValueError as exc:
            run.diverged, run.reason = True, f'the law refused trial {counter - 1}: {exc}'
            break
        data = trial(du, 'ilc', k)
    else:
        _healthy(run, first, divergence_factor)
    run.delta_u = du
    return run


def _healthy(run: LawRun, first: float, factor: float) -> bool:
    """False (and ``run.diverged``, ``run.reason`` set) when the last trial diverged."""
    last = run.trials[-1]
    if not math.isfinite(last.max_abs_error_m):
        run.diverged = True
        run.reason = run.reason or f'trial {last.trial}: max|e| is not finite'
    elif last.max_abs_error_m > factor * first:
        run.diverged, run.reason = True, (f'trial {last.trial}: max|e| = '
                                          f'{last.max_abs_error_m:.3g} m > {factor:g} x trial 0')
    return not run.diverged


def predicted_errors(name: str, settings: Any, model_file: str | Path, loop: TrialLoop,
                     iterations: int) -> np.ndarray:
    """The design study's prediction (``design_study.run_law``: the law on the linear loop
    of ``model_file``, friction left out) of max|e_k| [m], k = 0 .. iterations, for the
    reference of ``loop``; NaN past a trial that was not finite.
    """
    from ilc_model.model_file import load_loop as load_feedback_loop

    from .design_study import law_on_loop, run_law
    feedback = load_feedback_loop(model_file, loop.dt)
    law = law_on_loop(name, settings, feedback, loop.dt)
    errors, _ = run_law(law, feedback, np.asarray(loop.r, float), iterations)
    out = np.full(iterations + 1, math.nan)
    values = [float(np.max(np.abs(e))) for e in errors]
    out[:len(values)] = values
    return out
