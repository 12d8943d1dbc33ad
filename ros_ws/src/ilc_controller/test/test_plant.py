"""Plant models and the lockstep simulator against analytic results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_model.disturbance import Disturbance, VaryingDisturbance
from ilc_model.slider import FlexibleParams, LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation
from ilc_model.disturbance import _BandForce  # chunk size, for the chunking test

M, KM, D = 0.3, 5.7, 3.0
LINEAR = RigidParams(coulomb_friction_n=0.0)


def _run(sim: SliderSimulation, current: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    ys, vs = [], []
    for _ in range(n):
        sim.step(current)
        y, v = sim.measurement()
        ys.append(y)
        vs.append(v)
    return np.array(ys), np.array(vs)


@pytest.mark.parametrize('substeps', [1, 10])
def test_linear_rigid_constant_current_matches_exact_solution(substeps):
    i, dt, n = 0.8, 1e-3, 500
    sim = SliderSimulation(LinearFrictionPlant.rigid(LINEAR), dt, substeps=substeps)
    y, v = _run(sim, i, n)
    t = np.arange(1, n + 1) * dt
    tau = M / D
    v_exact = KM * i / D * (1.0 - np.exp(-t / tau))
    x_exact = KM * i / D * (t - tau * (1.0 - np.exp(-t / tau)))
    np.testing.assert_allclose(v, v_exact, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(y, x_exact, rtol=1e-10, atol=1e-15)
    assert sim.n == n
    assert sim.time_s == pytest.approx(n * dt)
    assert sim.last_force_n == pytest.approx(KM * i)


def test_linear_rigid_disturbance_step_matches_exact_solution():
    dt, n, f, ts = 1e-3, 400, 2.0, 0.1
    sim = SliderSimulation(LinearFrictionPlant.rigid(LINEAR), dt, disturbance=Disturbance(f, ts))
    y, v = _run(sim, 0.0, n)
    t = np.arange(1, n + 1) * dt
    tr = np.clip(t - ts, 0.0, None)
    tau = M / D
    np.testing.assert_allclose(v, f / D * (1.0 - np.exp(-tr / tau)), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(y, f / D * (tr - tau * (1.0 - np.exp(-tr / tau))),
                               rtol=1e-9, atol=1e-15)
    assert np.all(y[: int(round(ts / dt))] == 0.0)


def test_disturbance_force_at():
    d = Disturbance(force_n=-1.5, start_s=2.0)
    assert d.force_at(1.999) == 0.0
    assert d.force_at(2.0) == -1.5
    assert d.force_at(10.0) == -1.5
    with pytest.raises(ValueError, match='start_s'):
        Disturbance(start_s=-1.0)
    with pytest.raises(ValueError, match='force_n'):
        Disturbance(force_n=math.nan)


def test_coulomb_friction_against_a_stiff_ode_solver():
    """The held-per-substep Coulomb term is first order in the substep: compared with
    an implicit solver at tight tolerance, the error is below 0.5 % of the motion at
    10 substeps and shrinks about in proportion to the substep.
    """
    p = RigidParams()
    dt, n = 1e-3, 300

    def current(k):
        return 0.3 * math.sin(2 * math.pi * 5 * k * dt)  # v crosses 0 repeatedly

    def rhs(t, s, i):
        v = s[0]
        return [(KM * i - D * v - p.coulomb_friction_n * math.tanh(1000 * v)) / M, v]

    y_ref, s = [], [0.0, 0.0]
    for k in range(n):
        sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), s, method='Radau', rtol=1e-10,
                        atol=1e-13, args=(current(k),))
        s = sol.y[:, -1]
        y_ref.append(s[1])
    y_ref = np.array(y_ref)

    def error(substeps):
        sim = SliderSimulation(LinearFrictionPlant.rigid(p), dt, substeps=substeps)
        ys = []
        for k in range(n):
            sim.step(current(k))
            ys.append(sim.measurement()[0])
        return np.max(np.abs(np.array(ys) - y_ref))

    e10, e40 = error(10), error(40)
    assert e10 < 5e-3 * np.max(np.abs(y_ref))
    assert e40 < e10 / 3.0


def test_flexible_static_deflection_of_the_frame_spring():
    """Constant current with an equal and opposite external force on the slider: the
    motor's reaction on the frame, F = km i, deflects the frame spring by F/k_frame and
    the belt by F/k_belt.
    """
    i = 0.5
    force = KM * i
    flex = FlexibleParams()
    plant = LinearFrictionPlant.flexible(RigidParams(), flex)
    sim = SliderSimulation(plant, 1e-3, disturbance=Disturbance(-force, 0.0))
    for _ in range(8000):
        sim.step(i)
    vm, xm, vs, xs, vf, xf = sim.state
    np.testing.assert_allclose(xf, -force / flex.frame_stiffness_n_per_m, rtol=1e-4)
    np.testing.assert_allclose(xm - xs, force / flex.belt_stiffness_n_per_m, rtol=1e-4)
    np.testing.assert_allclose([vm, vs, vf], 0.0, atol=1e-6)
    y, v = sim.measurement()
    assert y == pytest.approx(xs - xf)
    assert v == pytest.approx(vs - vf)


def test_flexible_energy_never_increases_without_input():
    """Exact ZOH of a passive mechanical system: the stored energy is non-increasing."""
    flex, p = FlexibleParams(), RigidParams(coulomb_friction_n=0.0)
    plant = LinearFrictionPlant.flexible(p, flex)
    disc = plant.discretize(1e-3, 10)
    masses = np.array([flex.motor_mass_kg, p.mass_kg, flex.frame_mass_kg])

    def energy(x):
        vm, xm, vs, xs, vf, xf = x
        kin = 0.5 * masses @ np.array([vm, vs, vf]) ** 2
        return kin + 0.5 * flex.belt_stiffness_n_per_m * (xm - xs) ** 2 \
            + 0.5 * flex.frame_stiffness_n_per_m * xf ** 2

    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=6) * np.array([1e-2, 1e-4, 1e-1, 1e-3, 1e-1, 1e-3])
        e = [energy(x)]
        for _ in range(5000):
            x = disc.phi @ x
            e.append(energy(x))
        e = np.array(e)
        assert np.all(np.diff(e) <= 1e-12 * e[0])
        assert e[-1] < 1e-3 * e[0]


def test_flexible_fast_step_equals_the_substep_recursion():
    plant = LinearFrictionPlant.flexible()
    dist = Disturbance(1.0, 0.0505)
    sim = SliderSimulation(plant, 1e-3, substeps=10, disturbance=dist)
    d = sim.disc
    x = sim.state
    rng = np.random.default_rng(1)
    for n in range(150):
        i = float(rng.normal())
        for j in range(d.substeps):
            fc = -d.coulomb_friction_n * math.tanh(d.coulomb_slope_s_per_m * (d.c_v @ x))
            fd = dist.force_at(n * 1e-3 + j * d.h)
            x = d.phi @ x + d.gamma_i * i + d.gamma_f[:, 0] * fc + d.gamma_f[:, 1] * fd
        sim.step(i)
        np.testing.assert_allclose(sim.state, x, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('params, field', [
    (RigidParams(mass_kg=0.0), 'mass_kg'),
    (RigidParams(motor_constant_n_per_a=-5.7), 'motor_constant_n_per_a'),
    (RigidParams(viscous_friction_ns_per_m=math.nan), 'viscous_friction_ns_per_m'),
    (RigidParams(coulomb_friction_n=-0.1), 'coulomb_friction_n'),
    (RigidParams(coulomb_slope_s_per_m=math.inf), 'coulomb_slope_s_per_m'),
])
def test_invalid_rigid_parameters_name_the_field(params, field):
    with pytest.raises(ValueError, match=field):
        params.validate()
    with pytest.raises(ValueError, match=field):
        LinearFrictionPlant.rigid(params)


@pytest.mark.parametrize('field', ['motor_mass_kg', 'belt_stiffness_n_per_m', 'frame_mass_kg',
                                   'frame_stiffness_n_per_m'])
def test_invalid_flexible_parameters_name_the_field(field):
    flex = FlexibleParams(**{field: 0.0})
    with pytest.raises(ValueError, match=field):
        LinearFrictionPlant.flexible(RigidParams(), flex)
    with pytest.raises(ValueError, match='belt_damping_ns_per_m'):
        FlexibleParams(belt_damping_ns_per_m=-1.0).validate()


def test_zero_friction_and_damping_are_valid():
    RigidParams(viscous_friction_ns_per_m=0.0, coulomb_friction_n=0.0).validate()
    FlexibleParams(belt_damping_ns_per_m=0.0, frame_damping_ns_per_m=0.0).validate()


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_current_is_rejected(bad):
    sim = SliderSimulation(LinearFrictionPlant.rigid(), 1e-3)
    with pytest.raises(ValueError, match='finite'):
        sim.step(bad)
    assert sim.n == 0


def test_bad_simulator_settings():
    plant = LinearFrictionPlant.rigid()
    with pytest.raises(ValueError, match='dt'):
        SliderSimulation(plant, 0.0)
    with pytest.raises(ValueError, match='substeps'):
        SliderSimulation(plant, 1e-3, substeps=0)
    with pytest.raises(ValueError, match='noise_std_m'):
        SliderSimulation(plant, 1e-3, noise_std_m=-1.0)
    with pytest.raises(ValueError, match='current_limit_a'):
        SliderSimulation(plant, 1e-3, current_limit_a=0.0)


def test_saturation_reset_and_initial_position():
    sim = SliderSimulation(LinearFrictionPlant.rigid(), 1e-3, current_limit_a=1.0,
                           initial_position_m=0.05)
    assert sim.measurement() == (0.05, 0.0)
    assert sim.last_force_n == 0.0
    sim.step(5.0)
    assert sim.last_force_n == pytest.approx(KM * 1.0)
    sim.step(-5.0)
    assert sim.last_force_n == pytest.approx(-KM * 1.0)
    assert sim.n == 2
    sim.reset(3)
    assert (sim.n, sim.time_s, sim.last_force_n) == (0, 0.0, 0.0)
    assert sim.measurement() == (0.05, 0.0)
    flex = SliderSimulation(LinearFrictionPlant.flexible(), 1e-3, initial_position_m=0.05)
    assert flex.measurement() == pytest.approx((0.05, 0.0))
    for _ in range(100):
        flex.step(0.0)
    assert flex.measurement() == pytest.approx((0.05, 0.0), abs=1e-12)  # at rest, unloaded


def test_measurement_noise_is_seeded_per_trial_and_repeatable():
    sim = SliderSimulation(LinearFrictionPlant.rigid(), 1e-3, noise_std_m=1e-6, noise_seed=7)

    def noise(trial):
        sim.reset(trial)
        out = []
        for _ in range(5000):
            y, _ = sim.measurement()
            assert sim.measurement()[0] == y  # same sample, same value
            out.append(y - sim.true_output()[0])
            sim.step(0.0)
        return np.array(out)

    a, b, c = noise(1), noise(1), noise(2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.std(a) == pytest.approx(1e-6, rel=0.05)
    assert abs(np.mean(a)) < 1e-7


def test_simulate_closed_loop_sample_order():
    """u_n answers the measurement of sample n, before the step (the nodes' order)."""

    class Recorder:
        def __init__(self):
            self.calls = []

        def command(self, e, e_dot):
            self.calls.append((e, e_dot))
            return 0.1

    class Ref:
        dt = 1e-3
        position = np.full(5, 0.01)
        velocity = np.zeros(5)

    sim = SliderSimulation(LinearFrictionPlant.rigid(LINEAR), 1e-3)
    pd = Recorder()
    du = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    out = simulate_closed_loop(sim, Ref(), pd, du)
    assert pd.calls[0] == (0.01, 0.0)  # y_0 = 0: the initial state, no step yet
    assert sorted(out) == sorted(['t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u'])
    np.testing.assert_allclose(out['e'], out['r'] - out['y'])
    np.testing.assert_allclose(out['u'], 0.1 + du)
    np.testing.assert_allclose(out['t'], np.arange(5) * 1e-3)
    assert out['y'][0] == 0.0 and out['y'][1] > 0.0
    assert sim.n == 5
    with pytest.raises(ValueError, match='delta_u'):
        simulate_closed_loop(sim, Ref(), pd, np.zeros(4))


# ------------------------------------------------- non-repeating disturbances
def _closed_loop_y(sim: SliderSimulation, trials=(0, 1)) -> list[np.ndarray]:
    from ilc_controller.pd import PDController
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=1e-3, duration_s=2.0)
    pd = PDController(207.8, 4.10)
    return [simulate_closed_loop(sim, ref, pd, trial=k)['y'] for k in trials]


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_varying_disturbance_off_is_bit_identical(model):
    plant = getattr(LinearFrictionPlant, model)()
    base = SliderSimulation(plant, 1e-3, disturbance=Disturbance(2.0, 1.0))
    off = SliderSimulation(plant, 1e-3, disturbance=Disturbance(2.0, 1.0),
                           varying=VaryingDisturbance())
    for a, b in zip(_closed_loop_y(base), _closed_loop_y(off)):
        np.testing.assert_array_equal(a, b)
    assert off.trial_disturbance() is off.disturbance  # no draw when nothing varies


