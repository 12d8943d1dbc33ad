"""MultiAxisSimulation (ilc_model.multi_axis): n SliderSimulations and the force coupling
between them, against the lone axes and against a hand computation.
"""
import math

import numpy as np
import pytest

from ilc_model.disturbance import Disturbance, VaryingDisturbance
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.multi_axis import MultiAxisSimulation, coupling_problems
from ilc_model.simulation import SliderSimulation

DT = 1e-3
VARYING = VaryingDisturbance(force_spread_n=0.5, start_spread_s=0.01, noise_std_n=0.3,
                             seed=3)


def _currents(n: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.5, 1.5, n)


def _lone(model: str, **kw) -> SliderSimulation:
    return SliderSimulation(getattr(LinearFrictionPlant, model)(), DT,
                            disturbance=Disturbance(2.0, 0.02), noise_std_m=1e-6,
                            noise_seed=5, current_limit_a=1.0, varying=VARYING, **kw)


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_one_joint_is_bit_identical_to_the_lone_axis(model):
    lone = _lone(model)
    multi = MultiAxisSimulation([_lone(model)], ['slider'])
    for trial in (0, 3):
        lone.reset(trial)
        multi.reset(trial)
        for i in _currents(60, trial):
            y, v = lone.measurement()
            ys, vs = multi.measurement()
            assert ys.shape == vs.shape == (1,)
            assert ys[0] == y and vs[0] == v          # bit for bit, noise included
            assert multi.sample() == ([y], [v], [lone.last_force_n])
            lone.step(i)
            multi.step(np.array([i]))
            assert multi.last_force_n[0] == lone.last_force_n
        assert multi.n == lone.n == 60 and multi.time_s == lone.time_s
        assert multi.true_output()[0][0] == lone.true_output()[0]


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_joints_without_coupling_are_independent_axes(model):
    x = _lone(model)
    y1 = SliderSimulation(LinearFrictionPlant.rigid(RigidParams(mass_kg=0.5)), DT,
                          noise_std_m=1e-6, noise_seed=5, joint_index=1)
    multi = MultiAxisSimulation(
        [_lone(model), SliderSimulation(LinearFrictionPlant.rigid(RigidParams(mass_kg=0.5)),
                                        DT, noise_std_m=1e-6, noise_seed=5, joint_index=1)],
        ['gantry_x', 'gantry_y'], force_coupling=[0.0, 0.0, 0.0, 0.0])
    assert multi.force_coupling is None and multi.n_joints == 2
    x.reset(2)
    y1.reset(2)
    multi.reset(2)
    for a, b in zip(_currents(80, 1), _currents(80, 2)):
        ys, vs = multi.measurement()
        assert ys.tolist() == [x.measurement()[0], y1.measurement()[0]]
        assert vs.tolist() == [x.measurement()[1], y1.measurement()[1]]
        assert multi.sample() == (ys.tolist(), vs.tolist(), multi.last_force_n.tolist())
        x.step(a)
        y1.step(b)
        multi.step([a, b])


def test_equal_seeds_give_independent_noise_per_joint():
    def sim(j):
        s = SliderSimulation(LinearFrictionPlant.rigid(), DT, noise_std_m=1e-6,
                             noise_seed=5, joint_index=j,
                             varying=VaryingDisturbance(force_spread_n=1.0, noise_std_n=0.5,
                                                        seed=2))
        s.reset(4)
        return s
    lone = SliderSimulation(LinearFrictionPlant.rigid(), DT, noise_std_m=1e-6, noise_seed=5,
                            varying=VaryingDisturbance(force_spread_n=1.0, noise_std_n=0.5,
                                                       seed=2))
    lone.reset(4)
    s0, s1 = sim(0), sim(1)
    assert s0.measurement() == lone.measurement()
    assert s0.measurement()[0] != s1.measurement()[0]
    assert s0.trial_disturbance() == lone.trial_disturbance()
    assert s0.trial_disturbance() != s1.trial_disturbance()
    assert np.array_equal(s0.band_force_n(50), lone.band_force_n(50))
    assert not np.array_equal(s0.band_force_n(50), s1.band_force_n(50))
    with pytest.raises(ValueError, match='joint_index'):
        SliderSimulation(LinearFrictionPlant.rigid(), DT, joint_index=-1)


