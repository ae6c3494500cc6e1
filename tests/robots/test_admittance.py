"""Admittance law (seed 002 eqs. 10, 15): discrete step vs the closed-form response."""

import numpy as np
import pytest

from hsmmgmr.robots.admittance import Admittance, admittance_step, step_response_1d


def test_step_response_matches_closed_form():
    # the study's law: M_eff = 0.2 + 2 * 2 / 2 = 2.2 kg, D = 30 N s/m, A = 2, 5 ms step
    m, d, gain, f, dt = 2.2, 45.0, 2.0, 3.0, 0.005
    adm = Admittance(1, m, d, gain=gain, dt=dt)
    t = np.arange(1, 401) * dt
    x = np.array([adm.step([f])[0] for _ in t])
    ref = step_response_1d(t, m, d, gain * f)
    # first-order scheme: error O(dt) of the velocity time constant, < 1 % of the travel
    assert np.max(np.abs(x - ref)) < 0.01 * ref[-1]
    np.testing.assert_allclose(adm.v[0], gain * f / d, rtol=1e-3)


def test_error_shrinks_linearly_with_the_step():
    m, d, f = 2.2, 30.0, 6.0
    errs = []
    for dt in (0.004, 0.002, 0.001):
        n = int(round(1.0 / dt))
        adm = Admittance(1, m, d, dt=dt)
        for _ in range(n):
            adm.step([f])
        errs.append(abs(adm.x[0] - step_response_1d([1.0], m, d, f)[0]))
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.1)
    assert errs[1] / errs[2] == pytest.approx(2.0, rel=0.1)


def test_spring_settles_at_static_deflection_per_axis():
    adm = Admittance(3, [1.0, 2.0, 0.5], 20.0, stiffness=[100.0, 50.0, 10.0], gain=2.0, dt=0.002)
    for _ in range(20000):
        adm.step([1.0, -2.0, 0.5])
    np.testing.assert_allclose(
        adm.x, 2.0 * np.array([1.0, -2.0, 0.5]) / [100.0, 50.0, 10.0], rtol=1e-6
    )


def test_pure_step_is_what_the_class_calls():
    x, v, a = admittance_step(
        np.zeros(1),
        np.zeros(1),
        np.ones(1),
        0.01,
        np.ones(1),
        np.zeros(1),
        np.zeros(1),
        np.ones(1),
        np.zeros(1),
    )
    assert (
        v[0] == pytest.approx(0.01) and x[0] == pytest.approx(1e-4) and a[0] == pytest.approx(1.0)
    )


@pytest.mark.parametrize("mass", [-0.2, 0.0, float("nan")])
def test_negative_mass_raises_naming_mass(mass):
    with pytest.raises(ValueError, match="mass"):
        Admittance(1, mass, 1.0, dt=0.005)


def test_bad_damping_and_input_raise():
    with pytest.raises(ValueError, match="damping"):
        Admittance(1, 1.0, -1.0, dt=0.005)
    with pytest.raises(ValueError, match="u must be 2"):
        Admittance(2, 1.0, 1.0, dt=0.005).step([1.0])
