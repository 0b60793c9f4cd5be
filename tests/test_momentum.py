"""Identification from the generalized momentum, the residual, step() and payload change events."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_pin.apps.run import run
from smc_pin.control.anchored import AnchoredResidual
from smc_pin.control.events import PayloadChangeDetector
from smc_pin.control.identifier import TorqueBalance
from smc_pin.control.momentum import MomentumResidual
from smc_pin.dynamics import TwoLinkClosedForm, load_robot
from smc_pin.errors import ConfigError
from smc_pin.setup.build import load_setup
from smc_pin.setup.loading import load_config

from .conftest import REPO

CONFIGS = REPO / "configs"
ENCODER = 2 * math.pi / 2**20  # a 20-bit encoder
NOISE = ["sensor.noise_std=1e-5", f"sensor.quantization={ENCODER}"]
MOMENTUM = ["identifier.method=momentum"]
PAPER = ["identifier.method=paper", "controller.residual_compensation=false"]


def _summary(config, *overrides):
    setup = load_setup(CONFIGS / f"{config}.yaml", list(overrides))
    result, summary = run(setup)
    return summary, result.log, setup


@pytest.mark.parametrize("model", ["robot", "closed_form"])
def test_momentum_terms_are_the_split_momentum_and_its_rate(model, rng):
    if model == "robot":
        m = load_robot("ur5", payload_frame="tool0", payload_com=(0, 0.02, 0.05))
    else:
        m = TwoLinkClosedForm()
    q, v = rng.uniform(-1, 1, m.nv), rng.uniform(-1, 1, m.nv)
    p1, p2, f1, f2 = m.momentum_affine(q, v)
    for m_p in (0.0, 2.5):
        H, C, G = m.mass_matrix(q, m_p), m.coriolis(q, v, m_p), m.gravity(q, m_p)
        np.testing.assert_allclose(p1 + m_p * p2, H @ v, atol=1e-12)
        np.testing.assert_allclose(f1 + m_p * f2, C.T @ v - G, atol=1e-10)


def test_the_sampled_momentum_balance_is_exact_on_the_true_velocity():
    """The plant is the model and the velocity the truth: the regression (u[k−1] over the
    period, the trapezoid on the rest) leaves only the integrator's error."""
    s, _, _ = _summary(
        "two_link", "model.error=0", "velocity.source=measured", *MOMENTUM,
        "identifier.momentum.tau=0.002",
    )  # fmt: skip
    assert s["payload_error_rms"] < 2e-3, s["payload_error_rms"]
    assert s["disturbance_error_rms"][0] < 1e-2, s["disturbance_error_rms"]


@pytest.mark.slow  # full-length runs
def test_momentum_survives_encoder_noise_where_eq_32_does_not():
    """Two-link, exact model, 1e-5 rad of noise and a 20-bit encoder (the issue's targets)."""
    paper, _, _ = _summary("two_link", "model.error=0", *NOISE)
    mom, _, _ = _summary(
        "two_link", "model.error=0", *NOISE, *MOMENTUM, "identifier.momentum.tau=0.1"
    )
    assert mom["payload_error_rms"] <= min(0.2, 0.2 * paper["payload_error_rms"]), (mom, paper)
    assert mom["disturbance_error_rms"][0] <= 0.3 * paper["disturbance_error_rms"][0]
    quiet, _, _ = _summary("two_link", "model.error=0", *MOMENTUM, "identifier.momentum.tau=0.1")
    assert quiet["payload_error_rms"] <= 0.02


@pytest.mark.slow  # full-length runs
def test_ur5_with_noise_identifies_its_payload_to_half_a_percent():
    s, log, _ = _summary("ur5", *NOISE)
    mean = float(np.mean(log["p_true"][log["t"] >= 2.0, 0]))
    assert s["payload_error_rms"] <= 0.005 * mean, s["payload_error_rms"]


