"""The paper's two-link arm as a URDF: the nearest rigid arm to eqs. (42)–(45).

A rigid planar arm with link masses m1, m2, centres of mass lc1, lc2 from their joints, rotational
inertias I1, I2 about the COM (axis normal to the plane) and l1 = 1 m has

    H11 = I1 + m1 lc1² + m2 l1² + J2 + 2 m2 l1 lc2 c2,   J2 = I2 + m2 lc2²
    H12 = J2 + m2 l1 lc2 c2,   H22 = J2
    C   = m2 l1 lc2 sin(q2) [[-q̇2, -q̇1-q̇2], [q̇1, 0]]
    G   = g [(m1 lc1 + m2 l1) s1 + m2 lc2 s12, m2 lc2 s12]

so the constant of H12 must equal H22, and the same m2 l1 lc2 must stand in H, C and G. The paper
prints 1.26 vs 1.12 and 1.01 (H, C) vs 1.13 (G): no rigid arm has its terms. The fit keeps exact
every coefficient that is mutually consistent (9.77, 2.02, 1.01 in H and C, 8.1, the payload
terms, F) and chooses J2 to minimise the squared relative deviations of 1.26 and 1.12. G's 1.13
becomes 1.01. The split between link mass, COM and inertia is then free (it does not change the
dynamics); the links' COMs are put at their mid-points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yourdfpy
from lxml import etree

from smc_pin.dynamics.closed_form import PAPER_COEFFICIENTS, TwoLinkCoefficients

L1 = 1.0
L2 = 1.0
DAMPING = 10.0
EFFORT = (150.0, 75.0)
#: A velocity limit for the URDF (the paper gives none); far above the reference's 1.4 rad/s.
VELOCITY_LIMIT = 10.0


@dataclass(frozen=True)
class TwoLinkParameters:
    """Inertial parameters of a rigid planar two-link arm (SI units)."""

    m1: float
    lc1: float
    i1: float
    m2: float
    lc2: float
    i2: float
    l1: float = L1
    l2: float = L2

    def validate(self) -> None:
        """Raise ValueError unless masses and rotational inertias are positive."""
        for name in ("m1", "i1", "m2", "i2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"two-link parameter {name} = {getattr(self, name)} must be > 0")


def rigid_coefficients(p: TwoLinkParameters) -> TwoLinkCoefficients:
    """The coefficients of eqs. (42)–(44) that a rigid arm with parameters ``p`` has."""
    j2 = p.i2 + p.m2 * p.lc2**2
    h = p.m2 * p.l1 * p.lc2
    return TwoLinkCoefficients(
        h11_const=p.i1 + p.m1 * p.lc1**2 + p.m2 * p.l1**2 + j2,
        h11_cos=2.0 * h,
        h12_const=j2,
        h12_cos=h,
        h22=j2,
        c=h,
        g1_s1=p.m1 * p.lc1 + p.m2 * p.l1,
        g1_s12=p.m2 * p.lc2,
        g2_s12=p.m2 * p.lc2,
    )


def fit_paper_parameters(
    paper: TwoLinkCoefficients = PAPER_COEFFICIENTS, lc1: float = 0.5, lc2: float = 0.5
) -> TwoLinkParameters:
    """The nearest physically valid rigid arm to the paper's coefficients (see module doc)."""
    h = paper.h11_cos / 2.0  # m2 l1 lc2; equals paper.h12_cos and paper.c (checked in tests)
    # J2 minimising ((J2 - a)/a)^2 + ((J2 - b)/b)^2 for a = H12 const, b = H22.
    a, b = paper.h12_const, paper.h22
    j2 = (1.0 / a + 1.0 / b) / (1.0 / a**2 + 1.0 / b**2)
    m2 = h / (L1 * lc2)
    i2 = j2 - m2 * lc2**2
    m1lc1 = paper.g1_s1 - m2 * L1
    m1 = m1lc1 / lc1
    i1 = paper.h11_const - j2 - m2 * L1**2 - m1 * lc1**2
    # Rounded to the digits the URDF file carries, so the file *is* these parameters.
    params = TwoLinkParameters(
        m1=_fmt(m1), lc1=_fmt(lc1), i1=_fmt(i1), m2=_fmt(m2), lc2=_fmt(lc2), i2=_fmt(i2)
    )
    params.validate()
    return params


@dataclass(frozen=True)
class FitRow:
    name: str
    paper: float
    urdf: float

    @property
    def deviation(self) -> float:
        return (self.urdf - self.paper) / self.paper


