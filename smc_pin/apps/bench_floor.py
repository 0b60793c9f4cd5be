"""The benchmark's floor: the Pinocchio work a control sample makes, counted on the running loop
(:func:`count_calls`), and the same calls timed bare on a private copy of the model
(:class:`Floor`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import pinocchio as pin

from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.robot import RobotModel
from smc_pin.setup.build import Setup
from smc_pin.sim.simulation import ClosedLoop

#: what each of a RobotModel's dynamics methods costs in Pinocchio calls (the payload-inertia
#: updates are counted where they happen, in ``_set_payload``)
METHOD_CALLS: dict[str, dict[str, int]] = {
    "inverse_dynamics": {"rnea": 1},
    "inverse_dynamics_affine": {"rnea": 2},  # one RNEA on each of the 0 kg and 1 kg copies
    "forward_dynamics": {"aba": 1},
    "mass_matrix": {"crba": 1},
    "coriolis": {"coriolis": 1},
    "gravity": {"gravity": 1},
    "bias": {"rnea": 1},  # nonLinearEffects: an RNEA with zero acceleration
    # gravity, RNEA and the Coriolis matrix on each of the 0 kg and 1 kg copies
    "momentum_affine": {"rnea": 2, "coriolis": 2, "gravity": 2},
}


@dataclass
class CallCounts:
    """Pinocchio work per control sample: RNEA, ABA, CRBA, Coriolis-matrix and gravity calls
    and payload-inertia updates."""

    rnea: float = 0.0
    aba: float = 0.0
    crba: float = 0.0
    coriolis: float = 0.0
    gravity: float = 0.0
    inertia: float = 0.0

    KINDS = ("rnea", "aba", "crba", "coriolis", "gravity", "inertia")
    LABELS = ("RNEA", "ABA", "CRBA", "Coriolis", "gravity", "inertia")

    def whole(self) -> tuple[int, ...]:
        """The counts rounded to whole calls, in the order of ``KINDS``."""
        return tuple(round(getattr(self, kind)) for kind in self.KINDS)

    @classmethod
    def describe(cls, counts: tuple[int, ...]) -> str:
        """``"3 RNEA, 1 ABA, 2 inertia"``: RNEA, ABA and inertia always, the others if made."""
        parts = [
            f"{c} {label}"
            for kind, label, c in zip(cls.KINDS, cls.LABELS, counts, strict=True)
            if c or kind in ("rnea", "aba", "inertia")
        ]
        return ", ".join(parts)


def count_calls(loop: ClosedLoop, start: int, samples: int = 50) -> tuple[CallCounts, CallCounts]:
    """What the control step and the plant period call, counted over ``samples`` samples.

    Every :class:`RobotModel` of the loop (plant, controller, observer, identifier, residual)
    is watched; an inertia update is counted only when the payload really changes (the models
    skip the rest). Returns (control, plant) averages per sample.
    """
    oc = loop.controller
    models = [getattr(loop.plant, "model", None), oc.controller.model, oc.observer.model]
    models.append(getattr(oc.identifier, "model", None))
    residual = oc.residual
    models.append(getattr(residual.regression, "model", None) if residual is not None else None)
    robots = {id(m): m for m in models if isinstance(m, RobotModel)}
    control, plant = CallCounts(), CallCounts()
    target = [control]  # where the wrappers count: the control step or the plant period

    def counted(method: Any, calls: dict[str, int]) -> Any:
        def wrapper(*args: Any) -> Any:
            counts = target[0]
            for kind, c in calls.items():
                setattr(counts, kind, getattr(counts, kind) + c)
            return method(*args)

        return wrapper

    def watch(robot: RobotModel) -> None:
        for name, calls in METHOD_CALLS.items():
            setattr(robot, name, counted(getattr(robot, name), calls))
        set_payload = robot._set_payload

        def counted_set(m_p: float) -> None:
            if m_p != robot._m_p:
                target[0].inertia += 1
            set_payload(m_p)

        robot._set_payload = counted_set  # type: ignore[method-assign]

    for robot in robots.values():
        watch(robot)
    try:
        for k in range(start, start + samples):
            target[0] = control
            u = loop.control(k)
            target[0] = plant
            loop.advance_plant(k, u)
    finally:
        for robot in robots.values():  # back to the class's methods
            for name in (*METHOD_CALLS, "_set_payload"):
                vars(robot).pop(name, None)
    for c in (control, plant):
        for kind in CallCounts.KINDS:
            setattr(c, kind, getattr(c, kind) / samples)
    return control, plant


class Floor:
    """The bare Pinocchio calls of one sample, on a private copy of the model.

    The calls are those :func:`count_calls` found (rounded to whole calls): RNEA, ABA, CRBA,
    the Coriolis matrix, gravity and ``model.inertias[j] = Inertia.FromDynamicParameters(p)``,
    with their inputs prepared outside the timed region. The copy keeps the timed loop's own
    model untouched.
    """

    def __init__(self, setup: Setup, control: CallCounts, plant: CallCounts) -> None:
        robot = setup.robot
        self.model = pin.Model(robot.model)
        self.data = self.model.createData()
        self.joint = robot._payload_joint
        self.params = [robot._base_params + m * robot._unit_params for m in (0.5, 1.5)]
        self.control = control.whole()
        self.plant = plant.whole()
        # a MuJoCo plant: its bare mj_step calls on a copy of its data
        self.mujoco = getattr(setup.plant, "mj_model", None)
        if self.mujoco is not None:
            import mujoco

            self._mj_step = mujoco.mj_step
            self.mj_data = mujoco.MjData(self.mujoco)
            self.mj_steps = int(setup.plant.steps)  # type: ignore[attr-defined]

    def _calls(self, counts: tuple[int, ...], q: Array, v: Array, a: Array, u: Array) -> None:
        model, data, j, params = self.model, self.data, self.joint, self.params
        n_rnea, n_aba, n_crba, n_coriolis, n_gravity, n_inertia = counts
        for i in range(n_inertia):
            model.inertias[j] = pin.Inertia.FromDynamicParameters(params[i & 1])
        for _ in range(n_rnea):
            pin.rnea(model, data, q, v, a)
        for _ in range(n_aba):
            pin.aba(model, data, q, v, u)
        if n_crba or n_coriolis or n_gravity:  # (one test: empty loops would cost the floor)
            for _ in range(n_crba):
                pin.crba(model, data, q)
            for _ in range(n_coriolis):
                pin.computeCoriolisMatrix(model, data, q, v)
            for _ in range(n_gravity):
                pin.computeGeneralizedGravity(model, data, q)

    def time_ns(self, q: Array, v: Array, a: Array, u: Array) -> tuple[int, int]:
        """(control, plant) ns of the bare calls at one state."""
        if self.mujoco is not None:
            data = self.mj_data
            data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, v, u
        t0 = time.perf_counter_ns()
        self._calls(self.control, q, v, a, u)
        t1 = time.perf_counter_ns()
        if self.mujoco is None:
            self._calls(self.plant, q, v, a, u)
        else:
            model, step = self.mujoco, self._mj_step
            for _ in range(self.mj_steps):
                step(model, data)
        t2 = time.perf_counter_ns()
        return t1 - t0, t2 - t1


def reference_workload(a: Array, b: Array) -> None:
    """About 40 µs of small-array numpy operations: what the step's glue is made of, with no
    Pinocchio and no branches; its p99/p50 shows how much of a p99 the machine adds."""
    for _ in range(100):
        a + b
