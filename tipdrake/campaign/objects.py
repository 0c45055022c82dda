"""Random objects for campaigns: boxes, upright cylinders, L-shapes and blocks with a weighted
insert, drawn from one documented distribution and written as plain single-link SDFs.

The distribution (all uniform unless noted; lengths in m, in the object's frame O: origin
at the footprint's centre on the table, x along the push, z up):
- kind: box, cylinder, l_shape, insert, equally likely;
- mass: log-uniform 0.1-6 kg;
- footprint 0.06-0.16 along x and y (a cylinder's diameter 0.06-0.14), height 0.12-0.32;
- l_shape: a foot over the whole footprint, 0.25-0.5 of the height, and a column over the
  near (-x) or far (+x) 0.4-0.6 of it; each part's mass in proportion to its volume;
- insert: a dense block of 0.3-0.7 of the mass, a quarter of each dimension, anywhere
  inside the body (its centre at least its half-size from every face).

Every object is one rigid body whose mass and CoM are exact (the truth of a trial), so the
model itself is the ground truth, as for a user's SDF. Heights stop at 0.32 m so the push
(at 0.9 of the height) stays inside the arm's reach at the default placement. No Drake:
the SDF is text.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

KINDS = ("box", "cylinder", "l_shape", "insert")
MASS_RANGE = (0.1, 6.0)  # kg, log-uniform
FOOTPRINT_RANGE = (0.06, 0.16)  # m
DIAMETER_RANGE = (0.06, 0.14)  # m
HEIGHT_RANGE = (0.12, 0.32)  # m
# m: a rigid hydroelastic cylinder is meshed; its rim (the pivot) is a polygon this fine
CYLINDER_MESH_HINT = 0.003


@dataclass(frozen=True)
class Part:
    """A solid box (size x, y, z) or cylinder (radius, length) centred at `center` in O."""

    shape: str  # "box" or "cylinder"
    size: tuple[float, ...]
    center: tuple[float, float, float]
    mass: float
    collides: bool = True  # an insert is inside the body: mass only


@dataclass(frozen=True)
class CampaignObject:
    """One generated object: its parameters and the parts it is made of."""

    name: str
    kind: str
    mass: float
    size: tuple[float, float, float]  # bounding box (x, y, z)
    parts: tuple[Part, ...]

    @property
    def com(self) -> np.ndarray:
        """CoM in O (m)."""
        m = np.array([p.mass for p in self.parts])
        c = np.array([p.center for p in self.parts])
        return (m[:, None] * c).sum(axis=0) / m.sum()

    def params(self) -> dict:
        """The flat parameters a results row carries."""
        com = self.com
        return {
            "object": self.name,
            "kind": self.kind,
            "mass": self.mass,
            "size_x": self.size[0],
            "size_y": self.size[1],
            "size_z": self.size[2],
            "com_x": float(com[0]),
            "com_y": float(com[1]),
            "com_z": float(com[2]),
        }

    def to_dict(self) -> dict:
        return asdict(self)


def _uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return round(float(rng.uniform(lo, hi)), 4)


def draw_object(rng: np.random.Generator, name: str, kind: str | None = None) -> CampaignObject:
    """One object from the module's distribution (kind drawn too unless given)."""
    kind = KINDS[int(rng.integers(len(KINDS)))] if kind is None else kind
    if kind not in KINDS:
        raise ValueError(f"unknown object kind {kind!r} (one of {', '.join(KINDS)})")
    mass = round(float(math.exp(rng.uniform(*np.log(MASS_RANGE)))), 4)
    h = _uniform(rng, *HEIGHT_RANGE)
    if kind == "cylinder":
        diameter = _uniform(rng, *DIAMETER_RANGE)
        part = Part("cylinder", (diameter / 2, h), (0.0, 0.0, h / 2), mass)
        return CampaignObject(name, kind, mass, (diameter, diameter, h), (part,))
    sx, sy = _uniform(rng, *FOOTPRINT_RANGE), _uniform(rng, *FOOTPRINT_RANGE)
    if kind == "box":
        part = Part("box", (sx, sy, h), (0.0, 0.0, h / 2), mass)
        return CampaignObject(name, kind, mass, (sx, sy, h), (part,))
    if kind == "l_shape":
        foot_h = round(h * float(rng.uniform(0.25, 0.5)), 4)
        col_x = round(sx * float(rng.uniform(0.4, 0.6)), 4)
        side = 1.0 if rng.random() < 0.5 else -1.0  # the column on the far (+x) or near side
        foot_v, col_v = sx * sy * foot_h, col_x * sy * (h - foot_h)
        m_foot = mass * foot_v / (foot_v + col_v)
        foot = Part("box", (sx, sy, foot_h), (0.0, 0.0, foot_h / 2), m_foot)
        col_c = (side * (sx - col_x) / 2, 0.0, foot_h + (h - foot_h) / 2)
        column = Part("box", (col_x, sy, h - foot_h), col_c, mass - m_foot)
        return CampaignObject(name, kind, mass, (sx, sy, h), (foot, column))
    # insert: a shell (the box's volume) and a dense block inside it
    fraction = float(rng.uniform(0.3, 0.7))
    ins = (sx / 4, sy / 4, h / 4)
    room = [(s - i) / 2 for s, i in zip((sx, sy, h), ins, strict=True)]
    c = tuple(_uniform(rng, -r, r) for r in room)
    shell = Part("box", (sx, sy, h), (0.0, 0.0, h / 2), mass * (1 - fraction))
    block = Part("box", ins, (c[0], c[1], h / 2 + c[2]), mass * fraction, collides=False)
    return CampaignObject(name, kind, mass, (sx, sy, h), (shell, block))