@pytest.mark.slow  # full-length runs
def test_pick_and_place_is_tracked_and_each_change_reported_once():
    s, log, _ = _summary(
        "ur5", "model.error=0", *NOISE, "plant.payload_mass='1 + 2*step(t - 4) - 2*step(t - 7)'"
    )
    t, err = log["t"], np.abs(log["p_hat"][:, 0] - log["p_true"][:, 0])
    for start, end in ((4.5, 7.0), (7.5, 10.0)):
        window = (t >= start) & (t < end)
        assert err[window].max() <= 0.15, (start, err[window].max())
    events = s["payload_events"]
    assert [round(e["from"]) for e in events] == [1, 3] and [round(e["to"]) for e in events] == [
        3,
        1,
    ]
    for event, change in zip(events, (4.0, 7.0), strict=True):
        assert change <= event["t"] <= change + 0.3, events
    assert int(log["payload_event"].sum()) == 2  # marked in the log where they were detected


@pytest.mark.slow  # full-length runs
def test_a_slowly_changing_payload_is_no_event():
    s, _, _ = _summary("two_link", "model.error=0", *NOISE, *MOMENTUM)
    assert s["payload_events"] == []


@pytest.mark.slow  # full-length runs
def test_residual_compensation_holds_a_ur10_whose_model_is_10_percent_off():
    s, _, setup = _summary("ur5", "robot.urdf=ur10", "model.error=0.1")
    assert setup.config.controller.residual_compensation
    assert max(s["tracking_max"]) <= 0.02, s["tracking_max"]
    assert max(s["saturation_fraction"]) == 0.0
    off, _, _ = _summary("ur5", "robot.urdf=ur10", "model.error=0.1", *PAPER)
    # the paper's scheme alone: 0.34 rad on wrist_3 (a limit cycle of 2.3 rad with the slower
    # observer, Γ1 = 200, Γ2 = 1e4)
    assert max(off["tracking_max"]) > 10 * max(s["tracking_max"])


def test_the_residual_is_logged_and_is_what_the_model_misses():
    """With the exact model there is nothing to miss; with dry friction in the plant, the
    residual of the wrist is about that friction."""
    _, exact, _ = _summary("ur5", "model.error=0", "sim.duration=3")
    late = exact["t"] >= 2.0
    assert np.abs(exact["residual"][late]).max() < 0.5
    _, log, _ = _summary("ur5_mujoco", "sim.duration=3", "model.calibration=null")
    assert np.sqrt(np.mean(log["residual"][late, 5] ** 2)) > 0.3  # 1 N·m of friction there


@pytest.mark.parametrize(
    "overrides, words",
    [
        (["identifier.residual_gain=450"], "not below observer.gamma1"),
        (["identifier.residual_gain=1500", "observer.gamma1=2000"], r"residual_gain \* control_dt"),
    ],
)
def test_unstable_residual_gains_are_refused(overrides, words):
    with pytest.raises(ConfigError, match=words):
        load_setup(CONFIGS / "ur5.yaml", overrides)


def test_the_observer_residual_loops_damping():
    """ζ of s³ + Γ1 s² + Γ2 s + K_O Γ2 from its roots; a lightly damped loop is a warning that
    names the key and the largest gain that is damped enough (the shipped gains are not)."""
    from smc_pin.control.momentum import residual_gain_for_damping, residual_loop_damping

    # K_O → 0: the observer's own pair, s² + Γ1 s + Γ2 (ζ = Γ1 / 2√Γ2)
    assert residual_loop_damping(10, 5000, 1e-6) == pytest.approx(10 / (2 * 5000**0.5), rel=1e-4)
    assert residual_loop_damping(200, 1e4, 150) == pytest.approx(0.0614, abs=1e-3)
    assert residual_loop_damping(200, 1e4, 199.99) < 1e-4  # the stability limit K_O = Γ1
    best = residual_gain_for_damping(200, 1e4, 0.2)
    assert residual_loop_damping(200, 1e4, best) == pytest.approx(0.2, abs=1e-6)
    setup = load_setup(CONFIGS / "ur5.yaml", ["observer.gamma1=200", "observer.gamma2=10000"])
    (warning,) = [w for w in setup.warnings if "damped" in w]
    assert "identifier.residual_gain" in warning and "damped 0.06" in warning
    assert f"residual_gain <= {best:.3g}" in warning
    assert not [w for w in load_setup(CONFIGS / "ur5.yaml").warnings if "damped" in w]


