"""An actuator's bias: a constant torque on one joint, told from a floor the warm-up did not see.

An actuator that adds a constant b (N·m) to what it is commanded (an offset in its current
loop, a cable's or a brake's drag) leaves a residual on its own joint alone (the residual is per
joint: a link's contact loads the joints before it too), part of which the identifier then takes
as a change of [m̂_p, d̂], seen on every joint through the payload column φ_m and B_d. Its
detection opens as a collision's and does not clear. After ``relearn_after`` s such a detection
is taken for the floor of a model the warm-up did not see, unless the residual, averaged over
the detector's last window and steady over it (its spread within ``STEADY`` of each joint's
threshold), is one joint's constant and a change of the estimate: r̄ = b e_j + [φ_m  B_d] δp by
least squares, to ``BIAS_FIT`` of its energy (each joint weighed by its threshold, its noise),
b holding the detection open on joint j. Then it is that
actuator's bias: an ``actuator`` detection of gain 1 with ``details["bias"]`` (N·m), closed,
and the controller compensates it (the model told the actuator adds it: the identifier and the
residual re-converge). A contact held that long on the first link only cannot be told from its
joint's bias, nor a model error on one joint alone (an unmodelled friction) at that moment.
Not without two joints more than the unknowns b, m_p, d. A mixin of the detector over its
state.
"""

from __future__ import annotations

import numpy as np

from smc_pin.control.actuator_fit import ActuatorFit
from smc_pin.control.events import Detection
from smc_pin.dynamics.interface import Array

#: the share of the averaged residual's weighted energy one joint's constant and a change of the
#: estimate must explain
BIAS_FIT = 0.9
#: the largest standard deviation over the window, as a share of each joint's threshold, of a
#: steady residual (the encoder noise leaves 0.01-0.06 on the UR5 and the Panda)
STEADY = 0.25
#: s after a bias is identified during which nothing opens: the identifier and the residual
#: re-converge once the model is told of it
BIAS_SETTLE = 0.5


def constant_on_one_joint(
    fit: ActuatorFit, threshold: Array, columns: Array, hysteresis: float
) -> tuple[int, float] | None:
    """(j, b) when ``fit``'s window is a constant b on joint j plus a change of the estimate
    along ``columns`` ([φ_m  B_d], n × k), as the module says; None otherwise."""
    n, count = threshold.size, fit.count
    if count == 0 or n < columns.shape[1] + 3:  # two equations beyond the unknowns at least
        return None
    mean = fit.r_sum / count
    spread = np.sqrt(np.maximum(fit.rr / count - mean * mean, 0.0))
    if np.any(spread > STEADY * threshold):
        return None  # not steady over the window
    scale = 1.0 / threshold
    y = mean * scale
    best: tuple[float, int, float] | None = None
    eye = np.eye(n)
    for j in range(n):
        a = np.column_stack([eye[:, j], columns]) * scale[:, None]
        x, *_ = np.linalg.lstsq(a, y, rcond=None)
        left = float(np.sum((y - a @ x) ** 2))
        if best is None or left < best[0]:
            best = (left, j, float(x[0]))
    assert best is not None
    left, j, b = best
    if left > (1.0 - BIAS_FIT) * float(y.dot(y)) or abs(b) < hysteresis * threshold[j]:
        return None
    return j, b


class BiasRules:
    """Whether a detection that did not clear is an actuator's bias (see the module); the state
    is the detector's."""

    n: int
    joint_names: list[str]
    threshold: Array | None
    hysteresis: float
    _fit: ActuatorFit
    _b_d: Array
    _phi: Array | None
    _hold_until: float
    reclassified: list[Detection]

    def _actuator_bias(self, t: float, d: Detection) -> bool:
        """Whether the collision detection ``d``, open ``relearn_after`` s at ``t``, is an
        actuator's bias: if so it is re-classified (the caller compensates the bias)."""
        if self.threshold is None or self._phi is None:
            return False
        columns = np.column_stack([self._phi, self._b_d])
        found = constant_on_one_joint(self._fit, self.threshold, columns, self.hysteresis)
        if found is None:
            return False
        j, b = found
        d.kind, d.joint, d.joint_name, d.magnitude = "actuator", j, self.joint_names[j], 1.0
        d.details.update(bias=b, classified=t)
        self.reclassified.append(d)  # its reaction, its compensation and the user's callback
        self._hold_until = t + BIAS_SETTLE
        return True
