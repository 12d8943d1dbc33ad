"""ilc_model.discretise.zoh against scipy's cont2discrete, batched and one-input."""

import numpy as np
import pytest
import scipy.signal

from ilc_model.discretise import zoh
from ilc_model.slider import LinearFrictionPlant


@pytest.mark.parametrize('plant', [LinearFrictionPlant.rigid(), LinearFrictionPlant.flexible()],
                         ids=['rigid', 'flexible'])
def test_zoh_is_scipy_cont2discrete(plant: LinearFrictionPlant) -> None:
    b = np.column_stack([plant.b_i, plant.b_f, plant.b_dist])
    n = plant.n_states
    want = scipy.signal.cont2discrete((plant.a, b, np.eye(n), np.zeros((n, 3))), 1e-4,
                                      method='zoh')
    phi, gamma = zoh(plant.a, b, 1e-4)
    np.testing.assert_allclose(phi, want[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(gamma, want[1], rtol=0, atol=1e-14 * np.max(np.abs(want[1])))


def test_zoh_batched_equals_one_by_one() -> None:
    rng = np.random.default_rng(3)
    a = -np.eye(3)[None] * rng.uniform(1, 5, (4, 1, 1)) + 0.1 * rng.standard_normal((4, 3, 3))
    b = rng.standard_normal((4, 3))
    phi, gamma = zoh(a, b, 0.01)
    assert phi.shape == (4, 3, 3) and gamma.shape == (4, 3)
    for k in range(4):
        p1, g1 = zoh(a[k], b[k], 0.01)
        np.testing.assert_array_equal(phi[k], p1)
        np.testing.assert_array_equal(gamma[k], g1)
        want = scipy.signal.cont2discrete((a[k], b[k][:, None], np.eye(3), np.zeros((3, 1))),
                                          0.01, method='zoh')
        np.testing.assert_allclose(g1, want[1][:, 0], rtol=0, atol=1e-14)


@pytest.mark.parametrize('h', [0.0, -1e-3, float('nan'), float('inf')])
def test_zoh_refuses_a_bad_hold_time(h: float) -> None:
    with pytest.raises(ValueError, match='hold time'):
        zoh(-np.eye(2), np.ones(2), h)
