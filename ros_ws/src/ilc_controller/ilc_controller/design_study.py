"""The design study of every learning law on any linear loop (pure numpy, no rclpy).

For a ``ilc_model.loop.FeedbackLoop`` (a user's model file, or the slider's PD loop)
and a reference r [m], each law is built as the learner builds it (its design model the
loop's map Δu → y) and studied twice:

1. **Lifted verdict** on the first ``n_lift`` samples: the Δu iteration
   Δu_k+1 = M Δu_k + c is measured by running the law's own ``update`` (model_free: its
   excitation trial too) on unit vectors through the loop's maps, so what is analysed is
   what runs; ρ(M) < 1 asymptotic, ‖M‖₂ < 1 monotonic convergence
   (``law_convergence.law_prediction``).
2. **Predicted trials** on the whole reference: the law iterated on the linear loop,
   e_k = r − y₀ − P Δu_k (``FeedbackLoop.trial``, O(N log N) a trial), giving max|e| and
   RMS of each iteration and the mean rate ‖e_k+1‖/‖e_k‖.

With a second "true" loop the law is still designed on the first (as a user would) and
both views run on the true one: the effect of the model error.

``study(...)`` returns a ``DesignStudy`` (python-control's ``*_response`` style: data
with ``table()``, ``to_dict()`` and ``plot(path)``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .law_convergence import LawPrediction, law_prediction
from .laws import LAW_SETTINGS, LAWS, MODEL_LAWS, make_law

__all__ = ['LawStudy', 'DesignStudy', 'study', 'study_law', 'run_law', 'lifted_iteration',
           'law_on_loop', 'dead_inputs',
           'FLAGGED_VERDICTS']

#: An iteration whose max|e| exceeds this multiple of the first trial's has diverged.
DIVERGED_FACTOR = 10.0
#: Verdicts that flag a design: it must not run as is.
FLAGGED_VERDICTS = ('divergent', 'refused', 'learns nothing', 'no convergence (trials)')
#: The predicted trials stop early past this multiple (the verdict is clear by then).
_STOP_FACTOR = 1e6


@dataclass(frozen=True)
class LawStudy:
    """One law on one loop.

    Attributes
    ----------
    law : law name; settings : its settings as a mapping (field → value).
    lifted : the lifted verdict on the loop the law runs on (``LawPrediction``).
    max_abs_error_m, rms_error_m : predicted per trial, trial 0 (Δu = 0) first [m].
    excitation_trials : model_free's extra trials (not counted as iterations).
    mean_rate : geometric mean of ‖e_k+1‖₂/‖e_k‖₂ over the iterations.
    diverged : the predicted error grew past ``DIVERGED_FACTOR`` × trial 0 or non-finite.
    learns : False when the lifted iteration is the identity (Δu never changes).
    noise_floor_rms_m : predicted stationary RMS of the measured error [m] when the
        study is given a measurement noise σ (``noise_floor.predict_noise_floor``;
        NaN: not asked, or not predicted, the reason in ``messages``).
    trials_only : the law is not linear (the constrained law with a rate or tube
        limit): no lifted verdict, the verdict is the predicted trials' (the error
        falls from trial 0 to the last at a mean rate < 1: 'converges (trials)').
    messages : notes (e.g. why a law could not be studied).
    """

    law: str
    settings: Mapping[str, Any]
    lifted: LawPrediction | None
    max_abs_error_m: tuple[float, ...]
    rms_error_m: tuple[float, ...]
    excitation_trials: int
    mean_rate: float
    diverged: bool
    messages: tuple[str, ...] = ()
    learns: bool = True
    noise_floor_rms_m: float = math.nan
    trials_only: bool = False

    @property
    def verdict(self) -> str:
        """The lifted verdict; 'divergent' when the predicted trials diverge, 'refused'
        when the law refuses its settings for this loop (the reason in ``messages``).
        """
        if not self.max_abs_error_m:
            return 'refused'
        if not self.learns:
            return 'learns nothing'
        if self.diverged:
            return 'divergent'
        if self.trials_only:
            last, first = self.max_abs_error_m[-1], self.max_abs_error_m[0]
            return ('converges (trials)' if last < first and self.mean_rate < 1.0
                    else 'no convergence (trials)')
        return self.lifted.verdict if self.lifted is not None else 'not analysed'


@dataclass(frozen=True)
class DesignStudy:
    """Every studied law on one loop (``study``)."""

    loop: str
    true_loop: str | None
    dt: float
    samples: int
    n_lift: int
    laws: tuple[LawStudy, ...]
    noise_std_m: float = 0.0

    @property
    def flagged(self) -> bool:
        """Some law diverges on the loop it runs on, or refuses its settings."""
        return any(s.verdict in FLAGGED_VERDICTS for s in self.laws)

    def table(self) -> str:
        """Plain-text table: per law the verdict, ρ, σ, rate and the predicted max|e|."""
        runs_on = self.true_loop or self.loop
        head = (f'design study: laws designed on {self.loop}, run on {runs_on}; '
                f'N = {self.samples} samples, dt = {self.dt:g} s, lifted on {self.n_lift}')
        cols = (f'{"law":<13}{"verdict":<22}{"rho":>11}{"sigma":>11}{"rate/it":>9}  '
                'max|e| [m] per trial')
        lines = [head, cols]
        for s in self.laws:
            rho = f'{s.lifted.rho:>11.5g}' if s.lifted else f'{"-":>11}'
            sig = f'{s.lifted.sigma:>11.5g}' if s.lifted else f'{"-":>11}'
            errs = ' '.join(f'{x:.3e}' for x in s.max_abs_error_m)
            lines.append(f'{s.law:<13}{s.verdict:<22}{rho}{sig}{s.mean_rate:9.4g}  {errs}')
            if self.noise_std_m > 0.0 and math.isfinite(s.noise_floor_rms_m):
                lines.append(f'  noise floor ({s.law}): RMS {s.noise_floor_rms_m:.3e} m = '
                             f'{s.noise_floor_rms_m / self.noise_std_m:.3f} sigma '
                             f'(sigma = {self.noise_std_m:g} m)')
            lines.extend(f'  note ({s.law}): {m}' for m in s.messages)
        return '\n'.join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN as None)."""
        def clean(x: Any) -> Any:
            if isinstance(x, float) and not math.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            return x
        out = asdict(self)
        for entry, s in zip(out['laws'], self.laws):
            entry['verdict'] = s.verdict
            entry['settings'] = dict(s.settings)
        out['flagged'] = self.flagged
        return clean(out)

    def plot(self, path: str | Path) -> Path:
        """Predicted max|e| per trial of every law (semilog) as a PNG at ``path``."""
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7.0, 4.2))
        for s in self.laws:
            values = np.asarray(s.max_abs_error_m, float)
            ax.semilogy(np.arange(values.size), values, marker='o', label=f'{s.law} ({s.verdict})')
        ax.set_xlabel('trial k (0: no learning)')
        ax.set_ylabel('predicted max|e| [m]')
        ax.set_title(f'design study on {self.true_loop or self.loop}', fontsize=9)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        out = Path(path)
        fig.savefig(out, dpi=110)
        plt.close(fig)
        return out


