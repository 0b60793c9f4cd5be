"""What ``smc-pin calibrate`` writes: calibration.yaml, the calibrated URDF, the summary and the
validation figure, each whole or not at all."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from lxml import etree

from smc_pin.apps.calibration.data import REST_WINDOW
from smc_pin.dynamics.interface import Array
from smc_pin.dynamics.parameters import Fit, Layout, armature_of, offset_of
from smc_pin.dynamics.physical import com_inertia
from smc_pin.dynamics.robot import RobotModel
from smc_pin.files import write_atomic, write_text_atomic
from smc_pin.setup.schema import Config


def format_calibration(summary: dict[str, Any]) -> str:
    names = summary["joint_names"]
    width = max(12, *(len(n) for n in names))
    rows = [
        ("residual_rms_nominal (N·m)", "residual_rms_nominal"),
        ("residual_rms_calibrated", "residual_rms_calibrated"),
        ("validation_rms_nominal", "validation_residual_rms_nominal"),
        ("validation_rms_calibrated", "validation_residual_rms_calibrated"),
        ("validation_rms_plant", "validation_residual_rms_plant"),
        ("share_fitted", "share_fitted"),
    ]
    lines = [
        f"{'calibration of ' + summary['robot']:30s}" + "".join(f"{n:>{width + 2}s}" for n in names)
    ]
    for label, key in rows:
        if key in summary:
            lines.append(f"{label:30s}" + "".join(f"{v:>{width + 2}.4g}" for v in summary[key]))
    lines.append(f"{'base parameters':30s}{summary['n_base_parameters']}  (condition number "
                 f"{summary['condition_number']:.3g})")  # fmt: skip
    lines.append(f"{'physically consistent':30s}{summary['physically_consistent']}")
    if summary.get("share_outliers"):
        lines.append(f"{'outliers left out':30s}{100 * summary['share_outliers']:.1f}% of the "
                     "samples")  # fmt: skip
    return "\n".join(lines)


# -- files -----------------------------------------------------------------------------------------
def _bodies(params: Array, lay: Layout) -> list[dict[str, Any]]:
    out = []
    for b, joint in enumerate(lay.bodies):
        p = params[10 * b : 10 * b + 10]
        m, I_c = com_inertia(p)
        c = (p[1:4] / m) if m > 0 else np.zeros(3)
        out.append({"joint": joint, "mass": m, "com": c.tolist(),
                    "inertia": [[float(x) for x in row] for row in I_c]})  # fmt: skip
    return out


# longer than ~60 lines: each written file beside the values it holds
def write_calibration(
    out_dir: Path, cfg: Config, robot: RobotModel, model: RobotModel, result: Fit, lay: Layout,
    summary: dict[str, Any], plans: dict[str, tuple[list[str], float]],
) -> list[Path]:  # fmt: skip
    p = result.parameters
    arm, offset = armature_of(p, lay), offset_of(p, lay)
    viscous, coulomb = p[lay.index("viscous")], p[lay.index("coulomb")]
    joints = [
        {"name": j, "viscous": float(viscous[i]), "coulomb": float(coulomb[i]),
         "armature": float(arm[i]) if arm is not None else 0.0,
         **({"offset": float(offset[i])} if offset is not None else {})}
        for i, j in enumerate(robot.joint_names)
    ]  # fmt: skip
    doc = {
        "robot": robot.name,
        "computed_from": summary["source"],
        "nominal": {"model.error": cfg.model.error, "model.seed": cfg.model.seed},
        "payload_mass_during_calibration": cfg.calibration.payload_mass,
        "settings": cfg.calibration.model_dump(),  # the calibration section, resolved
        "bodies": _bodies(p, lay),
        "joints": joints,
        # each motor's motion reduced to its joint (its friction and armature act through it)
        **({"motor_coupling": lay.coupling.tolist()} if lay.coupling is not None else {}),
        "base_parameters": {
            "count": result.rank,
            "values": result.base.tolist(),
            "std": result.base_std.tolist(),
            "basis_rows_over": lay.names(),
        },
        "excitation": {k: v[0] for k, v in plans.items()},
    }
    files = [
        write_text_atomic(out_dir / "calibration.yaml", yaml.safe_dump(doc, sort_keys=False)),
        write_text_atomic(out_dir / "calibrated.urdf", calibrated_urdf(robot, p, lay)),
        write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n"),
    ]
    report = [
        f"# Calibration of {robot.name}",
        "",
        f"From {summary['source']}; {result.rank} base parameters, condition number "
        f"{result.condition_number:.3g}; physically consistent: "
        f"{summary['physically_consistent']}.",
    ]
    n = len(robot.joint_names)
    per_joint = [k for k, v in summary.items() if isinstance(v, list) and len(v) == n]
    keys = [k for prefix in ("residual", "validation", "share_fitted") for k in per_joint
            if k.startswith(prefix)]  # fmt: skip
    report += ["", "| joint | " + " | ".join(k.replace("_", " ") for k in keys) + " |"]
    report.append("|---|" + "---|" * len(keys))
    for i, j in enumerate(robot.joint_names):
        report.append(f"| {j} | " + " | ".join(f"{summary[k][i]:.4g}" for k in keys) + " |")
    report += [
        "",
        "Torque residuals in N·m rms; *validation*: a second excitation not used for fitting; "
        "*plant*: the plant's own parameters on it (the noise floor); over the equations "
        "fitted: *share fitted* of each joint's (the rest within "
        f"{REST_WINDOW / summary['filter_hz']:.3g} s of moving slower than "
        f"{summary['min_velocity']:g} rad/s"
        + (
            f", or of a sample whose residual exceeds {summary['outlier_threshold']:g} times "
            f"its joint's rms: {100 * summary['share_outliers']:.1f}% of the samples)."
            if summary["outlier_threshold"] is not None
            else ")."
        ),
        "",
        *(f"Warning: {w}\n" for w in summary.get("warnings", [])),
    ]
    files.append(write_text_atomic(out_dir / "report.md", "\n".join(report)))
    return files


def calibrated_urdf(robot: RobotModel, params: Array, lay: Layout) -> str:
    """The nominal URDF with each moving joint's child link carrying its fitted body (links
    whose inertia Pinocchio merged into it, by fixed or locked joints, lose theirs) and each
    joint's ``<dynamics damping friction>`` the fitted friction."""

    root = etree.fromstring(robot.urdf_xml.encode("utf-8"))
    joints = {j.get("name"): j for j in root.iter("joint") if j.getparent() is root}
    children: dict[str, list[Any]] = {}
    for j in joints.values():
        children.setdefault(j.find("parent").get("link"), []).append(j)
    links = {link.get("name"): link for link in root.iter("link")}
    moving = set(lay.joints)
    viscous, coulomb = params[lay.index("viscous")], params[lay.index("coulomb")]
    for body in _bodies(params, lay):
        joint = joints[body["joint"]]
        child = joint.find("child").get("link")
        merged, todo = [], [child]
        while todo:  # the links rigidly attached to this body
            name = todo.pop()
            merged.append(name)
            todo += [j.find("child").get("link") for j in children.get(name, [])
                     if j.get("name") not in moving]  # fmt: skip
        for name in merged:
            for inertial in links[name].findall("inertial"):
                links[name].remove(inertial)
        inertial = etree.SubElement(links[child], "inertial")
        etree.SubElement(inertial, "origin", xyz=" ".join(f"{x:.12g}" for x in body["com"]),
                         rpy="0 0 0")  # fmt: skip
        etree.SubElement(inertial, "mass", value=f"{body['mass']:.12g}")
        I = body["inertia"]
        etree.SubElement(inertial, "inertia", ixx=f"{I[0][0]:.12g}", ixy=f"{I[0][1]:.12g}",
                         ixz=f"{I[0][2]:.12g}", iyy=f"{I[1][1]:.12g}", iyz=f"{I[1][2]:.12g}",
                         izz=f"{I[2][2]:.12g}")  # fmt: skip
        links[child].insert(0, inertial)
        i = lay.joints.index(body["joint"])
        dyn = joint.find("dynamics")
        if dyn is None:
            dyn = etree.SubElement(joint, "dynamics")
        dyn.set("damping", f"{viscous[i]:.12g}")
        dyn.set("friction", f"{coulomb[i]:.12g}")
    comment = etree.Comment(" calibrated by smc-pin calibrate: inertials and <dynamics> fitted ")
    root.insert(0, comment)
    return etree.tostring(root, encoding="unicode", pretty_print=True)


def validation_figure(out_dir: Path, robot: RobotModel, Y: Array, tau: Array,
                       nominal: Array, params: Array) -> Path:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    n = robot.nv
    measured = tau.reshape(-1, n)
    fig = Figure(figsize=(10, 2.0 * n))
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    k = np.arange(len(measured))
    for j, ax in enumerate(axes):
        ax.plot(k, measured[:, j], "k", lw=1.0, label="measured")
        ax.plot(k, (Y @ nominal).reshape(-1, n)[:, j], "C3", lw=0.8, label="nominal model")
        ax.plot(k, (Y @ params).reshape(-1, n)[:, j], "C0", lw=0.8, ls="--", label="calibrated")
        ax.set_ylabel(f"{robot.joint_names[j]} (N·m)", fontsize=8)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("validation sample")
    fig.suptitle(f"{robot.name}: torque on the validation data (not fitted)")
    return write_atomic(
        out_dir / "validation.png", lambda fh: fig.savefig(fh, format="png", dpi=90)
    )