def test_random_step_reproducible_per_trial_and_within_its_ranges():
    spec = VaryingDisturbance(force_spread_n=1.0, start_spread_s=0.5, seed=3)
    nominal = Disturbance(2.0, 8.0)
    steps = [spec.step_for_trial(nominal, k) for k in range(200)]
    assert steps[5] == spec.step_for_trial(nominal, 5)  # same (seed, trial), same step
    assert steps[5] != VaryingDisturbance(1.0, 0.5, seed=4).step_for_trial(nominal, 5)
    forces = np.array([s.force_n for s in steps])
    starts = np.array([s.start_s for s in steps])
    assert np.all((forces >= 1.0) & (forces <= 3.0)) and np.all((starts >= 7.5) & (starts <= 8.5))
    assert len(set(forces.tolist())) == 200 and len(set(starts.tolist())) == 200
    # uniform draws: the 200 values cover the range
    assert forces.min() < 1.1 and forces.max() > 2.9 and starts.min() < 7.55 and starts.max() > 8.45
    # only the size varies: the start stays the nominal one exactly
    size_only = VaryingDisturbance(force_spread_n=1.0).step_for_trial(nominal, 1)
    assert size_only.start_s == 8.0 and size_only.force_n != 2.0
    # instead of a nominal step: random size and sign around 0
    instead = [VaryingDisturbance(force_spread_n=2.0).step_for_trial(None, k).force_n
               for k in range(50)]
    assert min(instead) < 0.0 < max(instead)


