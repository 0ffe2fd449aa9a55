"""The scenes' tool sets: the silo's wall, floor and gate, the mill's drum."""

from __future__ import annotations

from dolfinx_pfem.tools.drum import Drum
from dolfinx_pfem.tools.motion import Ramp
from dolfinx_pfem.tools.shapes import CylinderWall, SiloBottom
from dolfinx_pfem.tools.toolset import ToolSet


def silo_tools(diameter: float, outlet_diameter: float, outlet_edge_radius: float = 0.0,
               outlet_open_time: float = 0.0, wall_friction: float = 0.0, *, mirrored: bool = False,
               thickness: float | None = None) -> ToolSet:
    """The silo's tools ``[wall, floor, gate]`` (names ``"wall"``, ``"floor"``, ``"gate"``), all with
    ``wall_friction``; axisymmetric (r, z) section or, ``mirrored=True``, a full plane-strain section with walls at
    ``x = ±R`` (the floor and gate are symmetric about x = 0 either way). The wall and the floor are a corner pair
    (:class:`ToolSet`)."""
    bottom = SiloBottom(0.5 * outlet_diameter, outlet_edge_radius, outlet_open_time, thickness=thickness,
                        friction=wall_friction)
    return ToolSet([CylinderWall(0.5 * diameter, mirrored=mirrored, friction=wall_friction), *bottom.parts],
                   corners=[("wall", "floor")])


def mill_tools(diameter: float, lifters: int, lifter_diameter: float, speed: float, ramp_time: float = 0.0,
               wall_friction: float = 0.0, *, centre=(0.0, 0.0), phase: float = 0.0,
               shape: str = "linear", fillet: float = 0.0) -> ToolSet:
    """The mill's drum (name ``"drum"``) as a one-tool set; ``speed`` is the target ω (rad/s, counter-clockwise
    positive; the charge is then lifted on the +x side), reached from rest over ``ramp_time`` (:class:`Ramp`);
    ``fillet``: radius of the arcs rounding the lifter–shell corners (m, see :class:`Drum`).
    Rods are added by the scene as :class:`Disk` tools."""
    drum = Drum(0.5 * diameter, lifters, lifter_diameter, Ramp(speed, ramp_time, shape), centre=centre,
                phase=phase, friction=wall_friction, fillet=fillet)
    return ToolSet([drum])