def test_a_payload_step_does_not_ring_the_residual():
    """The release of the shipped pick-and-place, on the UR5: after a payload step the residual
    settles, it does not ring (it rang for 0.8 s with Γ1 = 200, Γ2 = 1e4, K_O = 150)."""
    mass = "plant.payload_mass=2 - 1.5*step(t - 3)"
    settled = {}
    for name, gains in (("shipped", []), ("ringing", ["observer.gamma1=200",
                                                      "observer.gamma2=10000"])):  # fmt: skip
        _, log, _ = _summary("ur5", "model.error=0", "sim.duration=4.5", mass, *gains)
        late = log["t"] >= 3.3
        settled[name] = np.abs(log["residual"][late]).max()
    assert settled["shipped"] < 0.5 * settled["ringing"], settled


def test_on_eq_32_the_residual_is_the_momentum_residual_one_sample_earlier():
    """The two-link's eq. (32) residual reads the identifier's own regression (no model call of
    its own): r of sample k is the momentum form's of sample k + 1, recomputed from the log
    (q[k + 1], x̂2[k + 1], u[k], the estimate fed after sample k), before and through a
    contact, to the two discretisations' difference."""
    hit = "plant.faults=[{kind: collision, t: 2.0, duration: 0.1, frame: tip, force: [40, 0, 40]}]"
    _, log, setup = _summary("two_link", "sim.duration=2.6", hit)
    residual = setup.controller.residual
    assert isinstance(residual.regression, TorqueBalance)
    own = MomentumResidual(
        residual.regression.model, disturbance_input=residual.disturbance_input,
        period=setup.config.sim.control_dt, gain=residual.gain,
    )  # fmt: skip
    q, v, u, p, r = log["q"], log["dq_hat"], log["u"], log["p_fb"], log["residual"]
    momentum = np.array([own.step(q[k], v[k - 1], u[k - 1], p[k - 1]) for k in range(1, len(q))])
    t = log["t"][:-1]
    gap = np.abs(r[:-1] - momentum)
    before, contact = (t >= 1.0) & (t < 2.0), (t >= 2.0) & (t < 2.3)
    assert gap[before].max() < 0.1, gap[before].max()  # (the thresholds: 13 and 52 N·m)
    peak = np.abs(r[:-1][contact]).max(axis=0)
    assert peak.min() > 30.0, peak  # the contact is there, on both joints
    assert np.all(gap[contact].max(axis=0) < 0.06 * peak), (gap[contact].max(axis=0), peak)