def test_random_step_is_applied_by_the_simulation():
    plant = LinearFrictionPlant.rigid(LINEAR)
    spec = VaryingDisturbance(force_spread_n=1.0, start_spread_s=0.05, seed=1)
    sim = SliderSimulation(plant, 1e-3, disturbance=Disturbance(2.0, 0.1), varying=spec)
    for k in (0, 1):
        sim.reset(k)
        step = sim.trial_disturbance()
        assert step == spec.step_for_trial(Disturbance(2.0, 0.1), k)
        ref = SliderSimulation(plant, 1e-3, disturbance=step)
        ref.reset(k)
        for _ in range(300):
            sim.step(0.0)
            ref.step(0.0)
        assert sim.true_output() == ref.true_output()  # the same step, bit for bit
    a, b = _closed_loop_y(sim)
    assert not np.allclose(a, b)  # different trials differ


def _band(spec: VaryingDisturbance, trial: int, n: int, dt: float = 1e-3) -> np.ndarray:
    sim = SliderSimulation(LinearFrictionPlant.rigid(), dt, varying=spec)
    sim.reset(trial)
    return sim.band_force_n(n)


def test_band_limited_force_reproducible_and_different_per_trial():
    spec = VaryingDisturbance(noise_std_n=0.5, noise_bandwidth_hz=20.0, seed=9)
    a, b, c = _band(spec, 1, 20000), _band(spec, 1, 20000), _band(spec, 2, 20000)
    np.testing.assert_array_equal(a, b)
    assert abs(np.corrcoef(a, c)[0, 1]) < 0.1
    # chunked generation (trials longer than one chunk) = one long realisation


