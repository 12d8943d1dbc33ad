"""What the design analysis returns (:class:`DesignAnalysis`) and the pieces its two
analyses share: the --true-model-file and the line of a measured learning circle.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ilc_controller.laws import LTV_LAWS

from .design_config import ConfigError

__all__ = ['DesignAnalysis', 'load_true_model', 'measured_line']


@dataclass
class DesignAnalysis:
    """The result of the analysis (as python-control returns analysis objects and draws
    them separately): the report text, the verdict, whether it flags the design, and the
    report object of :mod:`ilc_controller.convergence` it came from.

    Attributes:
        lines: the report, one line each (what the command prints on stdout).
        flagged: the design must not be run as is (divergent, or growth on long trials).
        verdict: ``design OK (<verdict>)`` or ``FLAGGED design (<why>): ...``.
        report: the ConvergenceReport (pd_type) or LawReport (other laws).
    """

    lines: list[str]
    flagged: bool
    verdict: str
    report: Any
    _plot: Callable[[Path], None] | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        """The report and the verdict, as the command prints them."""
        return '\n'.join(self.lines + [self.verdict]) + '\n'

    @property
    def can_plot(self) -> bool:
        return self._plot is not None

    def plot(self, path: Path) -> None:
        """Draw the analysis (learning circle, predicted errors) as a PNG at ``path``."""
        if self._plot is not None:
            self._plot(Path(path))


def load_true_model(d: dict[str, Any], law: str | None) -> Any:
    """The --true-model-file: a measured FrequencyResponse or a model (ConfigError)."""
    from ilc_model.model_file import load_analysis_model

    try:
        return load_analysis_model(d['true_model_file'], d['dt'], law in LTV_LAWS)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def measured_line(frf: Any, f: np.ndarray, curve: np.ndarray, args: Any) -> str:
    """The report line of a learning circle on the measured (coherent) frequencies."""
    head = (
        f'learning circle on the measured response ({frf.name}; coherence >= '
        f'{args.min_coherence:g}: {f.size} of {frf.freqs_hz.size} frequencies'
    )
    if not f.size:
        return head + '): none coherent, nothing to check'
    i = int(np.argmax(curve))
    return (
        head + f', {f.min():.3g} .. {f.max():.3g} Hz): max = {float(curve[i]):.6f} at '
        f'{f[i]:.4g} Hz'
    )
