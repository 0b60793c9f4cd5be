"""The robot's own dynamic parameters: regressor, identifiable part, minimal correction."""

from __future__ import annotations

import numpy as np
import pytest

from smc_pin import load_robot
from smc_pin.dynamics.parameters import (
    apply,
    armature_of,
    fit,
    layout,
    nominal_parameters,
    regressor,
)
from smc_pin.dynamics.physical import body_problems


def _samples(rng, n, count):
    return [(rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-5, 5, n))
            for _ in range(count)]  # fmt: skip


@pytest.mark.parametrize("armature", [False, True])
def test_regressor_times_parameters_is_the_torque(armature, rng):
    robot = load_robot("ur5", payload_frame="tool0")
    lay = layout(robot, armature)
    pi = nominal_parameters(robot, armature)
    assert pi.size == lay.size == len(lay.names())
    for q, v, a in _samples(rng, robot.nv, 5):
        tau = robot.inverse_dynamics(q, v, a) + robot.friction * v
        tau = tau + robot.coulomb_friction * np.sign(v)
        np.testing.assert_allclose(regressor(robot, q, v, a, armature) @ pi, tau, atol=1e-9)


def test_fit_recovers_the_identifiable_part_and_keeps_the_rest(rng):
    """Data from the true two-link (with dry friction); the nominal 10% off: the fitted model
    predicts the true torques on new motions, and moves only where the data say something."""
    true = load_robot("two_link", payload_frame="tip", friction=[10.0, 8.0])
    true.coulomb_friction = np.array([1.5, 0.7])
    nominal = load_robot("two_link", payload_frame="tip").perturbed(0.1)
    lay = layout(true)
    rows, taus = [], []
    for q, v, a in _samples(rng, 2, 200):
        rows.append(regressor(true, q, v, a))
        taus.append(regressor(true, q, v, a) @ nominal_parameters(true))
    result = fit(np.vstack(rows), np.concatenate(taus), nominal_parameters(nominal), 2)
    assert result.rank == 10  # 6 inertial combinations, 2 viscous, 2 dry
    np.testing.assert_allclose(result.base, result.basis @ nominal_parameters(true), atol=1e-8)
    assert np.all(result.residual_rms < 1e-8) and np.all(result.residual_rms_nominal > 0.1)
    # the unidentifiable directions are the nominal's
    null = np.eye(lay.size) - result.basis.T @ result.basis
    np.testing.assert_allclose(null @ result.parameters, null @ result.nominal, atol=1e-8)
    fitted = apply(nominal, result.parameters, lay)
    for q, v, a in _samples(rng, 2, 10):
        want = true.inverse_dynamics(q, v, a) + true.friction * v
        got = fitted.inverse_dynamics(q, v, a) + fitted.friction * v
        np.testing.assert_allclose(got, want, atol=1e-8)
        # the payload split of the corrected model is the true one
        np.testing.assert_allclose(
            fitted.inverse_dynamics_affine(q, v, a)[1],
            true.inverse_dynamics_affine(q, v, a)[1],
            atol=1e-8,
        )
    np.testing.assert_allclose(fitted.coulomb_friction, [1.5, 0.7], atol=1e-8)
    assert armature_of(result.parameters, lay) is None
    assert body_problems(nominal_parameters(true), lay) == []


def test_impossible_bodies_are_named():
    robot = load_robot("two_link", payload_frame="tip")
    lay = layout(robot)
    pi = nominal_parameters(robot)
    pi[10] = -1.0  # the mass of joint2's body
    assert any("joint2" in p and "mass" in p for p in body_problems(pi, lay))


def test_data_that_excite_nothing_are_refused():
    robot = load_robot("two_link", payload_frame="tip")
    with pytest.raises(ValueError, match="equations for"):
        Y = regressor(robot, np.zeros(2), np.ones(2), np.zeros(2))
        fit(Y, Y @ nominal_parameters(robot), nominal_parameters(robot), 2)


def _noisy_two_link_data(rng, count=600, noise=1e-3):
    true = load_robot("two_link", payload_frame="tip", friction=[10.0, 8.0])
    nominal = load_robot("two_link", payload_frame="tip").perturbed(0.1)
    Y = np.vstack([regressor(true, q, v, a) for q, v, a in _samples(rng, 2, count)])
    tau = Y @ nominal_parameters(true) + rng.normal(0.0, noise, Y.shape[0])
    return true, nominal, Y, tau


def test_a_burst_of_outliers_is_left_out_with_its_window(rng):
    """A burst of large errors (e.g. motion above the filter's band) on both joints of 20
    consecutive samples: without rejection it biases the fit; with it the burst and the window
    around it are left out and the fit is as good as on clean data."""
    true, nominal, Y, tau = _noisy_two_link_data(rng)
    burst = np.zeros(tau.size, dtype=bool)
    burst[2 * 300 : 2 * 320] = True
    corrupted = tau + np.where(burst, 0.5 * np.sin(np.arange(tau.size)), 0.0)
    truth = nominal_parameters(true)
    clean = fit(Y, tau, nominal_parameters(nominal), 2)
    plain = fit(Y, corrupted, nominal_parameters(nominal), 2)
    robust = fit(Y, corrupted, nominal_parameters(nominal), 2, outlier_threshold=5.0,
                 outlier_window=11)  # fmt: skip
    error = {name: np.abs(r.base - r.basis @ truth).max()
             for name, r in (("clean", clean), ("plain", plain), ("robust", robust))}  # fmt: skip
    assert error["plain"] > 10 * error["clean"]
    assert error["robust"] < 2 * error["clean"]
    # the burst is out, with at most the window's 5 samples on each side around it
    assert robust.outliers[burst].all()
    assert robust.outliers.sum() <= burst.sum() + 2 * 2 * 5
    assert not plain.outliers.any()


def test_gaussian_noise_is_not_an_outlier(rng):
    _, nominal, Y, tau = _noisy_two_link_data(rng)
    result = fit(Y, tau, nominal_parameters(nominal), 2, outlier_threshold=5.0, outlier_window=11)
    assert result.outliers.mean() < 0.01


def test_a_model_that_does_not_fit_is_not_trimmed_into_one(rng):
    """When more than MAX_OUTLIER_SHARE of the samples would be outliers, none is left out."""
    _, nominal, Y, tau = _noisy_two_link_data(rng)
    spiky = tau.copy()
    spiky[::8] += 1.0  # an error in every fourth sample: not a few outliers
    result = fit(Y, spiky, nominal_parameters(nominal), 2, outlier_threshold=2.0,
                 outlier_window=11)  # fmt: skip
    assert not result.outliers.any()
