"""Flat-bottomed silo: the granular fill, its confinement under gravity, wall and material pressures.

The fill is meshed in the (r, z) half-plane (axisymmetric, concentric outlet) or the (x, y)
half-plane (plane strain, slot outlet) and starts stress-free. It is filled gradually (`scenes.silo.filling`):
gravity ramps from 0 to g over `[silo] fill_time`, or the fill is placed in flat layers from the top at
`[silo] fill_rate`; then it settles behind the closed gate. The wall is
a rigid tool in frictional Nitsche contact with Coulomb coefficient `[silo] wall_friction`, and so are
the floor (with the outlet's rounded lip) and the closed gate; the axis is a symmetry line. What this stage
measures and checks against theory:

- the vertical balance: the floor's reaction plus the wall's friction force equal the weight;
- the lateral pressure ratio K read from the simulation's own stresses next to the wall, and the
  wall's contact pressure against Janssen's law with it,
  p_w = (ρ g R_h/μ)(1 − exp(−μ K (H − z)/R_h)), R_h = A/U the hydraulic radius (R/2 for the
  cylinder, the half-width B for the plane slot silo), which for μ = 0 is K ρ g (H − z);
- the settling's kinetic energy decays to rest.

Then the gate opens and the fill discharges through the outlet, remeshed by PFEM; material that falls
below the outlet leaves through a sink, tracked by the volume ledger. Passive markers on horizontal
levels show the flow pattern; `report` turns the run's files into the discharge results
(stagnant fraction per level, the bottom pressure rise), `figures` into the flow-pattern figures. The steady flow
rate is compared with Beverloo's law (`analytic.beverloo_band`): Q = C √g (D − k d)^{5/2} for the circular
outlet, and the 2-D law W = C ρ_b √g (D − k d)^{3/2} per metre of slot length for the slot of full width D.

Whole silo. The tables (`timeseries.csv`, `markers.csv`, `wall_pressure.csv`) hold the solved
domain: in plane strain that is the half x ≥ 0 of the slot silo (symmetry at x = 0), per metre of
depth. `summary.json` reports the whole silo in both models: its volumes, forces and flow rates are
`report.symmetry_copies` (2 in plane strain) times the solved domain's, per metre of slot
length in plane strain (`solved_share_of_silo` records the factor's inverse); ratios are the same
for either.

A long run writes a checkpoint at a remesh every `[output] checkpoint_minutes` of wall time (`scenes.loop`);
`scenes.resume` continues an interrupted run from it, appending to the same files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mpi4py import MPI

from dolfinx_pfem.analytic import beverloo_band, janssen_wall_pressure
from dolfinx_pfem.config import Case
from dolfinx_pfem.errors import SimulationError
from dolfinx_pfem.io import write_summary
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.remesh import Box, SizeField
from dolfinx_pfem.pfem import PfemDomain, RemeshSettings
from dolfinx_pfem.scenes.silo import figures, report
from dolfinx_pfem.scenes.common import deepest_penetration, step_builder, summarise_failure
from dolfinx_pfem.scenes.silo.filling import Filling
from dolfinx_pfem.scenes.silo.design import design_figure, design_pressures
from dolfinx_pfem.scenes.loop import Event, Scene, TimeLoop, time_control
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.tools import silo_tools

TIMESERIES_COLUMNS = ["time_s", "dt_s", "nodes", "kinetic_energy_j", "max_velocity_m_s", "gravity_m_s2",
                      "bottom_force_n", "weight_n", "wall_friction_force_n", "discharged_volume_m3",
                      "flow_rate_m3_s", "volume_m3", "remeshes", "max_penetration_m"]
WALL_PRESSURE_COLUMNS = ["time_s", "height_m", "wall_pressure_pa", "material_pressure_pa"]
MARKER_COLUMNS = ["time_s", "discharged_volume_m3", "level", "index", "x_m", "y_m"]
MARKERS_PER_LEVEL = 41
#: A marker line that cannot reach the wall ends this fraction of the mesh size inside the material.
MARKER_INSET = 1e-3

def run(case: Case, outdir: Path, checkpoint: dict | None = None) -> dict:
    """Fill the silo, let it settle behind the closed gate, open the gate and discharge; returns the summary.

    With `checkpoint` (rank 0's payload, `scenes.resume`), continue from it instead of starting.
    """
    comm = MPI.COMM_WORLD
    silo = case.silo
    loop = TimeLoop(case, outdir, case.time.end, time_control(case), checkpoint=checkpoint)
    axisymmetric = case.model == "axisymmetric"
    radius, outlet_radius = 0.5 * silo.diameter, 0.5 * silo.outlet_diameter

    # Wall, floor (with the rounded outlet lip) and gate are frictional contact tools; only the axis is a support.
    # Tools are evaluated at the end of each step: the gate must still be there for the step ending at the opening.
    filling = Filling.of(case)
    gate_gone = filling.opening_time * (1.0 + 1e-9) + 1e-12
    tools = silo_tools(silo.diameter, silo.outlet_diameter, silo.outlet_edge_radius, gate_gone,
                       silo.wall_friction)
    build = step_builder(case, [DirichletCondition(initial.AXIS, 0)], tools)

    # Material that has fallen a fraction of the outlet diameter below the outlet plane has left the silo.
    sink_level = -0.5 * silo.outlet_diameter
    size_field = SizeField.silo(outlet_radius, case.mesh.size, case.mesh.fine_size)
    settings = RemeshSettings.from_case(case.mesh, size_field, sinks=(Box(ymax=sink_level),))
    if loop.resumed:
        domain = loop.resumed_domain(build, settings, axisymmetric=axisymmetric)
    else:
        particles = initial.silo_fill(radius, filling.layer_height, outlet_radius, case.mesh.size,
                                      case.mesh.fine_size, comm=comm)
        domain = PfemDomain(comm, particles, build, settings, axisymmetric=axisymmetric)
        levels = marker_levels(case)
        add_marker_lines(domain, levels[:1] if filling.layers > 1 else levels, radius, MARKER_INSET * case.mesh.size)
    scene = Discharge(case, domain, tools, loop)
    events = (*(Event(name, time) for name, time in filling.layer_placements()),
              Event("gate opens", filling.opening_time, output=True))
    try:
        stopped_because = loop.run(domain, scene, events=events)
    except SimulationError as exc:
        summarise_failure(comm, lambda: finish(case, outdir, loop, domain, scene, f"failed: {exc}", completed=False))
        raise
    return finish(case, outdir, loop, domain, scene, stopped_because or f"[time] end = {case.time.end} s reached")


def add_marker_lines(domain: PfemDomain, levels, radius: float, inset: float) -> None:
    """Seed a line of `MARKERS_PER_LEVEL` tracers from the axis to the wall at each height in `levels`, m.

    The line ends at the wall, or `inset` (m) inside the free surface's outermost node when that stands inside
    the wall: a layer's wall side stands where the fill's surface met the wall, a hair inside it, and a tracer
    on that boundary is lost at the next remesh that moves it by round-off
    (tests/test_silo_filling.py::test_each_layer_has_its_marker_line)."""
    points = None
    if domain.comm.rank == 0:
        particles = domain.particles
        surface = particles.boundary_nodes(initial.FREE_SURFACE)
        reach = float(particles.points[surface, 0].max(initial=-np.inf))
        reach = radius if not reach < radius else reach - inset
        points = np.array([[r, z] for z in levels for r in np.linspace(0.0, reach, MARKERS_PER_LEVEL)])
    domain.add_tracers(points)


class Discharge(Scene):
    """The silo's outputs: the time series, the wall's pressure profile and the markers at every output time, the
    confinement results when the gate opens; the filling (`scenes.silo.filling`: gravity ramped, or layers placed at
    their events), and the run stops once `[silo] discharge_volume` has left."""

    headline = "discharged m³"

    def __init__(self, case: Case, domain: PfemDomain, tools, loop: TimeLoop):
        self.case, self.domain, self.tools, self.comm = case, domain, tools, domain.comm
        self.levels = marker_levels(case)
        self.filling = Filling.of(case)
        self.fields = loop.field_writer()
        self.series = loop.table("timeseries.csv", TIMESERIES_COLUMNS)
        self.wall_table = loop.table("wall_pressure.csv", WALL_PRESSURE_COLUMNS)
        self.marker_table = loop.table("markers.csv", MARKER_COLUMNS)
        saved = loop.scene or {"confinement": None, "history": [], "profiles": []}
        self.confinement, self.history = saved["confinement"], saved["history"]
        self.profiles = saved["profiles"] if self.comm.rank == 0 else []     # rank 0's wall pressure profiles

    def before_step(self, t: float, dt: float) -> None:
        self.domain.step.set_gravity(self.filling.gravity_at(t + dt))

    def record(self, t: float, dt: float) -> None:
        domain, history, comm = self.domain, self.history, self.comm
        step = domain.step
        gravity = self.filling.gravity_at(t)
        owned = step.msh.geometry.index_map().size_local
        loads = {load["tool"]: load for load in step.contact.tool_loads(step.contact_forces, owned, t)}
        discharged = domain.ledger.sinks
        rate = ((discharged - history[-1]["discharged_volume_m3"]) / (t - history[-1]["time_s"])
                if history and t > history[-1]["time_s"] else 0.0)
        row = {"time_s": t, "dt_s": dt, "nodes": step.node_count(), "kinetic_energy_j": step.kinetic_energy(),
               "max_velocity_m_s": step.max_speed(), "gravity_m_s2": gravity,
               "bottom_force_n": -float(loads["floor"]["force_n"][1] + loads["gate"]["force_n"][1]),
               "weight_n": self.case.material.density * gravity * step.volume(),
               "wall_friction_force_n": -float(loads["wall"]["force_n"][1]), "discharged_volume_m3": discharged,
               "flow_rate_m3_s": rate, "volume_m3": step.volume(), "remeshes": len(domain.reports),
               "max_penetration_m": deepest_penetration(step, self.tools, t)}
        self.series.write(row)
        history.append(row)
        profile = wall_pressure_profile(step, 0.5 * self.case.silo.diameter, self.case.model == "axisymmetric")
        tracers = domain.tracer_positions()
        if comm.rank == 0:
            tracers = tracers.reshape(-1, MARKERS_PER_LEVEL, 2)     # the lines of the layers placed so far
            self.marker_table.write_many([{"time_s": t, "discharged_volume_m3": discharged, "level": k, "index": i,
                                           "x_m": x, "y_m": y}
                                          for k, line in enumerate(tracers) for i, (x, y) in enumerate(line)])
            self.wall_table.write_many([{"time_s": t, "height_m": z, "wall_pressure_pa": pw,
                                         "material_pressure_pa": pm} for z, pw, pm in zip(*profile)])
            self.profiles.append((t, *profile))
        if self.fields:
            self.fields.write(step, t)

    def at_event(self, event: Event, t: float) -> None:
        """A layer is placed on the fill, with its marker line; or the gate opens: the confinement's results."""
        layer = self.filling.layer_of(event.name)
        if layer is not None:
            self.domain.add_layer(self.filling.layer_top(layer), self.case.mesh.size)
            add_marker_lines(self.domain, [self.levels[layer]], 0.5 * self.case.silo.diameter,
                             MARKER_INSET * self.case.mesh.size)
            return
        self.confinement = confinement_summary(self.case, self.domain.step, self.history, self.profiles,
                                               self.domain.ledger.initial + self.domain.ledger.inflow, self.comm)

    def stop_reason(self) -> str | None:
        volume = self.case.silo.discharge_volume
        if volume is not None and self.domain.ledger.sinks >= volume:
            return f"[silo] discharge_volume = {volume} m³ has left"
        return None

    def headline_value(self) -> float:
        return self.domain.ledger.sinks

    def state(self) -> dict:
        return {"confinement": self.confinement, "history": self.history, "profiles": self.profiles}


def finish(case: Case, outdir: Path, loop: TimeLoop, domain: PfemDomain, scene: Discharge,
           stopped_because: str, completed: bool = True) -> dict:
    """The summary and the figures of the run; writes summary.json and removes the checkpoint. A run that
    failed (`completed` false) writes its summary so far, without figures, and keeps its checkpoint."""
    comm, silo, step = domain.comm, case.silo, domain.step
    history, profiles, confinement = scene.history, scene.profiles, scene.confinement
    summary = {"scene": "silo", "model": case.model, "time_s": loop.t, "steps": loop.steps,
               "nodes": step.node_count(), "remeshes": len(domain.reports), "stopped_because": stopped_because,
               "solved_share_of_silo": 1.0 / report.symmetry_copies(case.model)}
    summary["confinement"] = confinement
    summary.update(discharge_summary(case, domain, history))
    if confinement is not None:
        summary.update(comm.bcast(report.discharge_report(outdir, case) if comm.rank == 0 else None, root=0))
        summary["wall_pressure_design"] = comm.bcast(
            design_pressures(outdir, case, confinement["lateral_pressure_ratio"]) if comm.rank == 0 else None, root=0)
    summary["not_modelled"] = []
    summary["wall_time_s"] = loop.wall_time()
    summary["resumed_from_s"] = loop.resumed_from
    summary["ranks"] = comm.size
    summary["timings"] = {"step": domain.step_timings(), "remesh": domain.remesh_timings()}
    drawn = []
    if completed and case.output.figures and confinement is not None:
        opening = Filling.of(case).opening_time + 1e-9
        drawn = figures.confinement(outdir, case, step, [row for row in history if row["time_s"] <= opening],
                                    [p for p in profiles if p[0] <= opening], confinement)
        if comm.rank == 0:
            drawn += figures.discharge(outdir, case, history, profiles, summary)
            drawn += figures.from_run_files(outdir, case)
            drawn += design_figure(outdir, case, summary["wall_pressure_design"])
        drawn = comm.bcast(drawn, root=0)
    summary["figures"] = drawn
    write_summary(comm, outdir / "summary.json", summary)
    step.destroy()
    if completed:
        loop.finish()
    return summary


def marker_levels(case: Case) -> list[float]:
    """Heights of the marker layers, m: with filling in layers, the layers' mid-heights; else `[output]
    marker_heights`, else `[output] markers` levels evenly spaced over the fill, at the middle of equal layers:
    H (k − ½)/n, k = 1 … n."""
    filling = Filling.of(case)
    if filling.layers > 1:
        return [filling.marker_level(k) for k in range(filling.layers)]
    if case.output.marker_heights:
        return [float(h) for h in case.output.marker_heights]
    count = case.output.markers
    return [case.silo.fill_height * (k - 0.5) / count for k in range(1, count + 1)]


def discharge_summary(case: Case, domain: PfemDomain, history: list[dict]) -> dict:
    """Discharge results of the whole silo (per metre of slot length in plane strain): volume out, m³, the steady
    volume flow rate (linear fit over the second half of the discharge), m³/s, and mass flow rate, kg/s, the
    Beverloo band for the outlet, m³/s and kg/s, the volume ledger, m³. `history` rows are the solved domain's."""
    silo = case.silo
    copies = report.symmetry_copies(case.model)
    ledger = domain.ledger
    volume = domain.step.volume()
    after = [row for row in history if row["time_s"] > Filling.of(case).opening_time + 1e-9]
    rate = float("nan")
    if len(after) >= 4:
        times = np.array([row["time_s"] for row in after])
        out = np.array([row["discharged_volume_m3"] for row in after])
        late = times >= times[0] + 0.5 * (times[-1] - times[0])
        if late.sum() >= 2:
            rate = copies * float(np.polyfit(times[late], out[late], 1)[0])
    low, high = beverloo_band(silo.outlet_diameter, case.gravity, case.model == "axisymmetric")
    bulk_density = case.material.density
    return {
        "discharged_volume_m3": copies * ledger.sinks,
        "volume_flow_rate_m3_s": rate,
        "mass_flow_rate_kg_s": rate * bulk_density,
        "beverloo_band_m3_s": [low, high],
        "beverloo_band_kg_s": [low * bulk_density, high * bulk_density],
        "max_velocity_m_s": max((row["max_velocity_m_s"] for row in after), default=0.0),
        "max_penetration_m": max((row["max_penetration_m"] for row in history), default=0.0),
        "volume_change_rel": ledger.material_change(volume) / (ledger.initial + ledger.inflow),
        "volume_ledger": {key: value if key.endswith("_rel") else copies * value
                          for key, value in ledger.as_dict(volume).items()},
    }


def wall_pressure_profile(step: MixedStep, radius: float, axisymmetric: bool):
    """Wall pressure (the contact pressure of the wall tool) and material pressure at the wall nodes, by height.

    Returns, on rank 0, (heights m, wall pressure Pa, material pressure Pa), both pressures positive
    in compression; other ranks get empty arrays.
    """
    comm = step.comm
    owned = step.msh.geometry.index_map().size_local
    x = step.msh.geometry.x[:owned]
    size = float(np.min(step.cell_size(), initial=np.inf))
    at_wall = np.abs(x[:, 0] - radius) < 0.05 * comm.allreduce(size, op=MPI.MIN)
    gathered = comm.gather((x[at_wall, 1], step.contact.tool_pressure("wall")[:owned][at_wall],
                            step.nodal_pressure()[:owned][at_wall]), root=0)
    if comm.rank != 0:
        return np.empty(0), np.empty(0), np.empty(0)
    z, wall, material = (np.concatenate([g[i] for g in gathered]) for i in range(3))
    order = np.argsort(z)
    return z[order], wall[order], -material[order]


def confinement_summary(case, step, history, profiles, volume0, comm) -> dict:
    """Scalar results at the end of the confinement stage (the gate opens), with the balance and Janssen checks;
    volumes (m³), forces (N) and energy (J) of the whole silo, per metre of slot length in plane strain."""
    rho_g = case.material.density * case.gravity
    volume = step.volume()
    stress = step.cell_stress()
    X = step.cell_coordinates()
    centroid = X.mean(axis=1)
    height_now = comm.allreduce(float(step.msh.geometry.x[:, 1].max(initial=-np.inf)), op=MPI.MAX)
    radius = 0.5 * case.silo.diameter
    # Lateral pressure ratio K = σ_rr/σ_zz in the cells next to the wall, between 20 % and 80 % depth.
    owned = np.arange(step.num_owned_cells)
    depth = height_now - centroid[owned, 1]
    near_wall = (centroid[owned, 0] > radius - 1.5 * step.cell_size()[owned]) & \
                (depth > 0.2 * height_now) & (depth < 0.8 * height_now)
    sums = comm.allreduce(np.array([stress[owned][near_wall, 0].sum(), stress[owned][near_wall, 1].sum()]),
                          op=MPI.SUM)
    lateral_ratio = float(sums[0] / sums[1]) if sums[1] != 0 else float("nan")
    friction = case.silo.wall_friction
    hydraulic_radius = 0.5 * radius if case.model == "axisymmetric" else radius
    copies = report.symmetry_copies(case.model)
    summary = {
        "scene": "silo",
        "stage": "confinement (outlet closed)",
        "model": case.model,
        "time_s": history[-1]["time_s"] if history else 0.0,
        "nodes": step.node_count(),
        "initial_volume_m3": copies * volume0,
        "volume_change_rel": (volume - volume0) / volume0,
        "weight_n": copies * history[-1]["weight_n"] if history else float("nan"),
        "bottom_force_n": copies * history[-1]["bottom_force_n"] if history else float("nan"),
        "bottom_force_over_weight": history[-1]["bottom_force_n"] / history[-1]["weight_n"] if history else float("nan"),
        "wall_friction_force_n": copies * history[-1]["wall_friction_force_n"] if history else float("nan"),
        "wall_force_over_weight": (history[-1]["wall_friction_force_n"] / history[-1]["weight_n"]
                                   if history else float("nan")),
        "wall_friction": friction,
        "hydraulic_radius_m": hydraulic_radius,
        "kinetic_energy_j": copies * history[-1]["kinetic_energy_j"] if history else float("nan"),
        "max_velocity_m_s": max((row["max_velocity_m_s"] for row in history), default=0.0),
        "settled_height_m": height_now,
        "lateral_pressure_ratio": lateral_ratio,
    }
    if comm.rank == 0 and profiles:
        _, z, wall, _ = profiles[-1]
        janssen = janssen_wall_pressure(height_now - z, rho_g, lateral_ratio, friction, hydraulic_radius)
        # Janssen's slices hold away from the floor: compare above z = 2 R_h (D/2 in the cylinder).
        upper = (z > 2.0 * hydraulic_radius) & (z < 0.95 * height_now)
        scale = janssen_wall_pressure(height_now, rho_g, lateral_ratio, friction, hydraulic_radius) \
            if friction == 0.0 else rho_g * hydraulic_radius / friction
        summary["janssen_scale_pa"] = float(scale)
        summary["wall_pressure_rms_dev_rel"] = float(np.sqrt(np.mean((wall[upper] - janssen[upper]) ** 2)) / scale) \
            if upper.any() else float("nan")
        summary["wall_pressure_bottom_pa"] = float(np.interp(0.05 * height_now, z, wall))
    return comm.bcast(summary, root=0)
