"""Environments with contact for the UR5: a wall, a square hole of set clearance, a beam.

All contact parameters are stated here (and in the README) and used by every geom these
functions emit:

- ``solref = (0.004, 1.0)``: contact time constant 4 ms (eight physics steps, the
  smallest MuJoCo recommends being at least twice the timestep), critical damping.
- ``solimp = (0.95, 0.99, 0.0005)``: impedance rising from 0.95 to 0.99 over 0.5 mm of
  penetration, so a resting contact penetrates well below 0.1 mm.
- ``friction = (0.3, 0.005, 0.0001)`` (steel on steel, lubricated), ``condim = 3``, elliptic
  cones (:mod:`._ur5`), ``margin = 0``.
- Geom classes: environment geoms have ``contype=1 conaffinity=2``, tool geoms
  ``contype=2 conaffinity=1`` and workpieces ``contype=3 conaffinity=3``, so the tool
  and workpieces touch the environment and each other, environment geoms never collide
  with each other, and the robot's links collide with nothing.

The hole is square (four boxes around a square opening, side = peg side + 2 clearance):
box-box contacts are exact in MuJoCo, where a cylinder in a polygonal ring would add a
faceting error of its own.
"""

from __future__ import annotations

import math

__all__ = ["CONTACT", "ENV_CLASS", "TOOL_CLASS", "PAYLOAD_CLASS", "wall_mjcf", "peg_hole_mjcf",
           "box_mjcf"]

CONTACT = {
    "solref": (0.004, 1.0),
    "solimp": (0.95, 0.99, 0.0005),
    "friction": (0.3, 0.005, 0.0001),
    "condim": 3,
    "margin": 0.0,
}
ENV_CLASS = 'contype="1" conaffinity="2"'
TOOL_CLASS = 'contype="2" conaffinity="1"'
PAYLOAD_CLASS = 'contype="3" conaffinity="3"'


def _contact_attrs() -> str:
    c = CONTACT
    return (f'solref="{c["solref"][0]} {c["solref"][1]}" '
            f'solimp="{" ".join(str(v) for v in c["solimp"])}" '
            f'friction="{" ".join(str(v) for v in c["friction"])}" condim="{c["condim"]}" '
            f'margin="{c["margin"]}"')


def box_mjcf(name: str, pos, half, *, rgba="0.5 0.5 0.5 1", tool: bool = False,
             payload: bool = False) -> str:
    """One box geom (half-sizes `half`, m) with the stated contact parameters.

    `tool`: a tool geom; `payload`: a workpiece, which collides with the tool and the
    environment.
    """
    cls = PAYLOAD_CLASS if payload else TOOL_CLASS if tool else ENV_CLASS
    p = " ".join(f"{v:.17g}" for v in pos)
    h = " ".join(f"{v:.17g}" for v in half)
    return (f'<geom name="{name}" type="box" pos="{p}" size="{h}" rgba="{rgba}" {cls} '
            f'{_contact_attrs()}/>')


def wall_mjcf(x: float, *, y: float = 0.0, z: float = 0.3, thickness: float = 0.02,
              name: str = "wall") -> str:
    """A wall whose surface is the plane world-x = `x`, facing -x (the robot's side).

    The wall is one environment box geom (model.md §4) with the contact
    parameters of :data:`CONTACT`, 0.8 m by 0.8 m in y and z.

    **Arguments:**

    - `x`: world x of the wall's contact surface (m).
    - `y`, `z`: world y and z of the wall's centre (m); default 0 and 0.3 m.
    - `thickness`: half-thickness of the box along x (m); the box spans
      ``x .. x + 2 thickness``.
    - `name`: MJCF name of the geom.

    **Returns:** the MJCF ``<geom>`` text, for ``worldbody_extra`` of :func:`ur5_mjcf`.
    """
    return box_mjcf(name, (x + thickness, y, z), (thickness, 0.4, 0.4),
                    rgba="0.7 0.7 0.75 0.6")