def fit_table(params: TwoLinkParameters | None = None) -> list[FitRow]:
    """Per coefficient: the paper's value, the URDF's, and (through FitRow) the deviation."""
    params = params or fit_paper_parameters()
    fitted = rigid_coefficients(params).as_dict()
    rows = [FitRow(k, v, fitted[k]) for k, v in PAPER_COEFFICIENTS.as_dict().items()]
    # The payload terms: a point mass at the tip of links of 1 m (paper: 2, 2, 1, 1, 1, 1, 1).
    rows += [
        FitRow("payload H11 const", 2.0, params.l1**2 + params.l2**2),
        FitRow("payload H11 cos", 2.0, 2 * params.l1 * params.l2),
        FitRow("payload H12 const", 1.0, params.l2**2),
        FitRow("payload H12 cos / C", 1.0, params.l1 * params.l2),
        FitRow("payload H22", 1.0, params.l2**2),
        FitRow("payload G s1", 1.0, params.l1),
        FitRow("payload G s12", 1.0, params.l2),
        FitRow("friction F", 10.0, DAMPING),
    ]
    return rows


def format_fit_table(rows: list[FitRow]) -> str:
    """A Markdown table of the fit."""
    lines = [
        "| coefficient | paper | URDF | deviation |",
        "|---|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r.name} | {r.paper:.4g} | {r.urdf:.6g} | {100 * r.deviation:+.2f} % |")
    return "\n".join(lines)


def _fmt(x: float) -> float:
    """Round to 12 significant digits so the written file is stable across platforms."""
    return float(f"{x:.12g}")


def _link(name: str, mass: float, lc: float, i_perp: float, length: float, rgba: list[float]):
    radius = 0.04
    i_axial = 0.5 * mass * radius**2
    return yourdfpy.Link(
        name=name,
        inertial=yourdfpy.Inertial(
            origin=_origin((0.0, 0.0, -lc)),
            mass=_fmt(mass),
            inertia=np.array(
                [[_fmt(i_perp), 0.0, 0.0], [0.0, _fmt(i_perp), 0.0], [0.0, 0.0, _fmt(i_axial)]]
            ),
        ),
        visuals=[
            yourdfpy.Visual(
                name=f"{name}_visual",
                origin=_origin((0.0, 0.0, -length / 2)),
                geometry=yourdfpy.Geometry(
                    cylinder=yourdfpy.Cylinder(radius=radius, length=length)
                ),
                material=yourdfpy.Material(name=f"{name}_color", color=yourdfpy.Color(rgba=rgba)),
            ),
            yourdfpy.Visual(
                name=f"{name}_joint_visual",
                origin=_origin((0.0, 0.0, 0.0)),
                geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=0.06)),
                material=yourdfpy.Material(
                    name="joint_color", color=yourdfpy.Color(rgba=[0.2, 0.2, 0.2, 1.0])
                ),
            ),
        ],
    )


def _origin(xyz: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


def two_link_urdf(params: TwoLinkParameters | None = None) -> str:
    """The URDF text of the paper's arm (deterministic: same parameters, same bytes).

    Vertical x–z plane, gravity along −z, both joints about +y, links hanging along −z at q = 0.
    """
    p = params or fit_paper_parameters()
    p.validate()
    links = [
        yourdfpy.Link(name="base_link"),
        _link("link1", p.m1, p.lc1, p.i1, p.l1, [0.85, 0.45, 0.1, 1.0]),
        _link("link2", p.m2, p.lc2, p.i2, p.l2, [0.1, 0.45, 0.85, 1.0]),
        yourdfpy.Link(
            name="tip",
            visuals=[
                yourdfpy.Visual(
                    name="tip_visual",
                    geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=0.03)),
                    material=yourdfpy.Material(
                        name="tip_color", color=yourdfpy.Color(rgba=[0.9, 0.9, 0.9, 1.0])
                    ),
                )
            ],
        ),
    ]
    axis = np.array([0.0, 1.0, 0.0])
    joints = [
        yourdfpy.Joint(
            name=f"joint{i + 1}",
            type="revolute",
            parent=parent,
            child=child,
            origin=_origin(offset),
            axis=axis,
            dynamics=yourdfpy.Dynamics(damping=DAMPING, friction=0.0),
            limit=yourdfpy.Limit(
                effort=EFFORT[i], velocity=VELOCITY_LIMIT, lower=-np.pi, upper=np.pi
            ),
        )
        for i, (parent, child, offset) in enumerate(
            [("base_link", "link1", (0.0, 0.0, 0.0)), ("link1", "link2", (0.0, 0.0, -p.l1))]
        )
    ]
    joints.append(
        yourdfpy.Joint(
            name="tip_joint",
            type="fixed",
            parent="link2",
            child="tip",
            origin=_origin((0.0, 0.0, -p.l2)),
        )
    )
    robot = yourdfpy.Robot(name="two_link", links=links, joints=joints)
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    xml = etree.tostring(urdf.write_xml(), pretty_print=True, encoding="unicode")
    header = (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        "<!-- Generated by `smc-pin urdf two-link`: the nearest rigid arm to eqs. (42)-(45)\n"
        "     of the paper (see smc_pin/dynamics/two_link.py). Do not edit; regenerate. -->\n"
    )
    return header + xml