def law_on_loop(name: str, settings: Any, loop: Any, dt: float) -> Any:
    """Law ``name`` as the learner builds it for ``loop`` (design model: Δu → y)."""
    model = loop.to_output if name in MODEL_LAWS else None
    return make_law(name, settings, model, dt)


def _update(law: Any, du: np.ndarray, trial: Mapping[str, np.ndarray], loop: Any,
            r: np.ndarray, free: Any) -> tuple[np.ndarray, int]:
    """One learning step; model_free runs its excitation trial on ``loop`` first."""
    if not getattr(law, 'needs_excitation', False):
        return law.update(du, trial), 0
    if not np.any(trial['e']):
        return du.copy(), 0
    excitation = law.excitation_input(du, trial)
    law.set_excitation(loop.trial(r, excitation, free))
    return law.update(du, trial), 1


def lifted_iteration(law: Any, loop: Any, n: int) -> np.ndarray:
    """M (n × n) of Δu_k+1 = M Δu_k on ``loop`` with r = 0 (the law is linear there)."""
    zero = np.zeros(n)
    free = (zero, zero)
    m = np.empty((n, n))
    eye = np.eye(n)
    for j in range(n):
        m[:, j] = _update(law, eye[:, j], loop.trial(zero, eye[:, j], free), loop, zero, free)[0]
    return m


def dead_inputs(p: np.ndarray) -> int:
    """Trailing inputs that reach no output sample of the window, and the lag of P."""
    n = p.shape[0]
    nz = np.flatnonzero(np.abs(p).sum(axis=0) > 0)
    dead = n - 1 - int(nz[-1]) if nz.size else n
    h = p[:, 0]
    col = np.abs(h) > 1e-12 * max(float(np.max(np.abs(h))), 1e-300)
    return max(dead, int(np.flatnonzero(col)[0]) if np.any(col) else n)


def run_law(law: Any, loop: Any, reference: np.ndarray,
            iterations: int) -> tuple[list[np.ndarray], int]:
    """The errors e_0 .. e_iterations [m] of ``law`` iterated on the linear ``loop``
    (trial 0 without learning), and the number of excitation trials it took.
    """
    r = np.asarray(reference, dtype=float)
    free = loop.free(r)
    du = np.zeros_like(r)
    trial = loop.trial(r, du, free)
    errors, excitations = [trial['e']], 0
    first = float(np.max(np.abs(trial['e'])))
    for _ in range(int(iterations)):
        du, extra = _update(law, du, trial, loop, r, free)
        excitations += extra
        trial = loop.trial(r, du, free)
        errors.append(trial['e'])
        size = float(np.max(np.abs(trial['e'])))
        if not math.isfinite(size) or size > _STOP_FACTOR * max(first, 1e-300):
            break
    return errors, excitations