def _part_inertia_about(part: Part, point: np.ndarray) -> np.ndarray:
    """The part's rotational inertia (3x3, kg m^2) about `point`, axes of O."""
    m = part.mass
    if part.shape == "box":
        x, y, z = part.size
        i = m / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    else:
        r, length = part.size
        side = m * (3 * r * r + length * length) / 12.0
        i = np.diag([side, side, m * r * r / 2.0])
    r = np.asarray(part.center) - point
    return i + m * (float(r @ r) * np.eye(3) - np.outer(r, r))  # parallel axis


def inertia_about_com(obj: CampaignObject) -> np.ndarray:
    com = obj.com
    return sum(_part_inertia_about(p, com) for p in obj.parts)


def _geometry(part: Part) -> str:
    if part.shape == "box":
        return f"<box><size>{' '.join(f'{s:.6g}' for s in part.size)}</size></box>"
    r, length = part.size
    return f"<cylinder><radius>{r:.6g}</radius><length>{length:.6g}</length></cylinder>"


def object_sdf(obj: CampaignObject) -> str:
    """The object as a plain single-link SDF: exact <inertial>, rigid hydroelastic collision
    shapes (the station's table and fingertip are the compliant side), a visual per part."""
    com = obj.com
    inertia = inertia_about_com(obj)
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- tipdrake campaign object ({obj.kind}): m = {obj.mass:.6g} kg, CoM in O = "
        f"({com[0]:.6g}, {com[1]:.6g}, {com[2]:.6g}) m. Generated by tipdrake.campaign. -->",
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'  <model name="{obj.name}">',
        f'    <link name="{obj.name}">',
        "      <inertial>",
        f"        <pose>{com[0]:.9g} {com[1]:.9g} {com[2]:.9g} 0 0 0</pose>",
        f"        <mass>{obj.mass:.9g}</mass>",
        f"        <inertia><ixx>{inertia[0, 0]:.9g}</ixx><iyy>{inertia[1, 1]:.9g}</iyy>"
        f"<izz>{inertia[2, 2]:.9g}</izz><ixy>{inertia[0, 1]:.9g}</ixy>"
        f"<ixz>{inertia[0, 2]:.9g}</ixz><iyz>{inertia[1, 2]:.9g}</iyz></inertia>",
        "      </inertial>",
    ]
    for k, part in enumerate(obj.parts):
        pose = f"<pose>{part.center[0]:.9g} {part.center[1]:.9g} {part.center[2]:.9g} 0 0 0</pose>"
        colour = "0.9 0.5 0.2 1" if not part.collides else "0.7 0.75 0.85 1"
        lines += [
            f'      <visual name="part{k}_visual">',
            f"        {pose}",
            f"        <geometry>{_geometry(part)}</geometry>",
            f"        <material><diffuse>{colour}</diffuse></material>",
            "      </visual>",
        ]
        if part.collides:
            lines += [
                f'      <collision name="part{k}_collision">',
                f"        {pose}",
                f"        <geometry>{_geometry(part)}</geometry>",
                "        <drake:proximity_properties>",
                "          <drake:rigid_hydroelastic/>",
                *(
                    [
                        "          <drake:mesh_resolution_hint>"
                        f"{CYLINDER_MESH_HINT}</drake:mesh_resolution_hint>"
                    ]
                    if part.shape == "cylinder"
                    else []
                ),
                "          <drake:mu_dynamic>1.0</drake:mu_dynamic>",
                "          <drake:mu_static>1.0</drake:mu_static>",
                "        </drake:proximity_properties>",
                "      </collision>",
            ]
    lines += ["    </link>", "  </model>", "</sdf>", ""]
    return "\n".join(lines)
