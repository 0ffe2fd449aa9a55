"""Time-step control between steps: the adaptive Δt, the step towards the next stop, the retry of a failed step.

A step of `solver.MixedStep` changes no state when it fails its checks, so `advance` can retry it with half the
Δt. The proposal of `TimeControl.next_dt` bounds how far a node travels (or an element deforms) in one step;
`step_towards` clips it to reach an output time or a kink of a tool's motion without a sliver of a step
(tests/test_mill_scene.py::test_step_towards_never_leaves_a_sliver, tests/test_loop.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from mpi4py import MPI

from dolfinx_pfem.errors import SimulationError

if TYPE_CHECKING:
    from dolfinx_pfem.solver import MixedStep


@dataclass
class TimeControl:
    """Adaptive time-step rule: Δt bounded by how far nodes may travel relative to their element size.

    Attributes:
        dt: initial (and, when not adaptive, fixed) time step, s.
        min_dt, max_dt: bounds, s.
        adaptive: adapt Δt to the node travel.
        travel_fraction: largest node travel per step as a fraction of the local element size.
        growth: largest factor by which Δt may grow from one step to the next.
        travel_limit: ``"speed"`` (the travel of the nodes) or ``"deformation"`` (their travel relative to the
            element's mean motion: what distorts or inverts it; a rigidly turning mill charge is then limited
            by its shear, not by the drum's rim speed over its smallest element).
    """

    dt: float
    min_dt: float
    max_dt: float
    adaptive: bool = True
    travel_fraction: float = 0.2
    growth: float = 1.25
    travel_limit: str = "speed"

    def next_dt(self, step: MixedStep, dt_accepted: float) -> float:
        """Time step for the next step after `dt_accepted` was taken."""
        if not self.adaptive:
            return self.dt
        velocity = step.nodal_velocity()[step.cell_nodes]                  # (cells, 3, 2)
        if self.travel_limit == "deformation":
            velocity = velocity - velocity.mean(axis=1, keepdims=True)
        speed = np.linalg.norm(velocity, axis=2).max(axis=1)
        local = np.min(step.cell_size() / np.maximum(speed, 1e-30), initial=np.inf)
        travel_limited = self.travel_fraction * step.comm.allreduce(local, op=MPI.MIN)
        return float(np.clip(min(travel_limited, self.growth * dt_accepted), self.min_dt, self.max_dt))


def step_towards(proposed: float, time_now: float, stop: float, min_dt: float) -> float:
    """The step to take from `time_now` towards the next `stop` (an output time, a kink of a tool's motion): the
    `proposed` one, or the rest when it fits; when the rest is less than two proposals it is halved, so no step
    falls far below the proposal (a sliver of a step would let a contact correction become a velocity spike)."""
    remaining = stop - time_now
    if remaining <= proposed * (1.0 + 1e-9):
        return max(remaining, min_dt)
    if remaining < 2.0 * proposed:
        return max(0.5 * remaining, min_dt)
    return proposed


def advance(step: MixedStep, dt: float, control: TimeControl, time_now: float,
            store_reactions: bool = False) -> float:
    """Take one step, halving Δt on failure down to `min_dt`; returns the Δt taken.

    `store_reactions` keeps the supports' reactions of the step taken (for output steps).

    Raises:
        SimulationError: when even `min_dt` fails, naming the time and the reason.
    """
    while True:
        check = step.solve(dt)
        if check.ok:
            step.commit(store_reactions)
            return dt
        if not control.adaptive or dt <= control.min_dt * (1.0 + 1e-12):
            raise SimulationError(f"step at t = {time_now:.6g} s failed with dt = {dt:.3g} s: {check.reason}; "
                                  f"no smaller step is allowed (min_dt = {control.min_dt:.3g} s)")
        dt = max(0.5 * dt, control.min_dt)