def peg_hole_mjcf(center, *, peg_half: float, clearance: float, depth: float = 0.03,
                  outer: float = 0.06, name: str = "hole", chamfer: float = 0.0) -> str:
    """A square through-hole for a square peg of half-side `peg_half` (m).

    The opening has half-side ``peg_half + clearance``: `clearance` is the gap on each
    side (the radial clearance). `center` is the centre of the hole's top face; the
    hole's axis is world z and its four walls are `depth` tall.

    **Arguments:**

    - `center`: ``(x, y, z)`` of the centre of the hole's top face, world frame (m).
    - `peg_half`: half-side of the square peg (m).
    - `clearance`: gap between peg and wall on each side (m).
    - `depth`: height of the walls (m); default 30 mm.
    - `outer`: half-side of the square block the hole is cut from (m); must exceed
      ``peg_half + clearance``.
    - `name`: prefix of the four wall geoms' names (``{name}_xp``, ``_xm``, ``_yp``,
      ``_ym``).
    - `chamfer`: width (m) of a 45 degree chamfer on the opening's top edge (what guides
      a peg whose position error exceeds the clearance); 0 (default) gives sharp edges.
      Each wall is then lowered by `chamfer` over its inner `chamfer` and a box rotated by
      45 degrees carries the bevel (``{name}_xp_ch``, ...); the opening at the top is
      widened by `chamfer` on each side, below it the clearance is unchanged.

    **Returns:** the MJCF text of the four environment box geoms (contact parameters
    :data:`CONTACT`), for ``worldbody_extra`` of :func:`ur5_mjcf`.
    """
    cx, cy, top = center
    h = peg_half + clearance
    w = (outer - h) / 2.0           # half-width of each wall
    zc = top - depth / 2.0
    c = float(chamfer)
    if not 0.0 <= c < min(depth, outer - h):
        raise ValueError(f"chamfer {c} must be in [0, min(depth, outer - half-opening))")
    if c == 0.0:
        parts = [
            box_mjcf(f"{name}_xp", (cx + h + w, cy, zc), (w, outer, depth / 2)),
            box_mjcf(f"{name}_xm", (cx - h - w, cy, zc), (w, outer, depth / 2)),
            box_mjcf(f"{name}_yp", (cx, cy + h + w, zc), (h, w, depth / 2)),
            box_mjcf(f"{name}_ym", (cx, cy - h - w, zc), (h, w, depth / 2)),
        ]
        return "".join(parts)
    parts = []
    # Per wall, in its own (n, t) axes: n from the opening into the wall, t along it.
    # A: the full wall lowered by c; B: its outer part (beyond h + c) up to the top;
    # R: the bevel, a box rotated 45 deg whose face spans (h, top - c) .. (h + c, top).
    half_len = c / math.sqrt(2.0)
    thick = c / (2.0 * math.sqrt(2.0))   # fills the triangle under the bevel
    for suffix, n_axis, sign, span in (("xp", 0, 1, outer), ("xm", 0, -1, outer),
                                       ("yp", 1, 1, h), ("ym", 1, -1, h)):
        def at(nv, tv, zv, n_axis=n_axis, sign=sign):
            p = [cx, cy, zv]
            p[n_axis] += sign * nv
            p[1 - n_axis] += tv
            return tuple(p)

        def half(hn, ht, hz, n_axis=n_axis):
            return (hn, ht, hz) if n_axis == 0 else (ht, hn, hz)

        za = top - c
        parts.append(box_mjcf(f"{name}_{suffix}", at(h + w, 0.0, (za + top - depth) / 2),
                              half(w, span, (depth - c) / 2)))
        wb = (outer - h - c) / 2
        parts.append(box_mjcf(f"{name}_{suffix}_top", at(h + c + wb, 0.0, top - c / 2),
                              half(wb, span, c / 2)))
        # Face centre (h + c/2, top - c/2); the box centre lies `thick` into the material.
        mid = (h + c / 2 + thick / math.sqrt(2.0), top - c / 2 - thick / math.sqrt(2.0))
        # Rotation about the wall's t axis tilting its local z onto the bevel's normal.
        ang = -sign * math.pi / 4 if n_axis == 0 else sign * math.pi / 4
        ax = (0.0, 1.0, 0.0) if n_axis == 0 else (1.0, 0.0, 0.0)
        q = (math.cos(ang / 2), *(math.sin(ang / 2) * a for a in ax))
        geom = box_mjcf(f"{name}_{suffix}_ch", at(mid[0], 0.0, mid[1]),
                        (half_len, span, thick) if n_axis == 0 else (span, half_len, thick))
        parts.append(geom.replace("/>", f' quat="{" ".join(f"{v:.17g}" for v in q)}"/>', 1))
    return "".join(parts)