def test_the_anchored_residual_is_the_residual_an_estimate_frozen_at_its_anchor_leaves():
    """Through a contact on the two-link, from 0.02 s after its onset: r plus what the
    anchored residual says the identifier absorbed is, sample by sample, the residual of a
    second momentum residual fed the estimate frozen at the anchor (the lag is linear); on
    eq. (32)'s regression too, the difference of two estimates' errors is φ_m Δm_p + B_d Δd."""
    hit = "plant.faults=[{kind: collision, t: 2.0, duration: 0.1, frame: tip, force: [40, 0, 40]}]"
    _, log, setup = _summary("two_link", "sim.duration=2.4", hit)
    residual = setup.controller.residual
    b_d, dt = residual.disturbance_input, setup.config.sim.control_dt
    fed, frozen = (
        MomentumResidual(residual.regression.model, disturbance_input=b_d, period=dt,
                         gain=residual.gain)
        for _ in range(2)
    )  # fmt: skip
    anchored = AnchoredResidual(b_d, fed.beta)
    q, v, u, p = log["q"], log["dq_hat"], log["u"], log["p_fb"]
    k0 = int(np.searchsorted(log["t"], 2.02))
    gaps, moved = [], 0.0
    for k in range(1, len(q)):
        if k == k0:
            anchored.start(p[k - 1])
        r = fed.step(q[k], v[k - 1], u[k - 1], p[k - 1])
        r_a = anchored.step(r, fed.regression.phi_m, p[k - 1])
        r_f = frozen.step(q[k], v[k - 1], u[k - 1], p[k - 1] if k < k0 else p[k0 - 1])
        if k >= k0:
            gaps.append(np.abs(r_a - r_f).max())
            moved = max(moved, float(np.abs(r_f - r).max()))
    assert moved > 1.0, moved  # the estimate moved during the contact: r and r_f differ
    assert max(gaps) < 1e-9 * max(1.0, moved), max(gaps)
    reg = residual.regression
    assert isinstance(reg, TorqueBalance)
    p1, p2 = (np.array(x)[: 1 + b_d.shape[1]] for x in ([1.3, 0.4, -0.2], [0.2, -0.5, 0.7]))
    assert b_d.shape[1] >= 1
    np.testing.assert_allclose(
        reg.error(p1, b_d) - reg.error(p2, b_d),
        -(reg.phi_m * (p1[0] - p2[0]) + b_d @ (p1[1:] - p2[1:])),
        atol=1e-9,
    )


def test_step_is_for_payloads_not_references():
    with pytest.raises(ConfigError, match=r"reference\.q\[0\].*no derivative"):
        load_config(CONFIGS / "two_link.yaml", ["reference.q=['0.1*step(t - 1)', '0']"])
    cfg, _ = load_config(CONFIGS / "two_link.yaml", ["plant.payload_mass='2*step(t - 1)'"])
    assert cfg.plant.payload_mass == "2*step(t - 1)"


def test_change_detector_on_synthetic_estimates():
    T = 1e-3
    t = np.arange(0, 6, T)
    rng = np.random.default_rng(0)
    start = 2.0 * (1 - np.exp(-t / 0.1))  # converging from p̂(0) = 0
    drift = 0.3 * t / 6  # slow
    jump = 1.5 * (t >= 3.0)
    m_hat = start + drift + jump + 0.02 * rng.standard_normal(t.size)
    detector = PayloadChangeDetector(period=T)
    for tk, m in zip(t, m_hat, strict=True):
        detector.step(float(tk), float(m))
    events = detector.events
    assert len(events) == 1 and 3.0 <= events[0].t <= 3.3
    assert events[0].from_mass == pytest.approx(2.15, abs=0.1)
    assert events[0].to_mass == pytest.approx(3.65, abs=0.1)


@pytest.mark.slow  # full-length runs
def test_events_detected_after_the_run_are_the_on_line_ones():
    """The simulation scans the logged estimate after the loop; a robot's loop (the
    ObserverController from a config) detects on-line: the same samples, the same events."""
    overrides = ["model.error=0", "plant.payload_mass='2 + 2*step(t - 3) - 2*step(t - 6)'",
                 "sim.duration=8", *MOMENTUM]  # fmt: skip
    offline = load_setup(REPO / "configs" / "two_link.yaml", overrides)
    log_off = offline.closed_loop().run().log
    online = load_setup(REPO / "configs" / "two_link.yaml", overrides)
    online.controller.events, online.events = online.events, None
    log_on = online.closed_loop().run().log
    assert offline.events is not None and len(offline.events.events) == 2
    assert [e.as_dict() for e in offline.events.events] == [
        e.as_dict() for e in online.controller.events.events
    ]
    np.testing.assert_array_equal(log_off["payload_event"], log_on["payload_event"])
    assert int(log_off["payload_event"].sum()) == 2
