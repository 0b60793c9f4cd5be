"""``smc-pin calibrate CONFIG --plan --out DIR``: the excitations planned, nothing run, written
for a real robot to track.

The excitations are the ones ``smc-pin calibrate`` would run itself (the same seed, the same
draws, in the same order): ``excitation.csv`` the first fitted one, ``excitation_validation.csv``
the validation one, ``excitation_fit_<i>.csv`` the further fitted ones, each with ``t``,
``q_<joint>``, ``dq_<joint>``, ``ddq_<joint>`` at every control period over
``calibration.duration``; ``excitation.json`` their condition numbers and expressions. Tracked
by ``reference.file`` the rows are the reference exactly, so a run of the file is the run
``smc-pin calibrate`` makes of the expression; the robot's logs then go back through
``--from-log`` (the fitted ones) and ``--validate-on`` (the validation one).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from smc_pin.apps.calibration.excitation import plan_excitation
from smc_pin.apps.results import check_out_dir
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError
from smc_pin.files import write_text_atomic
from smc_pin.setup.build import build
from smc_pin.setup.loading import load_config
from smc_pin.sim.references import ExpressionReference


def excitation_names(count: int) -> list[str]:
    """The excitations in the order they are drawn (the validation one second)."""
    return ["fit", "validation", *(f"fit_{i}" for i in range(2, count + 1))]


def file_name(name: str) -> str:
    return "excitation.csv" if name == "fit" else f"excitation_{name}.csv"


def plan(
    config: Path, out: str | Path, overrides: Sequence[str] = (),
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:  # fmt: skip
    """Plan, write, and return what ``excitation.json`` holds."""
    cfg, base = load_config(config, list(overrides))
    if cfg.model.calibration:
        raise ConfigError("model.calibration: plan from the nominal model (set it to null)")
    setup = build(cfg, base)
    robot, model = setup.robot, setup.controller_model
    if not isinstance(model, RobotModel):
        raise ConfigError(
            "calibration needs a URDF model (model.dynamics: paper_closed_form is not)"
        )
    cc = cfg.calibration
    out_dir = check_out_dir(out, config)
    rng = np.random.default_rng(cc.seed)
    T = cfg.sim.control_dt
    t = T * np.arange(int(round(cc.duration / T)) + 1)
    files: dict[str, str] = {}
    doc: dict[str, Any] = {"robot": robot.name, "joint_names": robot.joint_names,
                           "control_dt": T, "duration": cc.duration, "excitations": {}}  # fmt: skip
    for name in excitation_names(cc.excitations):
        expressions, cond, _ = plan_excitation(cfg, robot, model, setup.q0, rng)
        if cond > cc.max_condition:
            raise ConfigError(
                f"calibration: the best of {cc.candidates} excitations has a condition number "
                f"of {cond:.3g} (at most calibration.max_condition = {cc.max_condition:g})"
            )
        files[file_name(name)] = _csv(t, ExpressionReference(expressions), robot.joint_names)
        doc["excitations"][name] = {"file": file_name(name), "condition_number": cond,
                                    "expressions": expressions}  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    for fname, text in files.items():
        write_text_atomic(out_dir / fname, text)
    write_text_atomic(out_dir / "excitation.json", json.dumps(doc, indent=2) + "\n")
    worst = max(e["condition_number"] for e in doc["excitations"].values())
    echo(f"planned {len(files)} excitation(s) of {cc.duration:g} s for {robot.name} (condition "
         f"number at most {worst:.3g}): {', '.join(files)}")  # fmt: skip
    echo(f"results: {out_dir}")
    return doc


def _csv(t: np.ndarray, reference: ExpressionReference, names: list[str]) -> str:
    q, dq, ddq = reference.sample(t)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["t", *(f"{p}_{j}" for p in ("q", "dq", "ddq") for j in names)])
    for k in range(t.size):
        writer.writerow([repr(float(t[k])), *map(repr, q[k].tolist()), *map(repr, dq[k].tolist()),
                         *map(repr, ddq[k].tolist())])  # fmt: skip
    return buf.getvalue()
