"""Noise shrinkage of the error before a learning step (pure numpy, no rclpy).

Measurement noise n enters the measured error e = r − y_meas anew in every trial; a
law with a fixed gain learns part of it into Δu (a full step learns all of it: the
RMS error floor becomes √2 σ). The shrinkage scales each frequency of the error by
the Wiener (James-Stein) gain of "deterministic error in noise",

    G(f) = clip(1 − σ̂² / Ŝ_e(f), g_min, 1),    e_learned = G ⊛ e  (zero phase),

with Ŝ_e(f) the power density of e_k [m² per sample] smoothed over ``SMOOTHING_HZ``
and σ̂² the noise's: what did not repeat. The innovation ε_k = e_k − ê_k, with ê_k =
e_k−1 − P(Δu_k − Δu_k−1) the error the model predicted after the last step, is the
difference of two independent noises (plus the model's error), so σ̂² = mean |ε(f)|² /
(2N) over the band f >= ``band`` × Nyquist, where a smooth tracking error has little
power. The shrinkage acts only once RMS(e) <= ``onset`` · σ̂: far above the floor the
noise learned in one trial is an error of the next and learned away at full gain
(it does not accumulate), while the model's error in a large step, read as noise,
would hold back the bands of little power.
Where the error stands far above the noise G = 1 (the step is unchanged); where it
is at the noise level G → g_min. G > 0 keeps the law's fixed points, and for a step
inside the learning circle |1 − X| < 1 the shrunk step 1 − G X is inside too (a
convex combination of 1 and 1 − X): the full-gain analysis covers every G.

The estimate needs two consecutive trials of one learning sequence: trial k's Δu
must be the one the previous update returned; otherwise (the first update, a
restart, a restored Δu, unit vectors of a lifted analysis) G = 1.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ['NoiseShrinkage', 'SMOOTHING_HZ']

#: width of the moving average over frequency of the error's power density [Hz]
SMOOTHING_HZ = 5.0


def _smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Moving average of ``width`` bins (odd), edges mirrored."""
    half = min(width // 2, x.size - 2)
    if half < 1:
        return x
    padded = np.concatenate([x[half:0:-1], x, x[-2:-half - 2:-1]])
    kernel = np.full(2 * half + 1, 1.0 / (2 * half + 1))
    return np.convolve(padded, kernel, mode='valid')


class NoiseShrinkage:
    """G(f) of the module docstring for one law; ``shrink`` then ``expect`` per update.

    band : lower edge of the noise band as a fraction of the Nyquist frequency, in (0, 1).
    min_gain : g_min in (0, 1]; 1 = no shrinkage (``shrink`` returns e unchanged).
    onset : RMS(e)/σ̂ at and below which the shrinkage acts (dimensionless, > 0).
    dt : sample time [s].
    """

    def __init__(self, band: float, min_gain: float, onset: float, dt: float) -> None:
        self.band, self.min_gain, self.dt = float(band), float(min_gain), float(dt)
        self.onset = float(onset)
        self._expected_du: np.ndarray | None = None
        self._expected_e: np.ndarray | None = None
        #: σ̂ of the last update [m] (nan: no estimate, G = 1)
        self.noise_std_m = math.nan
        #: mean of G(f) over the frequencies in the last update (1 = unchanged)
        self.mean_gain = 1.0

    @property
    def active(self) -> bool:
        return self.min_gain < 1.0

    def _innovation(self, du: np.ndarray, e: np.ndarray) -> np.ndarray | None:
        exp_du, exp_e = self._expected_du, self._expected_e
        if exp_du is None or exp_e is None or exp_du.shape != du.shape:
            return None
        if not np.allclose(du, exp_du, rtol=0.0, atol=1e-12):
            return None
        return e - exp_e

    def shrink(self, du: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The error [m] the step learns from: G ⊛ e (e itself without an estimate)."""
        self.noise_std_m, self.mean_gain = math.nan, 1.0
        innovation = self._innovation(du, e) if self.active else None
        if innovation is None:
            return e
        n = e.size
        m = 1 << (2 * n - 1).bit_length()             # zero padding: no circular wrap
        spec = np.fft.rfft(e, m)
        freqs = np.fft.rfftfreq(m, self.dt)
        top = freqs >= self.band * 0.5 / self.dt
        sigma2 = float(np.mean(np.abs(np.fft.rfft(innovation, m)[top]) ** 2)) / (2.0 * n)
        self.noise_std_m = math.sqrt(sigma2)
        if float(np.mean(e ** 2)) > self.onset ** 2 * sigma2:
            return e                                  # far above the floor: full step
        width = max(1, int(round(SMOOTHING_HZ * m * self.dt))) | 1
        power = _smooth(np.abs(spec) ** 2 / n, width)
        with np.errstate(divide='ignore', invalid='ignore'):
            gain = np.where(power > 0.0, 1.0 - sigma2 / power, 1.0)
        gain = np.clip(gain, self.min_gain, 1.0)
        self.mean_gain = float(np.mean(gain))
        return np.fft.irfft(gain * spec, m)[:n]

    def expect(self, du_next: np.ndarray, e_next: np.ndarray) -> None:
        """Remember the Δu [A] returned and the error [m] the model predicts for it."""
        if self.active:
            self._expected_du = np.array(du_next, dtype=float)
            self._expected_e = np.array(e_next, dtype=float)