def _lifted(name: str, settings: Any, loop: Any, runs_on: Any,
            n: int) -> tuple[LawPrediction, bool]:
    """The lifted verdict of the law on ``runs_on`` (n samples) and whether it learns."""
    m = lifted_iteration(law_on_loop(name, settings, loop, loop.dt), runs_on, n)
    p = runs_on.to_output.lifted(n)
    return law_prediction(runs_on.name, m, p, dead_inputs(p)), bool(np.any(m != np.eye(n)))


def _noise_floor(name: str, settings: Any, loop: Any, runs_on: Any, sigma: float,
                 n: int) -> tuple[float, str]:
    """(predicted noise-floor RMS [m], '') or (NaN, why not)."""
    from .noise_floor import predict_noise_floor
    pd_gains = getattr(loop, 'pd_gains', None)
    if name == 'pd_type' and getattr(settings, 'learning_signal', '') == 'feedback' \
            and pd_gains is None:
        return math.nan, 'noise floor not predicted: pd_type from u_fb needs the PD gains'
    try:
        floor = predict_noise_floor(law_on_loop(name, settings, loop, loop.dt), loop.to_output,
                                    sigma, n, runs_on.to_output, pd_gains)
    except ValueError as exc:
        return math.nan, f'noise floor not predicted: {exc}'
    return floor.rms_m, ''


def study_law(name: str, loop: Any, reference: np.ndarray, settings: Any = None,
              true_loop: Any = None, iterations: int = 10, n_lift: int = 200,
              noise_std_m: float = 0.0) -> LawStudy:
    """The study of law ``name`` (module docstring); ``settings`` None: its defaults;
    ``noise_std_m`` > 0: also the predicted floor under that measurement noise [m].
    """
    if name not in LAW_SETTINGS:
        raise ValueError(f'law must be one of {list(LAWS)}, got {name!r}')
    settings = LAW_SETTINGS[name]() if settings is None else settings
    runs_on = true_loop if true_loop is not None else loop
    messages: list[str] = []
    fields = getattr(settings, '__dataclass_fields__', {})
    values = {f: getattr(settings, f) for f in fields}
    try:
        law_on_loop(name, settings, loop, loop.dt)
    except ValueError as exc:
        return LawStudy(name, values, None, (), (), 0, math.nan, False, (str(exc),))
    n = int(min(n_lift, np.asarray(reference).size))
    trials_only = not getattr(settings, 'linear', True)
    lifted: LawPrediction | None = None
    learns = True
    if trials_only:
        messages.append('no lifted verdict: with its rate or tube limit the QP update is not '
                        'a linear map of the trial (Δu_k+1 = M Δu_k + c does not hold); '
                        "the verdict is the predicted trials'")
    else:
        try:
            lifted, learns = _lifted(name, settings, loop, runs_on, n)
        except ValueError as exc:
            messages.append(f'no lifted verdict: {exc}')
    errors, excitations = run_law(law_on_loop(name, settings, loop, loop.dt), runs_on, reference,
                                  iterations)
    max_abs = tuple(float(np.max(np.abs(e))) for e in errors)
    rms = tuple(float(np.sqrt(np.mean(e ** 2))) for e in errors)
    norms = np.array([float(np.linalg.norm(e)) for e in errors])
    with np.errstate(divide='ignore', invalid='ignore'):
        ratios = norms[1:] / norms[:-1]
    ok = ratios[np.isfinite(ratios) & (ratios > 0)]
    rate = float(np.exp(np.mean(np.log(ok)))) if ok.size else math.nan
    diverged = (not all(math.isfinite(x) for x in max_abs)
                or max(max_abs) > DIVERGED_FACTOR * max(max_abs[0], 1e-300))
    if name == 'pd_type' and getattr(settings, 'learning_signal', '') == 'feedback' \
            and not runs_on.has_feedback:
        messages.append('learns from the feedback signal u_fb, but this loop has no feedback '
                        'controller: u_fb = 0 and nothing is learned (use learning_signal error)')
    floor = math.nan
    if noise_std_m > 0.0:
        floor, why = _noise_floor(name, settings, loop, runs_on, noise_std_m,
                                  int(np.asarray(reference).size))
        if why:
            messages.append(why)
    return LawStudy(name, values, lifted, max_abs, rms,
                    excitations, rate, diverged, tuple(messages), learns, floor,
                    trials_only)


def study(loop: Any, reference: np.ndarray, laws: Iterable[str] = LAWS,
          settings: Mapping[str, Any] | None = None, true_loop: Any = None,
          iterations: int = 10, n_lift: int = 200, noise_std_m: float = 0.0) -> DesignStudy:
    """``study_law`` for each of ``laws`` (``settings``: law → settings object)."""
    settings = settings or {}
    if true_loop is not None:
        true_loop.to_output.check_dt(loop.dt)
    names: Sequence[str] = tuple(laws)
    results = tuple(study_law(name, loop, reference, settings.get(name), true_loop,
                              iterations, n_lift, noise_std_m) for name in names)
    n = int(np.asarray(reference).size)
    return DesignStudy(loop.name, None if true_loop is None else true_loop.name, loop.dt,
                       n, int(min(n_lift, n)), results, float(noise_std_m))
