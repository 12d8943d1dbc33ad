"""The constrained law's limit on the total current u_ff + u_fb (a ``FeedbackLoop``
model): the sparse QP against a dense lifted reference on small N, on a textbook plant
given only as a model file (its controller on states of its own) and the slider's PD
loop (one set of states); and the saturated move in the closed loop with the drive's
real clip.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from ilc_controller.laws import ConstrainedSettings, NormOptimalSettings, default_model, \
    make_law
from ilc_model.loop import FeedbackLoop
from ilc_model.model_file import load_loop
from ilc_model.pd_loop import sampled_closed_loop
from ilc_model.slider import LinearFrictionPlant

from ilc_testing.law_helpers import DC_MOTOR  # the textbook DC motor

DT = 1e-3
PD = (207.8, 4.10)


@pytest.fixture(params=['motor', 'slider'])
def loop(request, tmp_path) -> FeedbackLoop:
    if request.param == 'slider':
        return FeedbackLoop.from_pd_loop(sampled_closed_loop(LinearFrictionPlant.rigid(), DT,
                                                             *PD))
    path = tmp_path / 'motor.yaml'
    path.write_text(DC_MOTOR)
    return load_loop(path, DT)


def _dense_total_qp(p, p_fb, e, u, u_fb, q, s, lim):
    """Minimise q‖e − Pδ‖² + s‖δ‖² s.t. |u + δ| <= lim, |u + δ + u_fb + P_fb δ| <= lim, with
    the dense lifted maps: over (δ, w) with w = √q P δ a dense equality (no states),
    Clarabel to 1e-11.
    """
    import clarabel
    n = e.size
    z = np.zeros((n, n))
    rows = np.block([[np.eye(n), z], [np.eye(n) + p_fb, z]])
    hi = np.concatenate([lim - u, lim - u - u_fb])
    lo = np.concatenate([-lim - u, -lim - u - u_fb])
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-11
    sq = np.sqrt(q)
    sol = clarabel.DefaultSolver(
        sp.diags(np.concatenate([np.full(n, s), np.ones(n)]), format='csc'),
        np.concatenate([np.zeros(n), -sq * e]),
        sp.csc_matrix(np.vstack([np.hstack([sq * p, -np.eye(n)]), rows, -rows])),
        np.concatenate([np.zeros(n), hi, -lo]),
        [clarabel.ZeroConeT(n), clarabel.NonnegativeConeT(4 * n)], st).solve()
    assert str(sol.status) == 'Solved', sol.status
    return np.asarray(sol.x)[:n]


def test_total_current_optimum_is_the_dense_qp(loop) -> None:
    n = 100
    p, p_fb = loop.to_output.lifted(n), loop.to_feedback.lifted(n)
    t = np.arange(n)
    e = 2e-3 * np.sin(t / 8.0) * np.max(np.abs(p)) / 1e-4   # errors of about 1 A
    u = 0.3 * np.sin(t / 5.0)
    free = make_law('constrained', ConstrainedSettings(), loop, DT).update(u, {'e': e})
    u_fb = 0.5 * np.cos(t / 6.0)
    lim = 0.8 * float(np.max(np.abs(free + u_fb + p_fb @ (free - u))))
    law = make_law('constrained', ConstrainedSettings(tolerance=1e-9), loop, DT, lim)
    assert law.limits_total
    new = law.update(u, {'e': e, 'u_fb': u_fb})
    want = _dense_total_qp(p, p_fb, e, u, u_fb, 1e10, 1.0, lim)
    np.testing.assert_allclose(new - u, want, rtol=0, atol=1e-6)
    total = new + u_fb + p_fb @ (new - u)
    assert np.max(np.abs(total)) <= lim * (1 + 1e-6)
    assert np.max(np.abs(total)) == pytest.approx(lim, rel=1e-6)          # active
    # the next update reuses the interior-point set-up with new data: the optimum of a
    # law set up afresh for that data
    nxt = {'e': 0.8 * e, 'u_fb': -0.5 * u_fb}
    again = law.update(new, nxt)
    fresh = make_law('constrained', ConstrainedSettings(tolerance=1e-9), loop, DT, lim)
    np.testing.assert_allclose(again, fresh.update(new, nxt), rtol=0, atol=1e-7)


def test_without_u_fb_in_the_trial_the_update_is_refused(loop) -> None:
    law = make_law('constrained', ConstrainedSettings(), loop, DT, 1.0)
    with pytest.raises(ValueError, match="'u_fb'"):
        law.update(np.zeros(50), {'e': np.zeros(50)})


def test_saturated_move_stays_within_the_drive_limit_and_beats_the_clip() -> None:
    """Printer moves that need more current than the drive's 3 A, the simulator clipping
    the total: the clipped norm-optimal law stalls commanding above 3 A; the constrained
    law (``default_model``: the PD loop) commands within it and ends with a lower error.
    """
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_controller.pd import PDController
    from ilc_model.disturbance import Disturbance
    from ilc_model.simulation import SliderSimulation
    from trajectory_server.profiles import printer_profile
    plant, lim = LinearFrictionPlant.rigid(), 3.0
    sim = SliderSimulation(plant, DT, disturbance=Disturbance(), current_limit_a=lim)
    ref = printer_profile(dt=DT, duration_s=1.5, move_time_s=0.1)
    pd = PDController(*PD)
    result = {}
    for name, settings in (('norm_optimal', NormOptimalSettings()),
                           ('constrained', ConstrainedSettings())):
        law = make_law(name, settings, default_model(name, plant, DT, *PD), DT, lim)
        du = np.zeros(ref.n)
        for k in range(6):
            sig = simulate_closed_loop(sim, ref, pd, du, trial=k)
            if k < 5:
                du = law.update(du, sig)
        result[name] = (float(np.max(np.abs(sig['e']))), float(np.max(np.abs(sig['u']))))
    assert result['norm_optimal'][1] > 1.2 * lim              # the clip's total: above
    assert result['constrained'][1] <= 1.01 * lim             # the model's friction gap
    assert result['constrained'][0] < 0.6 * result['norm_optimal'][0], result
