"""The closed loop's frequency response measured from trials, with its coherence.

Pure numpy / scipy (no rclpy). Two trials k and k+1 of the same reference differ only
by the feed-forward the controller applied (the repeating disturbance and the
reference cancel in the difference), so

    δu = u_ff,k+1 − u_ff,k  [A]  excites the loop, and
    δe = e_k+1 − e_k = −P δu  [m]  (e = r − y, so δe = −δy),

with P the closed-loop map Δu → y the learning laws use (``laws.DesignModel``). A
dedicated excitation trial is the same: trial k+1 applies u_ff,k plus an excitation
(a multisine, noise). The estimate is Welch's H1, P̂(f) = −S_δu,δe(f) / S_δu,δu(f)
(``scipy.signal.csd`` / ``welch``, Hann window, ``segment_samples`` per segment, half
overlap), and the magnitude-squared coherence γ²(f) = |S_δu,δe|² / (S_δu,δu S_δe,δe)
(``scipy.signal.coherence``): 1 where δe is the linear response to δu, near 0 where
δu did not excite the loop, or noise, the friction's nonlinearity or a trial-to-trial
varying disturbance dominate. Use P̂ only where γ² >= ``COHERENCE_THRESHOLD`` (0.9: the
random error of |P̂|, √(1 − γ²)/(|γ|·√(2·averages)) (Bendat & Piersol), is then about
6 % with 15 averages).
With several segments only: one segment has γ² = 1 everywhere.

Accuracy (numpy closed loop of the linear rigid slider, 1e-7 m noise, tests): a
multisine excitation (0.5-50 Hz, 0.05 A peak) gives P̂ within 3.3 % of the model where
γ² >= 0.9; the δu of an ILC update comes in bursts (at the moves), which Welch's
segments leak: 15 % where γ² >= 0.99, 22 % where γ² >= 0.9. For a quantitative response,
run a dedicated stationary excitation trial. With the Coulomb friction (0.5 N) the
same multisine gives γ² ≈ 0.4-0.55: the friction, not the LTI loop, then dominates the
difference, as the coherence says.

The same estimate of the learning-signal map of the PD-type law from the PD output,
``response_feedback`` = −S_δu,δu_fb / S_δu,δu (s = u_fb, so δs = −P_s δu), is kept beside
it (None when the trials have no u_fb).

File format (``save`` / ``load_frequency_response``, ``.npz``; no pickle): arrays
``freqs_hz`` (Hz, ascending, >= 0), ``response`` (complex, m/A), ``coherence`` (0..1),
optional ``response_feedback`` (complex, A/A), scalars ``dt`` (s), ``segments`` (number of
averages) and ``kind`` = 'frequency_response'. ``ilc_model.model_file`` reads it
as a frequency-response design model (frequency-domain checks only: the time-domain
laws refuse it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ['COHERENCE_THRESHOLD', 'FREQUENCY_RESPONSE_SUFFIX', 'FrequencyResponse',
           'estimate_frequency_response', 'estimate_from_trials', 'load_frequency_response']

#: Coherence γ² at or above which the measured response is used (module docstring).
COHERENCE_THRESHOLD = 0.9
#: File name ending of a measured frequency response.
FREQUENCY_RESPONSE_SUFFIX = '.npz'
_KIND = 'frequency_response'


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A measured SISO response Δu [A] → y [m] of the closed loop at sample time ``dt``.

    Attributes
    ----------
    freqs_hz : frequencies [Hz], ascending, 0 .. Nyquist.
    response : P̂(e^{j2πf dt}) [m/A], complex.
    coherence : γ²(f), 0..1.
    dt : sample time [s].
    segments : number of Welch averages.
    response_feedback : the PD-output learning-signal map P̂_s [A/A] (or None).
    name : where it came from (text, for messages).
    """

    freqs_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    dt: float
    segments: int = 1
    response_feedback: np.ndarray | None = None
    name: str = 'measured frequency response'

    #: a measured response is no time-varying model (as ``DesignModel.ltv``)
    ltv = False

    def __post_init__(self) -> None:
        f = np.asarray(self.freqs_hz, dtype=float).reshape(-1)
        arrays = {'freqs_hz': f,
                  'response': np.asarray(self.response, dtype=complex).reshape(-1),
                  'coherence': np.asarray(self.coherence, dtype=float).reshape(-1)}
        if self.response_feedback is not None:
            arrays['response_feedback'] = np.asarray(self.response_feedback,
                                                     dtype=complex).reshape(-1)
        for key, arr in arrays.items():
            if arr.shape != f.shape:
                raise ValueError(f'{self.name}: {key} has {arr.size} values, freqs_hz {f.size}')
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'{self.name}: {key} has non-finite entries')
        if f.size < 2 or np.any(np.diff(f) <= 0) or f[0] < 0:
            raise ValueError(f'{self.name}: freqs_hz must be >= 0 and strictly ascending '
                             f'(at least 2 values)')
        c = arrays['coherence']
        if np.any(c < -1e-12) or np.any(c > 1.0 + 1e-9):
            raise ValueError(f'{self.name}: coherence must lie in [0, 1]')
        if not (isinstance(self.dt, (int, float, np.floating)) and math.isfinite(self.dt)
                and self.dt > 0.0):
            raise ValueError(f'{self.name}: dt must be finite and > 0, got {self.dt!r}')
        if f[-1] > 0.5 / self.dt * (1 + 1e-9):
            raise ValueError(f'{self.name}: frequencies above Nyquist {0.5 / self.dt:g} Hz')
        for key, arr in arrays.items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, 'dt', float(self.dt))
        object.__setattr__(self, 'segments', int(self.segments))

    def check_dt(self, dt: float) -> None:
        """Raise ValueError when the trial's sample time differs from the measurement's."""
        if abs(float(dt) - self.dt) > 1e-9 * self.dt:
            raise ValueError(f'{self.name}: measured at dt = {self.dt!r} s, the trial sample '
                             f'time is {float(dt)!r} s')

    def reliable(self, threshold: float = COHERENCE_THRESHOLD) -> np.ndarray:
        """Mask of the frequencies with coherence >= ``threshold`` (0 Hz left out)."""
        return (self.coherence >= float(threshold)) & (self.freqs_hz > 0.0)

    def frequency_response(self, freqs_hz: np.ndarray) -> np.ndarray:
        """P̂ at ``freqs_hz`` [Hz]: the measured values, linearly interpolated (real and
        imaginary part) between measured frequencies; ValueError outside their range.
        Mind the coherence (``reliable``): evaluate it at ``freqs_hz[reliable()]``.
        """
        return self._interpolate(self.response, freqs_hz)

    def feedback_response(self, freqs_hz: np.ndarray) -> np.ndarray:
        """P̂_s (the PD-output learning-signal map) at ``freqs_hz``, as ``frequency_response``."""
        if self.response_feedback is None:
            raise ValueError(f'{self.name}: no response of the PD output was measured')
        return self._interpolate(self.response_feedback, freqs_hz)

    def _interpolate(self, values: np.ndarray, freqs_hz: np.ndarray) -> np.ndarray:
        f = np.asarray(freqs_hz, dtype=float)
        if f.size and (np.min(f) < self.freqs_hz[0] - 1e-12
                       or np.max(f) > self.freqs_hz[-1] + 1e-12):
            raise ValueError(f'{self.name}: measured from {self.freqs_hz[0]:g} to '
                             f'{self.freqs_hz[-1]:g} Hz, asked for {np.min(f):g} .. '
                             f'{np.max(f):g} Hz')
        return (np.interp(f, self.freqs_hz, values.real)
                + 1j * np.interp(f, self.freqs_hz, values.imag))

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` file of the module docstring."""
        out = Path(path)
        arrays: dict[str, Any] = {
            'kind': np.array(_KIND), 'freqs_hz': self.freqs_hz, 'response': self.response,
            'coherence': self.coherence, 'dt': np.array(self.dt),
            'segments': np.array(self.segments)}
        if self.response_feedback is not None:
            arrays['response_feedback'] = self.response_feedback
        with open(out, 'wb') as handle:   # np.savez would append .npz to another name
            np.savez(handle, **arrays)
        return out


def load_frequency_response(path: str | Path) -> FrequencyResponse:
    """Read a ``.npz`` frequency response (``FrequencyResponse.save``); ValueError for a
    file that is not one (``allow_pickle=False``: nothing in it runs code).
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f'frequency response {p}: cannot read it: {exc}') from None
    if str(arrays.get('kind', '')) != _KIND:
        raise ValueError(f"frequency response {p}: not a frequency response (kind "
                         f"{str(arrays.get('kind', 'missing'))!r}, want {_KIND!r})")
    missing = sorted({'freqs_hz', 'response', 'coherence', 'dt'} - set(arrays))
    if missing:
        raise ValueError(f'frequency response {p}: missing {missing}')
    return FrequencyResponse(arrays['freqs_hz'], arrays['response'], arrays['coherence'],
                             float(arrays['dt']), int(arrays.get('segments', 1)),
                             arrays.get('response_feedback'),
                             name=f'measured frequency response {p}')


def _segment(n: int, segment_samples: int | None) -> int:
    seg = max(8, n // 8) if segment_samples is None else int(segment_samples)
    if seg < 8 or seg > n:
        raise ValueError(f'segment_samples must be in [8, {n}] (the trial length), got {seg}')
    return seg


def estimate_frequency_response(delta_u: np.ndarray, delta_e: np.ndarray, dt: float,
                                segment_samples: int | None = None,
                                delta_u_fb: np.ndarray | None = None,
                                name: str = 'measured frequency response'
                                ) -> FrequencyResponse:
    """H1 estimate of P (Δu → y) from an input change δu [A] and the error change
    δe = −P δu [m] it caused (module docstring); ``delta_u_fb``: the PD output's change
    [A], for ``response_feedback``. ``segment_samples`` per Welch segment (default N/8:
    15 averages with half overlap).
    """
    import scipy.signal
    du = np.asarray(delta_u, dtype=float).reshape(-1)
    de = np.asarray(delta_e, dtype=float).reshape(-1)
    if du.shape != de.shape or du.size < 16:
        raise ValueError(f'δu and δe must be equal-length (>= 16 samples), got {du.size} and '
                         f'{de.size}')
    for label, x in (('δu', du), ('δe', de)):
        if not np.all(np.isfinite(x)):
            raise ValueError(f'{label} has non-finite samples')
    if not np.any(du):
        raise ValueError('δu is zero: the two trials applied the same feed-forward, nothing '
                         'was excited')
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    seg = _segment(du.size, segment_samples)
    kw: dict[str, Any] = {'fs': 1.0 / dt, 'window': 'hann', 'nperseg': seg,
                          'noverlap': seg // 2}
    f, s_uu = scipy.signal.welch(du, **kw)
    _, s_ue = scipy.signal.csd(du, de, **kw)
    _, coh = scipy.signal.coherence(du, de, **kw)
    tiny = 1e-300 + 1e-30 * float(np.max(s_uu))
    response = -s_ue / np.maximum(s_uu, tiny)
    coh = np.where(s_uu > tiny, np.clip(np.nan_to_num(coh), 0.0, 1.0), 0.0)
    fb = None
    if delta_u_fb is not None:
        dfb = np.asarray(delta_u_fb, dtype=float).reshape(-1)
        if dfb.shape != du.shape or not np.all(np.isfinite(dfb)):
            raise ValueError('δu_fb must be finite and as long as δu')
        _, s_uf = scipy.signal.csd(du, dfb, **kw)
        fb = -s_uf / np.maximum(s_uu, tiny)
    segments = 1 + (du.size - seg) // (seg - seg // 2)
    return FrequencyResponse(f, response, coh, dt, segments, fb, name=name)


def _signal(trial: Mapping[str, Any], key: str, where: str) -> np.ndarray:
    if key not in trial:
        raise ValueError(f"{where} has no '{key}' signal; keys: {sorted(trial)}")
    return np.asarray(trial[key], dtype=float).reshape(-1)


def estimate_from_trials(trial_k: Mapping[str, Any], trial_k1: Mapping[str, Any], dt: float,
                         segment_samples: int | None = None,
                         name: str = 'measured frequency response') -> FrequencyResponse:
    """The estimate from two trials of the same reference (dicts of 1-D signals with
    ``r``, ``e``, ``u_ff`` and optionally ``u_fb``, as trial data): δu = u_ff,k+1 − u_ff,k,
    δe = e_k+1 − e_k. ValueError when the references differ.
    """
    r0, r1 = _signal(trial_k, 'r', 'trial k'), _signal(trial_k1, 'r', 'trial k+1')
    if r0.shape != r1.shape:
        raise ValueError(f'the trials have {r0.size} and {r1.size} samples')
    scale = max(float(np.max(np.abs(r0))), 1e-12)
    if float(np.max(np.abs(r1 - r0))) > 1e-9 * scale:
        raise ValueError('the two trials have different references: their difference is '
                         'not the response to the feed-forward change')
    du = _signal(trial_k1, 'u_ff', 'trial k+1') - _signal(trial_k, 'u_ff', 'trial k')
    de = _signal(trial_k1, 'e', 'trial k+1') - _signal(trial_k, 'e', 'trial k')
    dfb = None
    if 'u_fb' in trial_k and 'u_fb' in trial_k1:
        dfb = _signal(trial_k1, 'u_fb', 'trial k+1') - _signal(trial_k, 'u_fb', 'trial k')
    return estimate_frequency_response(du, de, dt, segment_samples, dfb, name=name)
