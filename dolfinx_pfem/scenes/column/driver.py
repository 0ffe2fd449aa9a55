"""Granular column collapse on a rough floor: runout, final height, and the floor's loads.

A column 0 ≤ x ≤ width, 0 ≤ y ≤ height, stress-free at t = 0, collapses under gravity and spreads
along the floor in +x. Plane strain by default (a half column against a smooth back wall, the
geometry of the quasi-2D experiments released by a gate), or axisymmetric (a cylinder of radius
`width` about the axis x = r = 0). The supports:

- the back wall (plane strain) or the axis (axisymmetric) at x = 0: u_x = 0 on the AXIS marker,
  a Dirichlet slip support, which is exact for a frictionless wall and is the symmetry condition
  on the axis;
- the floor y = 0: a rigid `tools.Plane` in frictional Nitsche contact with the whole material
  boundary, Coulomb coefficient `[column] floor_friction`; NOT a Dirichlet floor, so the base
  slides where the shear traction reaches μ times the contact pressure, and material that flows
  over the floor (the toe, the front) touches it through the same contact.

PFEM: the mesh follows the material (updated Lagrangian) and is rebuilt by `pfem.PfemDomain` every
`[mesh] remesh_every` steps or when the element quality falls below `[mesh] min_quality`, to the
uniform target size `[mesh] size`; the contact status survives the remesh with the particles.

The run stops at `[time] end`, or earlier once the deposit is at rest: the kinetic energy at the
output times has stayed below `REST_FRACTION` of its peak for `rest_window(case)` of simulated time
(max(3 output intervals, sqrt(height / g)), the collapse's own time scale). `summary.json` says which.

Outputs in the run directory: `summary.json` (runout L∞ = the largest x of the material at the end,
(L∞ − L0)/L0 with L0 = width, the final height = the largest y, the volume ledger, the floor's and
the wall's loads, counts and timings), `timeseries.csv` (one row per output time), `outlines.csv`
(the material boundary as segments at every output time), the VTK series `fields.pvd` and
`pressure.pvd` (one `.vtu`/`.pvtu` per output time in `fields/`, each with its own mesh, so remeshing is no
problem for ParaView; the first is the column as placed at t = 0), and the figures
`deposit_profiles.png`, `runout.png`, `deposit_pressure.png`.

Loads (N per metre of depth in plane strain, full ring in axisymmetry), from the step's consistent
nodal forces at the output steps: `floor_normal_force_n` is what the material presses onto the floor
(the weight ρ g V at rest), `floor_tangential_force_n` the friction it drags the floor with along +x,
and `wall_force_n` the back wall's reaction on the material along +x (its thrust). In plane strain,
horizontal equilibrium at rest makes the last two equal; in axisymmetry the floor's is a sum of
radial forces that the hoop stress balances, so the two are unrelated.

Measured with `dolfinx_pfem/cases/column.toml` (0.2 m × 0.2 m sand, b1 = 0.75, μ = 0.5, h = L0/20, Impl-Ex, max_dt
1e-3 s): at rest at t = 0.84 s after 842 steps and 168 remeshes, 16 s serially; (L∞ − L0)/L0 = 1.445,
H∞/H0 = 0.88, floor normal force = weight to 1e-8, floor friction = wall thrust (107 N/m) to 1e-6. Before the
steps towards the output times were halved instead of ending in a sliver (`scenes.loop`), which changed only the
first steps of the ramp-up from Δt = 5e-4 s, it was 1.457 (1.461 with outputs every 0.025 s, now 1.437): the
runout's spread under a change of the first steps is ~1 %. Measured with the sliver steps: the implicit scheme
1.451, 1.474 at h = L0/30, volume −0.25 % (the material term of the ledger; the remeshes add 2e-15), the same
numbers to 1e-13 under `mpirun -n 2`.

Empirical runout for comparison (in the summary, `analytic.collapse_runout`): quasi-2D collapses (Lube et al. 2005, Lajeunesse
et al. 2005) give (L∞ − L0)/L0 ≈ 1.2 a … 1.6 a for an aspect ratio a = H0/L0 below ~1.8;
axisymmetric ones (Lube et al. 2004, Lajeunesse et al. 2004) ΔR/R0 ≈ 1.24 a for a < 1.7. These are
laws for real grains on a rough bed; the continuum's runout depends on b1 and μ, and is reported,
not tuned.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from dolfinx import cpp as dcpp
from mpi4py import MPI

from dolfinx_pfem.analytic import collapse_runout
from dolfinx_pfem.config import Case
from dolfinx_pfem.errors import ConfigError, SimulationError
from dolfinx_pfem.io import write_summary
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.pfem import PfemDomain, RemeshSettings
from dolfinx_pfem.scenes.common import step_builder
from dolfinx_pfem.scenes.loop import Scene, TimeLoop, time_control
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.tools import Plane, ToolSet

TIMESERIES_COLUMNS = ["time_s", "dt_s", "nodes", "kinetic_energy_j", "max_velocity_m_s", "front_m", "height_m",
                      "floor_normal_force_n", "floor_tangential_force_n", "wall_force_n", "weight_n", "volume_m3"]
OUTLINE_COLUMNS = ["time_s", "x0_m", "y0_m", "x1_m", "y1_m"]

#: the deposit is at rest when its kinetic energy stays below this fraction of the run's peak ...
REST_FRACTION = 1e-4
#: ... for at least max(REST_OUTPUTS output intervals, sqrt(height / g)) of simulated time
REST_OUTPUTS = 3
#: the column must be at least this many elements wide and high
MIN_ELEMENTS_ACROSS = 4


def rest_window(case: Case) -> float:
    """Simulated time (s) the kinetic energy must stay below `REST_FRACTION` of its peak to call it rest."""
    return max(REST_OUTPUTS * case.output.every, math.sqrt(case.column.height / case.gravity))


def validate(case: Case) -> None:
    """Values the scene cannot honour (ConfigError naming the key and the value)."""
    col = case.column
    smaller = min(col.width, col.height)
    if case.mesh.size > smaller / MIN_ELEMENTS_ACROSS:
        which = "width" if col.width <= col.height else "height"
        raise ConfigError(f"[mesh] size = {case.mesh.size:g} m must be at most 1/{MIN_ELEMENTS_ACROSS} of "
                          f"[column] {which} = {smaller:g} m (at least {MIN_ELEMENTS_ACROSS} elements across "
                          "the column)")


def not_modelled(case: Case) -> list[str]:
    """What of the case this scene ignores or idealises, in words for the summary and the console."""
    notes = [("the back wall is frictionless (slip support u_x = 0 at x = 0)" if case.model == "plane_strain"
              else "x = 0 is the symmetry axis (u_r = 0)")]
    if case.mesh.fine_size < case.mesh.size:
        notes.append(f"[mesh] fine_size = {case.mesh.fine_size:g} m is not used: the column is meshed and "
                     f"remeshed at the uniform [mesh] size = {case.mesh.size:g} m")
    if case.output.marker_heights:
        notes.append("[output] marker_heights is a silo key and is not used by the column scene")
    return notes


def floor_tools(friction: float) -> ToolSet:
    """The rough floor y = 0 as a rigid plane (free region y > 0)."""
    return ToolSet([Plane((0.0, 0.0), (0.0, 1.0), name="floor", friction=friction)])


def run(case: Case, outdir: Path, checkpoint: dict | None = None) -> dict:
    """Simulate the collapse and write the run directory; returns the summary.

    With `checkpoint` (rank 0's payload, `scenes.resume`), continue from it instead of starting.
    """
    comm = MPI.COMM_WORLD
    validate(case)
    outdir = Path(outdir)
    if comm.rank == 0:
        outdir.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    loop = TimeLoop(case, outdir, case.time.end, time_control(case), checkpoint=checkpoint)
    notes = not_modelled(case)
    if comm.rank == 0:
        for note in notes:
            print(f"note: {note}")

    tools = floor_tools(case.column.floor_friction)
    build_step = step_builder(case, [DirichletCondition(initial.AXIS, 0)], tools)
    settings = RemeshSettings.from_case(case.mesh, target_size=case.mesh.size)
    axisymmetric = case.model == "axisymmetric"
    if loop.resumed:
        domain = loop.resumed_domain(build_step, settings, axisymmetric=axisymmetric)
    else:
        particles = initial.column(case.column.width, case.column.height, case.mesh.size, comm=comm)
        domain = PfemDomain(comm, particles, build_step, settings, axisymmetric=axisymmetric)
    scene = Collapse(case, domain, loop)
    failure = None
    try:
        stopped_because = loop.run(domain, scene) or f"end time [time] end = {case.time.end:g} s reached"
    except SimulationError as exc:
        failure = exc
        stopped_because = f"failed: {exc}"

    summary = collapse_summary(case, domain, scene.history, loop.t, loop.steps, scene.initial_nodes, scene.rest,
                               stopped_because)
    summary["not_modelled"] = notes
    summary["wall_time_s"] = loop.wall_time()
    summary["resumed_from_s"] = loop.resumed_from
    summary["ranks"] = comm.size
    summary["timings"] = {"step": domain.step_timings(), "remesh": domain.remesh_timings()}
    summary["figures"] = []
    if case.output.figures and scene.history:
        from dolfinx_pfem.scenes.column import figures   # matplotlib, only when drawing

        summary["figures"] = figures.draw(outdir, case, domain, scene.history, scene.outlines, summary)
    write_summary(comm, outdir / "summary.json", summary)
    domain.step.destroy()
    if failure is not None:
        raise failure
    loop.finish()
    return summary


class Collapse(Scene):
    """The column's outputs at every output time: the time series, the outline and the fields; the run stops once
    the deposit is at rest (`at_rest`) before the end."""

    headline = "(L-L0)/L0"

    def __init__(self, case: Case, domain: PfemDomain, loop: TimeLoop):
        self.case, self.domain, self.loop, self.comm = case, domain, loop, domain.comm
        self.window = rest_window(case)
        self.fields = loop.field_writer()
        self.series = loop.table("timeseries.csv", TIMESERIES_COLUMNS)
        self.outline_table = loop.table("outlines.csv", OUTLINE_COLUMNS)
        self.reason = None
        saved = loop.scene
        if saved is not None:
            self.history, self.rest, self.initial_nodes = saved["history"], saved["rest"], saved["initial_nodes"]
            self.outlines = saved["outlines"] if self.comm.rank == 0 else []
            return
        self.initial_nodes = domain.step.node_count()
        self.history: list[dict] = []
        self.outlines = [(0.0, _outline(domain))]          # rank 0: (t, segments (m, 2, 2)); None elsewhere
        if self.fields:
            self.fields.write(domain.step, 0.0)            # the column as placed
        self.rest = {"peak": 0.0, "peak_time": 0.0, "below_since": None}

    def record(self, t: float, dt: float) -> None:
        step, comm = self.domain.step, self.comm
        owned = step.msh.geometry.index_map().size_local
        floor = step.contact.tool_loads(step.contact_forces, owned, step.time)[0]
        x = step.msh.geometry.x
        volume = step.volume()
        row = {"time_s": t, "dt_s": dt, "nodes": step.node_count(), "kinetic_energy_j": step.kinetic_energy(),
               "max_velocity_m_s": step.max_speed(),
               "front_m": comm.allreduce(float(x[:, 0].max(initial=-np.inf)), op=MPI.MAX),
               "height_m": comm.allreduce(float(x[:, 1].max(initial=-np.inf)), op=MPI.MAX),
               "floor_normal_force_n": -float(floor["force_n"][1]),
               "floor_tangential_force_n": float(floor["force_n"][0]),
               "wall_force_n": step.support_force([initial.AXIS], 0),
               "weight_n": self.case.material.density * self.case.gravity * volume, "volume_m3": volume}
        self.series.write(row)
        self.history.append(row)
        segments = _outline(self.domain)
        if comm.rank == 0:
            self.outline_table.write_many([{"time_s": t, "x0_m": s[0, 0], "y0_m": s[0, 1], "x1_m": s[1, 0],
                                            "y1_m": s[1, 1]} for s in segments])
            self.outlines.append((t, segments))
        if self.fields:
            self.fields.write(step, t)
        if self.at_rest(row) and not self.loop.at_end(t):
            rest = self.rest
            self.reason = (f"at rest: kinetic energy below {REST_FRACTION:g} of its peak ({rest['peak']:.3g} J at "
                           f"t = {rest['peak_time']:.3g} s) since t = {rest['below_since']:.3g} s (rest window "
                           f"{self.window:.3g} s)")

    def at_rest(self, row: dict) -> bool:
        """Has the kinetic energy stayed below `REST_FRACTION` of its peak for the rest window, up to `row`?"""
        rest, energy, t = self.rest, row["kinetic_energy_j"], row["time_s"]
        if energy > rest["peak"]:
            rest["peak"], rest["peak_time"] = energy, t
        if rest["peak"] > 0.0 and energy < REST_FRACTION * rest["peak"]:
            if rest["below_since"] is None:
                rest["below_since"] = t
            return t - rest["below_since"] >= self.window * (1.0 - 1e-9)
        rest["below_since"] = None
        return False

    def stop_reason(self) -> str | None:
        return self.reason

    def headline_value(self) -> float:
        width = self.case.column.width
        return (self.history[-1]["front_m"] - width) / width if self.history else 0.0

    def state(self) -> dict:
        """The records and outlines so far and the rest test's state."""
        return {"history": self.history, "outlines": self.outlines, "rest": self.rest,
                "initial_nodes": self.initial_nodes}


# ------------------------------------------------------------------------------------------------ diagnostics
def _outline(domain: PfemDomain):
    """The material boundary at the current positions as segments (m, 2, 2) on rank 0 (None elsewhere).

    The boundary facets are the tagged ones of the mesh's bundle (every boundary edge of a particle mesh
    carries a marker); the topology is fixed between remeshes, so the current geometry gives the outline.
    Facets seen by two ranks (ghosts) are dropped on rank 0.
    """
    msh, tags = domain.step.msh, domain.bundle.facet_tags
    facets = np.asarray(tags.indices, dtype=np.int32)
    nodes = dcpp.mesh.entities_to_geometry(msh._mesh, 1, facets, False).reshape(-1, 2)
    segments = msh.geometry.x[nodes][:, :, :2]
    parts = msh.comm.gather(segments, root=0)
    if msh.comm.rank != 0:
        return None
    segments = np.concatenate(parts) if parts else np.empty((0, 2, 2))
    # one copy of each segment: order its ends, then unique on the rounded coordinates
    flip = (segments[:, 0, 0] > segments[:, 1, 0]) | ((segments[:, 0, 0] == segments[:, 1, 0]) &
                                                      (segments[:, 0, 1] > segments[:, 1, 1]))
    segments[flip] = segments[flip][:, ::-1]
    _, keep = np.unique(np.round(segments.reshape(-1, 4), 12), axis=0, return_index=True)
    return segments[np.sort(keep)]


def collapse_summary(case, domain, history, t, steps, initial_nodes, state, stopped_because) -> dict:
    """Scalar results of the collapse (collective)."""
    comm = domain.comm
    step = domain.step
    col = case.column
    x = step.msh.geometry.x
    front = comm.allreduce(float(x[:, 0].max(initial=-np.inf)), op=MPI.MAX)
    top = comm.allreduce(float(x[:, 1].max(initial=-np.inf)), op=MPI.MAX)
    lowest = comm.allreduce(float(x[:, 1].min(initial=np.inf)), op=MPI.MIN)
    volume = step.volume()
    ledger = domain.ledger
    last = history[-1] if history else {}
    nan = float("nan")
    weight = last.get("weight_n", nan)
    summary = {
        "scene": "column",
        "model": case.model,
        "time_s": t,
        "stopped_because": stopped_because,
        "at_rest": stopped_because.startswith("at rest"),
        "steps": steps,
        "remeshes": len(domain.reports),
        "nodes": step.node_count(),
        "initial_nodes": initial_nodes,
        "initial_width_m": col.width,
        "initial_height_m": col.height,
        "aspect_ratio": col.height / col.width,
        "runout_m": front,
        "runout_normalised": (front - col.width) / col.width,
        "final_height_m": top,
        "final_height_over_initial": top / col.height,
        "empirical_runout_normalised": collapse_runout(col.height / col.width, case.model == "axisymmetric"),
        "volume_change_rel": (volume - ledger.initial) / ledger.initial,
        "volume_ledger": ledger.as_dict(volume),
        "weight_n": weight,
        "floor_normal_force_n": last.get("floor_normal_force_n", nan),
        "floor_normal_force_over_weight": last.get("floor_normal_force_n", nan) / weight if history else nan,
        "floor_tangential_force_n": last.get("floor_tangential_force_n", nan),
        "wall_force_n": last.get("wall_force_n", nan),
        "kinetic_energy_peak_j": state["peak"],
        "kinetic_energy_peak_time_s": state["peak_time"],
        "kinetic_energy_final_j": last.get("kinetic_energy_j", nan),
        "max_velocity_m_s": max((row["max_velocity_m_s"] for row in history), default=0.0),
        "floor_penetration_over_size": max(-lowest, 0.0) / case.mesh.size,
        "rest_fraction": REST_FRACTION,
        "rest_window_s": rest_window(case),
        "remesh_volume_change_rel": ledger.remeshing / ledger.initial,
        "min_quality_after_remesh": min((r.quality.get("min_shape", 1.0) for r in domain.reports), default=None),
    }
    return summary
