"""The momentum residual's response to a torque the model misses, and the fit of an actuator's
gain against it from the fault's onset.

When the observer is told the residual (``controller.residual_compensation``: it integrates
u + r) and the residual is taken at the observer's velocity x̂2, a torque τ the model misses
reaches r through the loop the two close (per joint, in the torque space of the momentum):
ε'' + Γ1 ε' + Γ2 ε = τ − r, r' = K_O Γ2 ε, that is

    r / τ = K_O Γ2 / (s³ + Γ1 s² + Γ2 s + K_O Γ2),

a third-order loop (damping 0.25 on the UR5's gains) where a first-order lag K_O / (s + K_O)
would have r follow τ from below. An actuator delivering g times its command leaves
τ = (g − 1) u from the fault's onset on, so that r = (g − 1) ū with ū the loop's response to u
from that onset. :class:`ResidualResponse` holds the loop's impulse response, sampled (zero-order
hold at the control period), and :meth:`ResidualResponse.onset_fit` fits (g − 1) with the onset
among candidate samples: the one whose ū explains r best over a common span, the samples before
a candidate included (r is at its floor there).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from smc_pin.dynamics.interface import Array


class ResidualResponse:
    """Per joint, the residual's response to a missed torque as an impulse response h (n × L):
    r[k] = Σ_{m ≥ 0} h[m] u[k − m], with u[k] the torque r[k] is measured under (the sample's
    pairing: the torque held over the period the residual closes)."""

    def __init__(self, impulse: Array) -> None:
        self.impulse = np.atleast_2d(np.asarray(impulse, dtype=np.float64))
        if self.impulse.shape[1] < 2 or not np.all(np.isfinite(self.impulse)):
            raise ValueError("impulse: expected finite values, at least two samples per joint")

    @classmethod
    def told_observer(
        cls, gamma1: Array, gamma2: Array, gain: float, period: float, length: int
    ) -> ResidualResponse:
        """The loop of an observer told the residual (see the module), per joint's Γ1, Γ2,
        with the residual's bandwidth ``gain`` (K_O, 1/s), ``length`` samples at ``period``."""
        from scipy.linalg import expm  # the matrix exponential of the zero-order hold

        g1 = np.asarray(gamma1, dtype=np.float64).reshape(-1)
        g2 = np.broadcast_to(np.asarray(gamma2, dtype=np.float64), g1.shape)
        if not (gain > 0 and period > 0 and length >= 2):
            raise ValueError("told_observer: gain, period > 0 and length >= 2 expected")
        rows = []
        for a1, a2 in zip(g1.tolist(), g2.tolist(), strict=True):
            # state [ε, ε', r], input τ
            a = np.array([[0.0, 1.0, 0.0], [-a2, -a1, -1.0], [gain * a2, 0.0, 0.0]])
            m = np.zeros((4, 4))
            m[:3, :3], m[1, 3] = a * period, period
            hold = expm(m)
            ad, bd = hold[:3, :3], hold[:3, 3]
            h, x = np.empty(length), bd
            for i in range(length):  # r[k] after u[k] was held one period: h[0] = C B_d
                h[i] = x[2]
                x = ad @ x
            rows.append(h)
        return cls(np.array(rows))

    def respond(self, joint: int, u: Array, start: int = 0) -> Array:
        """The residual of joint ``joint`` that the torque ``u`` from its sample ``start`` on
        (none before) would leave, over all of u's samples: ū[k] = Σ h[m] u[k − m] (zero before
        ``start``; u no longer than the response)."""
        out = np.zeros(len(u))
        out[start:] = np.convolve(u[start:], self.impulse[joint])[: len(u) - start]
        return out

    def onset_fit(
        self, joint: int, r: Array, u: Array, candidates: range
    ) -> tuple[int, float] | None:
        """(s, c): the onset sample s among ``candidates`` (indices into ``r`` and ``u``, the
        joint's residual and its torque over the same samples) and c = g − 1 fitted with ū the
        response to u from s on; the onset whose fit leaves the least of r over the whole span
        (the samples before s, where r is at its floor, included). None when no candidate has
        torque, or the span is longer than the impulse response."""
        m = len(r)
        if m > self.impulse.shape[1] or len(u) != m or not candidates:
            return None
        if candidates[0] < 0 or candidates[-1] >= m:
            return None
        best: tuple[float, int, float] | None = None
        rr = float(r @ r)
        for s in candidates:
            ubar = self.respond(joint, u, s)
            uu = float(ubar @ ubar)
            if uu > 0:
                ru = float(r @ ubar)
                left = rr - ru * ru / uu
                if best is None or left < best[0]:
                    best = (left, s, ru / uu)
        return None if best is None else (best[1], best[2])

    def gain_fit(
        self, joint: int, r: Array, u: Array, sent: Array, rows: int, start: int = 0
    ) -> tuple[float, float] | None:
        """(g, R²): an actuator's gain g over the last ``rows`` samples, from the joint's
        residual ``r``, the torque the model took to act ``u`` and the torque sent to the
        actuator ``sent`` (u over the identified gain in force) over the same samples, the
        fault's onset at sample ``start`` (0: before them, long enough for the response to have
        forgotten what came before): the missed torque is g·sent − u from the onset, so
        r + ū = g·s̄ (bars: :meth:`respond` from the onset). R²: the share of r's energy over
        the rows the fit explains; None without torque."""
        m = len(r)
        if m > self.impulse.shape[1] or not 0 < rows <= m - start:
            return None
        y = (r + self.respond(joint, u, start))[m - rows :]
        x = self.respond(joint, sent, start)[m - rows :]
        xx, rr = float(x @ x), float(r[m - rows :] @ r[m - rows :])
        if not (xx > 0 and rr > 0):
            return None
        g = float(y @ x) / xx
        miss = y - g * x
        return g, 1.0 - float(miss @ miss) / rr


class KeptSamples:
    """The last ``length`` samples of (t, r, u, the gains in force) a detector fits an actuator's
    gain over, newest last: ``append((t, r, u, gains))`` each sample (t on the control schedule;
    ``gains`` None for none, never changed in place once appended). A sample ridden through or
    skipped is not appended: :meth:`tail` reads only those since the last such gap (the fits take
    one sample a period)."""

    def __init__(self, length: int, period: float) -> None:
        self.period = float(period)
        self._samples: deque[tuple[float, Array, Array, Array | None]] = deque(maxlen=length)
        self.append = self._samples.append  # (bound once: called every sample)

    def __len__(self) -> int:
        return len(self._samples)

    def tail(self, joint: int) -> tuple[Array, Array, Array, float]:
        """``joint``'s residual, torque and gain in force over the samples since the last gap,
        and the last one's time."""
        kept = list(self._samples)
        times = np.array([sample[0] for sample in kept])
        gaps = np.flatnonzero(np.diff(times) > 1.5 * self.period)
        if gaps.size:
            kept = kept[int(gaps[-1]) + 1 :]
        r = np.array([sample[1][joint] for sample in kept])
        u = np.array([sample[2][joint] for sample in kept])
        gains = np.array([1.0 if sample[3] is None else sample[3][joint] for sample in kept])
        return r, u, gains, float(times[-1])

    def index(self, t: float, m: int, t_last: float) -> int:
        """The index of the sample at ``t`` among ``m`` read by :meth:`tail`, the last at
        ``t_last`` (negative: before the first)."""
        return m - 1 - round((t_last - t) / self.period)