def test_coupled_linear_axes_at_rest_follow_the_analytic_solution():
    """Two linear rigid axes (no Coulomb friction) from rest, constant currents, one
    above its limit: joint i feels F_i = km_i·i_i + c_ij·km_j·sat(i_j), so
    v(t) = F/d·(1 − e^(−d t/m)), x(t) = F/d·(t − m/d·(1 − e^(−d t/m))).
    """
    px = RigidParams(mass_kg=0.4, motor_constant_n_per_a=5.7, viscous_friction_ns_per_m=3.0,
                     coulomb_friction_n=0.0)
    py = RigidParams(mass_kg=0.25, motor_constant_n_per_a=4.0, viscous_friction_ns_per_m=2.0,
                     coulomb_friction_n=0.0)
    theta = math.radians(1.0)
    c = [[0.0, math.sin(theta)], [math.sin(theta), 0.0]]
    multi = MultiAxisSimulation(
        [SliderSimulation(LinearFrictionPlant.rigid(px), DT, current_limit_a=2.0),
         SliderSimulation(LinearFrictionPlant.rigid(py), DT, current_limit_a=2.0,
                          joint_index=1)],
        ['gantry_x', 'gantry_y'], force_coupling=c)
    ix, iy = 0.8, -3.0                 # iy saturates at -2 A
    n = 500
    for _ in range(n):
        multi.step([ix, iy])
    t = n * DT
    fx = 5.7 * ix + math.sin(theta) * 4.0 * (-2.0)
    fy = 4.0 * (-2.0) + math.sin(theta) * 5.7 * ix
    y, v = multi.measurement()
    for k, (f, p) in enumerate(((fx, px), (fy, py))):
        m, d = p.mass_kg, p.viscous_friction_ns_per_m
        decay = 1.0 - math.exp(-d * t / m)
        assert v[k] == pytest.approx(f / d * decay, rel=1e-10)
        assert y[k] == pytest.approx(f / d * (t - m / d * decay), rel=1e-10)
    # the coupling is a force, not a motor current: each joint's effort is its own km·i
    assert multi.last_force_n.tolist() == [5.7 * ix, 4.0 * -2.0]


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_coupling_force_acts_as_a_force_on_the_slider(model):
    """With joint 1 held at a constant current, joint 0 (Coulomb friction on) moves
    exactly as a lone axis with a constant step force c·km1·i1 from t = 0.
    """
    c, i1 = 0.05, 1.2
    multi = MultiAxisSimulation(
        [SliderSimulation(getattr(LinearFrictionPlant, model)(), DT),
         SliderSimulation(LinearFrictionPlant.rigid(), DT, joint_index=1)],
        ['a', 'b'], force_coupling=[0.0, c, 0.0, 0.0])
    lone = SliderSimulation(getattr(LinearFrictionPlant, model)(), DT,
                            disturbance=Disturbance(c * 5.7 * i1, 0.0))
    for i0 in _currents(100):
        assert multi.measurement()[0][0] == lone.measurement()[0]
        multi.step([i0, i1])
        lone.step(i0)
    assert multi.measurement()[0][0] == lone.measurement()[0]


def test_bad_coupling_and_currents_are_refused():
    assert coupling_problems([], 1) != []
    assert coupling_problems([[0.0, 0.1], [0.1, 0.0]], 2) == []
    assert coupling_problems([0.0, 0.1, 0.1, 0.0], 2) == []
    assert '4 values' in coupling_problems([0.0, 0.1, 0.1], 2)[0]
    assert 'diagonal' in coupling_problems([0.0, 0.1, 0.1, 0.2], 2)[0]
    assert 'non-finite' in coupling_problems([0.0, math.nan, 0.1, 0.0], 2)[0]

    def sims():
        return [SliderSimulation(LinearFrictionPlant.rigid(), DT),
                SliderSimulation(LinearFrictionPlant.rigid(), DT, joint_index=1)]
    with pytest.raises(ValueError, match=r'entry \(1, 1\)'):
        MultiAxisSimulation(sims(), ['x', 'y'], [0.0, 0.1, 0.1, 0.2])
    with pytest.raises(ValueError, match='one SliderSimulation per joint'):
        MultiAxisSimulation(sims(), ['x'])
    with pytest.raises(ValueError, match='named twice'):
        MultiAxisSimulation(sims(), ['x', 'x'])
    with pytest.raises(ValueError, match='different sample times'):
        MultiAxisSimulation([SliderSimulation(LinearFrictionPlant.rigid(), DT),
                             SliderSimulation(LinearFrictionPlant.rigid(), 2 * DT)], ['x', 'y'])
    multi = MultiAxisSimulation(sims(), ['x', 'y'], [0.0, 0.1, 0.1, 0.0])
    with pytest.raises(ValueError, match=r'1 motor current\(s\) for 2 joint'):
        multi.step([0.5])
    with pytest.raises(ValueError, match=r"joint 'y' must be finite"):
        multi.step([0.5, math.inf])
    assert multi.n == 0 and multi.measurement()[0].tolist() == [0.0, 0.0]   # nothing stepped
