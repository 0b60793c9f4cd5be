"""What a robot gives, made into equations: measured q and applied torque, a zero-phase low-pass
of q, velocities and accelerations at the sample instants (differences corrected to O(T⁴)), the
regressor at every sample, then the same low-pass on both sides of τ = Y π (the held torque u[k]
over [t_k, t_{k+1}] is exactly (u[k−1] + u[k]) / 2 as a triangle average around t_k, and the
regressor is turned into that average too); the edges dropped, a joint's equations near rest left
out (dry friction there is not F_c sign(q̇)), the known payload's torque subtracted."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smc_pin.dynamics.interface import Array, BoolArray
from smc_pin.dynamics.parameters import per_joint_rms, regressor
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError

EDGE_S = 1.0  # s dropped at each end: the tracking transient and the filter's edges


DECIMATE = 2  # at least every second sample into the regression


def stride(filter_hz: float, period: float) -> int:
    """Every how many samples one enters the regression: every ``DECIMATE``-th, or fewer for a
    log sampled far above its filter (a 5 kHz recording low-passed at 15 Hz: every 8th; the
    filtered signals hold nothing between samples 40 times faster than the filter)."""
    return max(DECIMATE, int(1.0 / (40.0 * filter_hz * period)))


REST_WINDOW = 1.5  # filter time constants (1 / filter_hz) around a near-rest moment left out


def measurements_of_log(log: dict[str, Array]) -> tuple[Array, Array, Array]:
    """(t, measured q, applied torque) of a ``smc-pin run`` log."""
    q = log["q_meas"] if "q_meas" in log else log["q"]
    return np.asarray(log["t"]), np.asarray(q), np.asarray(log["u"])


@dataclass(frozen=True)
class Samples:
    """Measurements at every sample, ready for the regressor (see :func:`prepare`)."""

    q: Array  # (N, n) low-passed positions
    v: Array  # (N, n) velocities at the sample instants
    a: Array  # (N, n) accelerations at the sample instants
    tau: Array  # (N, n) the triangle average of the held torque around each sample
    period: float
    filter_hz: float
    lowpass: tuple[Array, Array]  # the zero-phase filter's (b, a)
    held: bool = True  # tau is the triangle average of a held torque (else sampled at t_k)


def second_difference(x: Array, T: float) -> Array:
    """(x[k+1] − 2 x[k] + x[k−1]) / T² along axis 0, the end values repeated."""
    out = np.empty_like(x)
    out[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / T**2
    out[0], out[-1] = out[1], out[-2]
    return out


def prepare(
    t: Array, q: Array, u: Array, filter_hz: float, dq: Array | None = None, held: bool = True
) -> Samples:
    """Velocities, accelerations and torques at the sample instants, from measured q and the
    torque u[k] held over [t_k, t_{k+1}] (``held``; else u[k] is the torque measured at t_k);
    with measured velocities ``dq``, q̇ is their low-pass and q̈ its derivative.

    With a held torque, what the samples give exactly are averages over the two periods
    around t_k with triangular weights: (u[k−1] + u[k]) / 2 of the applied torque, and the
    second difference of q of the acceleration. Central differences, the usual choice, are off
    by O(T²) (q̇ by T²/6 q⃛, the triangle by T²/12 of each signal's second derivative); the error
    is tiny (1e-7 of a UR5 shoulder's torque at 1 kHz) but systematic, and least squares
    absorbs it into the parameters, where a light wrist pays for it on any other trajectory. So
    q̇ and q̈ are corrected here to the sample instants (to O(T⁴), the corrections taken on the
    low-passed signals), and :func:`stack` turns the regressor into the matching triangle
    average.
    """
    from scipy.signal import butter, filtfilt

    if len(t) < 10:
        raise ConfigError("calibration: fewer than 10 samples")
    T = float(np.median(np.diff(t)))
    if not np.allclose(np.diff(t), T, rtol=1e-6, atol=1e-9):
        raise ConfigError("calibration: the samples are not at a fixed rate")
    nyquist = 0.5 / T
    if filter_hz >= nyquist:
        raise ConfigError(f"calibration.filter_hz: {filter_hz:g} Hz is not below {nyquist:g} Hz")
    b, a = butter(4, filter_hz / nyquist)
    qf = filtfilt(b, a, q, axis=0)
    if dq is None:
        v = np.gradient(qf, T, axis=0)  # the mean of q̇ over [t_k − T, t_k + T]: q̇ + T²/6 q⃛
        v -= T**2 / 6.0 * second_difference(filtfilt(b, a, v, axis=0), T)
        acc = second_difference(qf, T)  # the triangle average of q̈: q̈ + T²/12 q⁗
        acc -= T**2 / 12.0 * second_difference(filtfilt(b, a, acc, axis=0), T)
    else:
        v = filtfilt(b, a, dq, axis=0)
        acc = np.gradient(v, T, axis=0)  # q̈ + T²/6 of its second derivative
        acc -= T**2 / 6.0 * second_difference(filtfilt(b, a, acc, axis=0), T)
    # held: exactly the triangle average; sampled: the instant's (stack averages it)
    tau = np.vstack([u[:1], 0.5 * (u[:-1] + u[1:])]) if held else np.array(u, dtype=np.float64)
    return Samples(qf, v, acc, tau, T, filter_hz, (b, a), held)


def lowpass(x: Array, s: Samples, triangle: bool = False, chunk: int = 64) -> Array:
    """The zero-phase low-pass of every column of ``x`` (N × m, in place, a chunk of columns at
    a time); ``triangle``: then turned into the triangle average around each sample,
    x + T²/12 ẍ."""
    from scipy.signal import filtfilt

    b, a = s.lowpass
    for j in range(0, x.shape[1], chunk):
        block = filtfilt(b, a, x[:, j : j + chunk], axis=0)
        if triangle:
            block += s.period**2 / 12.0 * second_difference(block, s.period)
        x[:, j : j + chunk] = block
    return x


def stack(
    model: RobotModel, s: Samples, payload_mass: float, armature: bool, min_velocity: float = 0.0,
    offset: bool = False, coupling: Array | None = None,
) -> tuple[Array, Array, BoolArray]:  # fmt: skip
    """The stacked regressor, the torques of the links (the known payload's taken off) and
    which equations to fit.

    The regressor is computed at every sample and filtered like the torque (both sides of
    τ = Y π through the same linear filter: the equation survives), then the edges are dropped
    and every ``DECIMATE``-th sample kept. A joint's equation is left out of the fit
    (``used`` False) within ``REST_WINDOW`` filter time constants of a moment it moves slower
    than ``min_velocity``: near rest, dry friction is not F_c sign(q̇) (it sticks, or a plant
    smooths it) and the filter spreads the difference over its window."""
    N, n = s.q.shape
    size = regressor(model, s.q[0], s.v[0], s.a[0], armature, offset=offset,
                     coupling=coupling).shape[1]  # fmt: skip
    Y = np.empty((N, n * size + (n if payload_mass else 0)))
    for k in range(N):
        Y[k, : n * size] = regressor(model, s.q[k], s.v[k], s.a[k], armature,
                                     offset=offset, coupling=coupling).ravel()  # fmt: skip
        if payload_mass:
            Y[k, n * size :] = model.inverse_dynamics_affine(s.q[k], s.v[k], s.a[k])[1]
    lowpass(Y, s, triangle=True)  # Y at the instants → the triangle average, as the torque is
    tau = lowpass(s.tau.copy(), s, triangle=not s.held)
    if payload_mass:
        tau -= payload_mass * Y[:, n * size :]
    slow = (np.abs(s.v) < min_velocity).astype(np.uint8)
    if min_velocity > 0:
        from scipy.ndimage import maximum_filter1d

        slow = maximum_filter1d(slow, size=filter_window(s.filter_hz, s.period), axis=0)
    edge = int(round(EDGE_S / s.period))
    keep = slice(edge, N - edge, stride(s.filter_hz, s.period))
    if len(range(*keep.indices(N))) < 10:
        raise ConfigError(f"calibration: the log is too short ({(N - 1) * s.period:.3g} s)")
    return Y[keep, : n * size].reshape(-1, size), tau[keep].ravel(), slow[keep].ravel() == 0


def filter_window(filter_hz: float, period: float, stride: int = 1) -> int:
    """The samples (every ``stride``-th) left out around a near-rest moment or an outlier:
    ``REST_WINDOW`` filter time constants on each side, what the zero-phase filter spreads a
    sample over."""
    return 2 * int(round(REST_WINDOW / (filter_hz * period * stride))) + 1


def residual_rms(data: tuple[Array, Array, BoolArray], params: Array, n: int) -> Array:
    Y, tau, used = data
    return per_joint_rms(tau - Y @ params, n, used)