def test_band_limited_force_does_not_depend_on_the_chunking(monkeypatch):
    spec = VaryingDisturbance(noise_std_n=0.5, noise_bandwidth_hz=20.0, seed=9)
    a = _band(spec, 1, 20000)  # more than one chunk
    assert a.size > _BandForce.CHUNK
    monkeypatch.setattr(_BandForce, 'CHUNK', 1000)
    np.testing.assert_allclose(_band(spec, 1, 20000), a, rtol=0, atol=1e-15)


def test_band_limited_force_std_and_bandwidth():
    import scipy.signal
    dt, std, bw = 1e-3, 0.5, 10.0
    spec = VaryingDisturbance(noise_std_n=std, noise_bandwidth_hz=bw)
    f = np.concatenate([_band(spec, k, 50000) for k in range(4)])  # 200 s
    assert np.std(f) == pytest.approx(std, rel=0.05)
    assert abs(np.mean(f)) < 0.05 * std
    # stationary from t = 0 (warm-up): the first 0.5 s has the same spread
    starts = np.concatenate([_band(spec, k, 500) for k in range(40)])
    assert np.std(starts) == pytest.approx(std, rel=0.15)
    freq, psd = scipy.signal.welch(f, fs=1.0 / dt, nperseg=8192)
    low = np.mean(psd[(freq > 0.5) & (freq < 2.0)])
    at_bw = np.mean(psd[(freq > 0.9 * bw) & (freq < 1.1 * bw)])
    assert at_bw / low == pytest.approx(0.5, rel=0.25)  # -3 dB at the cutoff
    assert np.mean(psd[(freq > 9 * bw) & (freq < 11 * bw)]) / low < 1e-3  # 2nd order: -40 dB


