"""The algorithms on hand-derived cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_pin import load_robot
from smc_pin.control import (
    AdaptiveSmoothSMC,
    EstimateFilter,
    ProjectedIdentifier,
    SlidingObserver,
    saturate,
)

from .conftest import REPO
from .models import DoubleIntegrator

B = np.ones((2, 1))


@pytest.fixture(scope="module")
def two_link():
    return load_robot(REPO / "urdf" / "two_link.urdf", payload_frame="tip")


def test_observer_converges_on_a_double_integrator():
    obs = SlidingObserver(DoubleIntegrator(), gamma1=10, gamma2=5000, k=10, use_disturbance=False)
    obs.reset([0.0, 0.0], [-1.0, 2.0], -10, [-100, -200])
    T = 1e-3
    errs = []
    for k in range(3000):
        t = k * T
        q = np.array([np.sin(t), 0.5 * np.cos(2 * t)])
        dq = np.array([np.cos(t), -np.sin(2 * t)])
        u = np.array([-np.sin(t), -2.0 * np.cos(2 * t)])  # the true acceleration (H = I)
        obs.step(q, u, T)
        errs.append(np.abs(obs.dq_hat - np.array([np.cos(t + T), -np.sin(2 * (t + T))])).max())
        assert np.all(obs.theta1 < 0) and np.all(obs.theta2 < 0)
    assert errs[0] > 0.5  # starts wrong (x̂2(0) = [-1, 2])
    assert max(errs[-1000:]) < 1e-2  # and converges
    assert abs(obs.q_hat[0] - np.sin(3.0)) < 1e-3 and dq is not None


def test_observer_gain_adaptation_follows_eqs_3_and_4():
    obs = SlidingObserver(DoubleIntegrator(), gamma1=1, gamma2=1, k=1, lambda1=2, rho1=3,
                          lambda2=0.5, rho2=4)  # fmt: skip
    obs.reset([0.1, -0.2], [0.0, 0.0], [-1.0, -2.0], [-3.0, -4.0])
    obs.step(np.zeros(2), np.zeros(2), 0.01)
    np.testing.assert_allclose(obs.theta1, [-1 + 0.01 * (2 * 1 - 3 * 0.1), -2 + 0.01 * (4 - 0.6)])
    np.testing.assert_allclose(obs.theta2, [-3 + 0.01 * (1.5 - 0.4), -4 + 0.01 * (2 - 0.8)])


def test_observer_rejects_positive_initial_gains():
    obs = SlidingObserver(DoubleIntegrator(), gamma1=1, gamma2=1, k=1)
    with pytest.raises(ValueError, match="negative"):
        obs.reset([0, 0], [0, 0], 1.0, -1.0)


def test_controller_with_eta_zero_is_computed_torque(two_link, rng):
    c = AdaptiveSmoothSMC(two_link, psi=[20, 15], k=1, lambda_c=0, rho_c=0, disturbance_input=B)
    c.reset(0.0)
    for _ in range(10):
        q, dq_hat, y, dy, ddy = rng.normal(size=(5, 2))
        m, d = 3.2, np.array([-0.4])
        u = c.step(q, dq_hat, y, dy, ddy, 1e-3, m, d)
        psi = np.array([20.0, 15.0])
        e, de = q - y, dq_hat - dy
        a = ddy - 2 * psi * de - psi**2 * e
        s = two_link.payload_split(q, dq_hat)
        H, C, G = s.mass_matrix(m), s.coriolis(m), s.gravity(m)
        expected = H @ a + C @ dq_hat + two_link.friction * dq_hat + G - B @ d
        np.testing.assert_allclose(u, expected, atol=1e-10)
        assert np.all(c.eta == 0.0)


def test_controller_gain_adaptation_follows_eq_15(two_link):
    c = AdaptiveSmoothSMC(two_link, psi=2, k=1, lambda_c=[1, 2], rho_c=[3, 4])
    c.reset([-5, -10])
    q, dq, y, dy = np.array([0.1, 0.2]), np.array([0.3, -0.1]), np.zeros(2), np.zeros(2)
    c.step(q, dq, y, dy, np.zeros(2), 0.01)
    s = dq + 2 * q
    np.testing.assert_allclose(c.s_c, s)
    np.testing.assert_allclose(
        c.eta, [-5 + 0.01 * (5 - 3 * abs(s[0])), -10 + 0.01 * (20 - 4 * abs(s[1]))]
    )


def test_identifier_recovers_known_parameters_exactly(two_link, rng):
    ident = ProjectedIdentifier(two_link, disturbance_input=B, p0=[0, 0], p_min=[0, -10],
                                p_max=[10, 10])  # fmt: skip
    for _ in range(20):
        q, v, a = rng.uniform(-2, 2, size=(3, 2))
        p = np.array([rng.uniform(0.5, 5), rng.uniform(-3, 3)])
        u = two_link.inverse_dynamics(q, v, a, p[0]) + two_link.friction * v - B @ p[1:]
        np.testing.assert_allclose(ident.step(q, v, a, u), p, rtol=1e-9, atol=1e-9)
    assert ident.ill_conditioned_steps == 0


def test_identifier_clips_at_its_bounds(two_link):
    ident = ProjectedIdentifier(two_link, disturbance_input=B, p0=[1, 0], p_min=[0.5, -1],
                                p_max=[2, 1])  # fmt: skip
    q, v, a = np.array([0.7, -0.4]), np.array([0.5, 1.0]), np.array([1.0, -2.0])
    u = two_link.inverse_dynamics(q, v, a, 7.0) + two_link.friction * v - B @ [-5.0]
    np.testing.assert_allclose(ident.step(q, v, a, u), [2.0, -1.0])
    u = two_link.inverse_dynamics(q, v, a, 0.1) + two_link.friction * v - B @ [5.0]
    np.testing.assert_allclose(ident.step(q, v, a, u), [0.5, 1.0])


def test_identifier_keeps_last_estimate_when_ill_conditioned(two_link):
    ident = ProjectedIdentifier(two_link, disturbance_input=B, p0=[3, -1], p_min=[0, -10],
                                p_max=[10, 10])  # fmt: skip
    z = np.zeros(2)  # hanging at rest: the payload column G2 is zero, Φ is rank 1
    p = ident.step(z, z, z, np.array([1.0, 2.0]))
    np.testing.assert_array_equal(p, [3, -1])
    assert ident.ill_conditioned_steps == 1 and not ident.last_well_conditioned
    assert np.all(np.isfinite(p))
    bad = ident.step(z, np.array([np.nan, 0]), z, z)
    assert np.all(np.isfinite(bad)) and ident.ill_conditioned_steps == 2


def test_more_unknowns_than_joints_is_refused(two_link):
    with pytest.raises(ValueError, match="3 unknowns.*only 2 equations"):
        ProjectedIdentifier(two_link, disturbance_input=np.eye(2), p0=[0, 0, 0], p_min=[0] * 3,
                            p_max=[1] * 3)  # fmt: skip


def test_estimate_filter_modes():
    f = EstimateFilter([0.0, 0.0], mode="lowpass", tau=0.1)
    v = f.step(np.array([1.0, -2.0]), 0.01)
    alpha = 1 - math.exp(-0.1)
    np.testing.assert_allclose(v, [alpha, -2 * alpha])
    for _ in range(2000):
        v = f.step(np.array([1.0, -2.0]), 0.01)
    np.testing.assert_allclose(v, [1.0, -2.0], atol=1e-8)
    raw = EstimateFilter([0.0], mode="raw")
    assert raw.step(np.array([5.0]), 0.01)[0] == 5.0
    off = EstimateFilter([0.3], mode="off")
    assert off.step(np.array([5.0]), 0.01)[0] == 0.3
    with pytest.raises(ValueError, match="allowed"):
        EstimateFilter([0.0], mode="kalman")


def test_saturate():
    np.testing.assert_array_equal(
        saturate(np.array([200.0, -80.0, 3.0]), np.array([150.0, 75.0, 10.0])), [150, -75, 3]
    )


def test_semi_implicit_observer_equals_euler_without_friction_and_is_stable_with_it():
    def make(integrator, friction):
        model = DoubleIntegrator()
        model.friction = np.full(2, friction)
        obs = SlidingObserver(model, gamma1=100, gamma2=5000, k=10, use_disturbance=False,
                              integrator=integrator)  # fmt: skip
        obs.reset([0.0, 0.0], [1.0, -1.0], -10, -100)
        return obs

    a, b = make("euler", 0.0), make("semi_implicit", 0.0)
    for _ in range(100):
        a.step(np.zeros(2), np.ones(2), 1e-3)
        b.step(np.zeros(2), np.ones(2), 1e-3)
    np.testing.assert_array_equal(a.dq_hat, b.dq_hat)
    # friction/inertia = 5000 1/s: Euler's factor 1 - T F / H = -4 diverges, semi-implicit does not
    stiff_euler, stiff_si = make("euler", 5000.0), make("semi_implicit", 5000.0)
    for _ in range(50):
        stiff_euler.step(np.zeros(2), np.zeros(2), 1e-3)
        stiff_si.step(np.zeros(2), np.zeros(2), 1e-3)
    assert not np.all(np.abs(stiff_euler.dq_hat) < 1e6)
    assert np.all(np.abs(stiff_si.dq_hat) < 1.0)


def test_gain_adaptation_step_is_forward_euler_of_its_rate_for_any_period():
    from smc_pin.control.gains import GainAdaptation

    law = GainAdaptation(np.array([2.0, 0.5]), np.array([3.0, 4.0]))
    theta, s = np.array([-1.0, -2.0]), np.array([0.1, -0.3])
    for dt in (1e-3, 1e-2, 1e-3):  # the cached coefficients follow a change of period
        np.testing.assert_allclose(
            law.step(theta, np.abs(s), dt), theta + dt * law.rate(theta, np.abs(s)), rtol=1e-14
        )
    np.testing.assert_allclose(law.rate(theta, np.abs(s)), [2 * 1 - 3 * 0.1, 0.5 * 2 - 4 * 0.3])


def test_observer_rows_read_before_a_step_keep_their_values():
    """The identifier differences x̂2 across a step: a step must not write into the old state."""
    obs = SlidingObserver(DoubleIntegrator(), gamma1=10, gamma2=100, k=10)
    obs.reset([0.0, 0.0], [1.0, -1.0], -1.0, -2.0)
    dq_before, theta_before = obs.dq_hat, obs.theta2
    kept = dq_before.copy(), theta_before.copy()
    obs.step(np.array([0.1, 0.2]), np.array([1.0, 2.0]), 1e-3)
    np.testing.assert_array_equal(dq_before, kept[0])
    np.testing.assert_array_equal(theta_before, kept[1])
    assert not np.array_equal(obs.dq_hat, kept[0])


def test_identifier_leaves_out_the_rows_it_is_told_to(rng):
    """A locked joint's torque balance is its lock's: the identifier regresses the other
    joints' (``rows``) and finds [m_p, d] exactly; with every row, the lock's torque spoils it."""
    ur5 = load_robot("ur5", payload_frame="tool0")
    ones = np.ones((6, 1))
    ident = ProjectedIdentifier(ur5, disturbance_input=ones, p0=[0, 0], p_min=[0, -10],
                                p_max=[10, 10])  # fmt: skip
    q, v, a = rng.uniform(-1, 1, size=(3, 6))
    p = np.array([2.0, -0.5])
    u = ur5.inverse_dynamics(q, v, a, p[0]) + ur5.friction * v - ones @ p[1:]
    u[2] += 30.0  # the elbow's lock
    assert not np.allclose(ident.step(q, v, a, u), p, atol=1e-3)
    ident.rows = np.arange(6) != 2
    np.testing.assert_allclose(ident.step(q, v, a, u), p, rtol=1e-9, atol=1e-9)
