"""Trial figures by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilc_controller.metrics import TrialMetrics, trial_metrics


def test_metrics_by_hand():
    r = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 1.5, 1.0, 3.0])  # e = 0, -0.5, 1, 0
    m = trial_metrics(r, y)
    assert isinstance(m, TrialMetrics)
    assert m.max_abs_error_m == 1.0
    assert m.sum_abs_error_m == 1.5
    assert m.rms_error_m == pytest.approx(math.sqrt((0.25 + 1.0) / 4))


def test_metrics_errors():
    with pytest.raises(ValueError):
        trial_metrics(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError):
        trial_metrics(np.zeros(0), np.zeros(0))