def test_band_limited_force_acts_on_the_slider():
    plant = LinearFrictionPlant.rigid(LINEAR)
    spec = VaryingDisturbance(noise_std_n=1.0, noise_bandwidth_hz=5.0, seed=2)
    sim = SliderSimulation(plant, 1e-3, varying=spec)
    sim.reset(0)
    force = sim.band_force_n(200)
    disc = sim.disc
    x = sim.state
    for n in range(200):
        for _ in range(disc.substeps):
            x = disc.phi @ x + disc.gamma_f[:, 1] * force[n]
        sim.step(0.0)
    np.testing.assert_allclose(sim.state, x, rtol=1e-9, atol=1e-15)
    flex = SliderSimulation(LinearFrictionPlant.flexible(), 1e-3, varying=spec)
    y0, y1 = _closed_loop_y(flex)
    assert not np.allclose(y0, y1)


@pytest.mark.parametrize('kwargs, field', [
    ({'force_spread_n': -1.0}, 'force_spread_n'),
    ({'start_spread_s': math.nan}, 'start_spread_s'),
    ({'noise_std_n': math.inf}, 'noise_std_n'),
    ({'noise_bandwidth_hz': 0.0}, 'noise_bandwidth_hz'),
    ({'noise_order': 9}, 'noise_order'),
    ({'seed': -1}, 'seed'),
])
def test_bad_varying_disturbance_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        VaryingDisturbance(**kwargs)


def test_varying_disturbance_must_fit_the_simulation():
    plant = LinearFrictionPlant.rigid()
    with pytest.raises(ValueError, match='noise_bandwidth_hz.*Nyquist'):
        SliderSimulation(plant, 1e-3, varying=VaryingDisturbance(noise_std_n=1.0,
                                                                 noise_bandwidth_hz=500.0))
    with pytest.raises(ValueError, match='start_spread_s.*before the trial'):
        SliderSimulation(plant, 1e-3, disturbance=Disturbance(2.0, 0.5),
                         varying=VaryingDisturbance(start_spread_s=1.0))
