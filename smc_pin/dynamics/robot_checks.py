"""What a robot model is beyond its dynamics: whether its bodies are physical, which joint
moves no inertia, where a payload would sit, which meshes are missing, its visual model. A
mixin of :class:`~smc_pin.dynamics.robot.RobotModel` over the Pinocchio model it binds.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from smc_pin.dynamics.inertia import inertia_problem
from smc_pin.dynamics.interface import Array
from smc_pin.errors import RobotLoadError


class RobotChecks:
    """The model's checks and visuals (what :class:`~smc_pin.dynamics.robot.RobotModel` binds:
    its Pinocchio model, its URDF, where its meshes are)."""

    model: pin.Model
    name: str
    urdf_xml: str
    _prepared_xml: str
    package_dirs: list[str]
    source_dir: Path | None
    joint_names: list[str]

    if TYPE_CHECKING:  # (the model's own)

        def _set_payload(self, m_p: float) -> None: ...

        def mass_matrix(self, q: Array, m_p: float = 0.0) -> Array: ...

    def physical_problems(self) -> list[str]:
        """Why each body of the model is not physical (negative mass, a rotational inertia about
        its COM that is not positive semi-definite or breaks the triangle inequality); empty
        when every body is. The payload is not counted (its model is checked on loading)."""
        self._set_payload(0.0)
        problems = []
        for j in range(1, self.model.njoints):
            body = self.model.inertias[j]
            where = f"the body moved by joint {self.model.names[j]!r}"
            if not np.isfinite(body.mass) or body.mass < 0:
                problems.append(f"{where}: mass {body.mass:.4g} kg")
                continue
            problem = inertia_problem(np.array(body.inertia))
            if problem:
                problems.append(f"{where}: its inertia {problem}")
        return problems

    def singular_joint(self, q: Array | None = None) -> str | None:
        """The joint that moves no inertia at ``q`` (default: neutral), when H(q) is singular."""
        H = self.mass_matrix(self.neutral() if q is None else q)
        if not np.all(np.isfinite(H)):
            return self.joint_names[int(np.argmax(~np.isfinite(H).all(axis=1)))]
        eig, vec = np.linalg.eigh(H)
        if eig[0] > 1e-12 * max(1.0, float(eig[-1])):
            return None
        return self.joint_names[int(np.argmax(np.abs(vec[:, 0])))]

    def neutral(self) -> Array:
        """The neutral configuration (all joint coordinates zero for revolute/prismatic joints)."""
        return np.array(pin.neutral(self.model))

    def suggested_payload_frame(self) -> str:
        """A frame at the end of the deepest revolute chain, gripper joints (fingers, jaws,
        usually the last joints) skipped, preferring tool-like names (tcp, tool, flange,
        end effector, hand): the payload sits where the tool is, not on a finger."""
        depth = [0] * self.model.njoints
        for j in range(1, self.model.njoints):
            depth[j] = depth[self.model.parents[j]] + 1
        joints = range(1, self.model.njoints)
        gripper = ("gripper", "finger", "jaw", "claw")
        revolute = [j for j in joints if self.model.joints[j].shortname().startswith("JointModelR")
                    and not any(w in self.model.names[j].lower() for w in gripper)]  # fmt: skip
        deepest = max(revolute or joints, key=lambda j: (depth[j], j))
        frames = [f.name for f in self.model.frames if f.parentJoint == deepest]
        for word in ("tcp", "tool", "flange", "end_effector", "eef", "ee", "hand"):
            named = [
                f
                for f in frames
                if word in f.lower() and not any(g in f.lower() for g in gripper[1:])
            ]
            if named:
                return named[-1]
        plain = [f for f in frames if not any(g in f.lower() for g in gripper[1:])]
        return (plain or frames or [self.model.names[deepest]])[-1]

    def missing_meshes(self) -> list[str]:
        """Visual mesh files the URDF names that cannot be found (``package://`` URIs resolve
        against ``package_dirs``, relative paths against the URDF's folder)."""
        root = ET.fromstring(self.urdf_xml)
        missing = []
        for visual in root.iter("visual"):
            for mesh in visual.iter("mesh"):
                name = mesh.get("filename", "")
                if not self._resolve_mesh(name):
                    missing.append(name)
        return missing

    def _resolve_mesh(self, name: str) -> Path | None:
        if name.startswith("file://"):
            name = name[len("file://") :]
        if name.startswith("package://"):
            rel = name[len("package://") :]
            candidates = [Path(d) / rel for d in self.package_dirs]
        else:
            p = Path(name)
            base = [self.source_dir] if self.source_dir is not None else []
            candidates = [p] if p.is_absolute() else [b / p for b in base]
        return next((c for c in candidates if c.is_file()), None)

    def visual_model(self) -> tuple[pin.Model, pin.GeometryModel]:
        """A kinematic model and the URDF's visual geometry, with the same joints as ``model``.

        Meshes resolve through ``package_dirs``. Raises RobotLoadError when a mesh file named by
        the URDF does not exist.
        """
        model = pin.buildModelFromXML(self._prepared_xml)  # locked joints fixed in it
        try:
            geom = pin.buildGeomFromUrdfString(
                model, self._prepared_xml, pin.GeometryType.VISUAL, package_dirs=self.package_dirs
            )
        except (RuntimeError, ValueError) as exc:
            raise RobotLoadError(
                f"robot {self.name!r}: cannot load its visual geometry ({exc}); "
                f"package dirs searched: {self.package_dirs}"
            ) from exc
        return model, geom
