"""The LFFC parameter signals of a trial record (trial_record) against the LFFC's own
conversion of θ to physical units.
"""
from __future__ import annotations

import math

from ilc_controller.lffc import LFFCSettings, MRASFeedforward
from ilc_controller.trial_record import LFFC_SIGNALS, lffc_parameter_signals


def test_the_parameter_signals_are_the_lffc_parameters_in_physical_units() -> None:
    lffcs = [MRASFeedforward(LFFCSettings(acceleration_scale_mps2=4.0, velocity_scale_mps=0.5,
                                          initial_a_m=0.25, initial_b_m=3.0, initial_c_m=0.1,
                                          initial_d_m=-0.2))]
    theta = [[lffcs[0].normalized_parameters, (math.nan,) * 4]]
    signals = lffc_parameter_signals(lffcs, theta, 2)
    assert tuple(signals) == LFFC_SIGNALS[1:]
    got = tuple(float(signals[name][0, 0]) for name in LFFC_SIGNALS[1:])
    assert got == lffcs[0].parameters == (0.25, 3.0, 0.1, -0.2)
    assert all(math.isnan(signals[name][0, 1]) for name in LFFC_SIGNALS[1:])
