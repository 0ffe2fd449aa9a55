"""Tumbling mill: the charge's motion, the drum's torque by tractions and by energy balance, and the power draw.

A drum of inner radius R = `[mill] diameter`/2 with `lifters` semicircular bars of `lifter_diameter` on its
shell holds a granular charge filling `filling` of its internal volume, at rest with a level surface at t = 0
(plane strain, forces per metre of depth; every torque, power and energy reported is for the full `depth`).
The drum turns counter-clockwise (the charge is lifted on the +x side), its speed ramping linearly from rest
to `speed_fraction` of the critical speed ω_c = √(g/R) over `ramp_time`, then constant for `revolutions`
revolutions; the last full revolution is the measured one. The shell and the lifters are one rigid tool in
frictional Nitsche contact (Coulomb μ = `wall_friction`) with the whole charge boundary; there are no supports.

Three estimates of the torque the motor must apply (positive when it drives the drum counter-clockwise):

- tractions: minus the moment about the axis of the contact forces of the charge on the drum;
- energy balance: the drum's power into the charge from the charge's own energy budget, divided by ω,
  (dK/dt + P_int − P_gravity − P_slip) / ω, with P_slip ≤ 0 the friction work at the drum; the two agree
  when the discrete momentum balance conserves energy (backward Euler's numerical dissipation separates them);
- lever arm: M g x_cm, the moment of the charge's weight about the axis (x_cm its centroid's abscissa);
  angular momentum balance makes its mean over a steady revolution equal the mean driving torque.

In `timeseries.csv` the traction and energy torques and the powers are means over each output interval of
their values at every step (a sample per output would alias the impacts into the spectrum); the lever arm, the
kinetic energy and the centroid are the values at the output time.

The dynamic angle of repose θ_r is the slope of a straight line fitted to the free surface (boundary nodes
farther than one element from the drum); the classical torque-arm estimate of the power is
P = M g d_c sin θ_r ω with d_c the distance from the axis to the centroid of the charge at rest.

Steel rods (`[[mill.rods]]`: diameter, count, density per family) are free rigid disks in holes of the charge
(placed clear of its surface and of each other; the sand still fills `filling`), in frictional Nitsche contact
with the sand (μ = `wall_friction`), solved with each Impl-Ex step and colliding with the drum and each other
(`dolfinx_pfem.rods`). The lever arm then adds the rods' weight; M and d_c of the torque-arm estimate are the
whole charge's. `rods.csv` holds every rod's position, angle and speed at the output times.
"""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path

import numpy as np
from mpi4py import MPI

from dolfinx_pfem.analytic import critical_speed
from dolfinx_pfem.config import Case
from dolfinx_pfem.errors import ConfigError, SimulationError
from dolfinx_pfem.io import write_summary
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.particle_state import gather_state
from dolfinx_pfem.pfem import PfemDomain, RemeshSettings
from dolfinx_pfem.scenes.mill import figures, report
from dolfinx_pfem.scenes.common import deepest_penetration, step_builder, summarise_failure
from dolfinx_pfem.scenes.loop import Event, Scene, TimeLoop, time_control
from dolfinx_pfem.rods import RodSystem
from dolfinx_pfem.tools import Disk, ToolSet, mill_tools

TIMESERIES_COLUMNS = ["time_s", "dt_s", "nodes", "drum_angle_rad", "drum_speed_rad_s", "torque_tractions_nm",
                      "torque_energy_nm", "torque_lever_arm_nm", "kinetic_energy_j", "internal_power_w",
                      "gravity_power_w", "slip_power_w", "drum_power_w", "centroid_x_m", "centroid_y_m",
                      "repose_angle_deg", "max_velocity_m_s", "max_penetration_m", "volume_m3", "remeshes",
                      "rods_kinetic_energy_j", "rods_wall_penetration_rel", "rigid_bulk_plastic_share"]
ROD_COLUMNS = ["time_s", "rod", "diameter_m", "x_m", "y_m", "angle_rad", "speed_m_s"]
LIFTER_PHASE = math.pi / 8.0
"""Angle of the first lifter at rest, rad: lifters sit between the axes, none at the bottom or at the surface."""
LIFTER_FILLET = 0.2
"""Radius of the fillets between the lifters and the shell, in lifter diameters (a weld's rounding): contact
takes one surface per node, and in a sharp corner the material pressed by a lifter squeezed into the shell."""
ROD_CLEARANCE = 0.5
"""Gap the rods' collisions keep between rods and from the drum, in element sizes (`rods.RodSystem.clearance`)."""
FIELDS_EVERY = 10
"""VTK fields are written at every this many output times."""
ROD_EXTREMES = ("wall_penetration", "wall_penetration_rel", "overlap")
"""The rods' deepest penetration and overlap so far (`rods.RodSystem`), kept by a checkpoint."""


def validate(case: Case) -> None:
    if case.model != "plane_strain":
        raise ConfigError(f"[case] model = {case.model!r}: the mill is modelled in plane strain only")
    if largest_step(case, schedule(case)) < case.time.min_dt:
        raise ConfigError(f"[mill] step_angle = {case.mill.step_angle} rad: at the target speed it allows a step "
                          f"below [time] min_dt = {case.time.min_dt} s")
    if case.mill.rods:
        if case.solver.scheme != "implex":
            raise ConfigError(f"[solver] scheme = {case.solver.scheme!r}: the free rods are solved with the "
                              "Impl-Ex step only (use \"implex\" or remove [[mill.rods]])")
        radii, _ = rod_charge(case)
        mill = case.mill
        try:
            outline, _, _ = initial.mill_charge_outline(
                0.5 * mill.diameter, mill.filling, mill.lifters, mill.lifter_diameter, case.mesh.size,
                phase=LIFTER_PHASE, extra_area=sum(initial.polygon_area(initial.rod_hole(r, case.mesh.size))
                                                   for r in radii))
            initial.place_rods(outline, radii, 2.0 * case.mesh.size)
        except ValueError as exc:
            raise ConfigError(f"[mill] rods = {len(radii)} rods in {len(mill.rods)} families: {exc}") from None


def rod_charge(case: Case) -> tuple[list[float], list[float]]:
    """Radius (m) and density (kg/m³) of every rod of `[[mill.rods]]`, family by family."""
    radii, densities = [], []
    for family in case.mill.rods:
        radii += [0.5 * family.diameter] * family.count
        densities += [family.density] * family.count
    return radii, densities


def schedule(case: Case) -> dict:
    """Speeds and times of the run: target ω (rad/s), ω_c, the revolution period (s), the end of the ramp,
    the start of the measured revolution and the end time (s)."""
    mill = case.mill
    omega_critical = critical_speed(0.5 * mill.diameter, case.gravity)
    omega = mill.speed_fraction * omega_critical
    period = 2.0 * math.pi / omega
    end = mill.ramp_time + mill.revolutions * period
    return {"omega_rad_s": omega, "critical_speed_rad_s": omega_critical, "period_s": period,
            "ramp_end_s": mill.ramp_time, "measured_from_s": max(mill.ramp_time, end - period), "end_s": end}


def largest_step(case: Case, plan: dict) -> float:
    """The run's largest Δt, s: `[time] max_dt`, and at most `[mill] step_angle` of drum rotation at the target
    speed. Impl-Ex lags the plastic and contact states by a step: at 95 % of critical speed the torque had the
    lifter period at 0.25 ms (2e-3 rad) in two runs and at 1 or 0.5 ms in none (benchmarks/mill_dt.py)."""
    if case.mill.step_angle is None:
        return case.time.max_dt
    return min(case.time.max_dt, case.mill.step_angle / plan["omega_rad_s"])


def run(case: Case, outdir: Path, checkpoint: dict | None = None) -> dict:
    """Turn the drum from rest through the ramp and the full-speed revolutions; returns the summary.

    With `checkpoint` (rank 0's payload, `scenes.resume`), continue from it instead of starting.
    """
    validate(case)
    comm = MPI.COMM_WORLD
    mill = case.mill
    plan = schedule(case)
    loop = TimeLoop(case, outdir, plan["end_s"], time_control(case, largest_step(case, plan)), checkpoint=checkpoint)
    drum = mill_tools(mill.diameter, mill.lifters, mill.lifter_diameter, plan["omega_rad_s"], mill.ramp_time,
                      mill.wall_friction, phase=LIFTER_PHASE, fillet=LIFTER_FILLET * mill.lifter_diameter)[0]
    rod_radii, rod_densities = rod_charge(case)
    if loop.resumed:
        particles, level = None, loop.scene["rest_level_m"]
        centres = [state.position for state in loop.scene["rod_states"]]
    else:
        particles, level, centres = initial.mill_charge(0.5 * mill.diameter, mill.filling, mill.lifters,
                                                        mill.lifter_diameter, case.mesh.size, phase=LIFTER_PHASE,
                                                        surface=drum.evaluate, rods=rod_radii, comm=comm)
        centres = comm.bcast(centres, root=0)
    rods = [Disk(centre, r, density=rho, name=f"rod{k + 1}", friction=mill.wall_friction)
            for k, (centre, r, rho) in enumerate(zip(centres, rod_radii, rod_densities))]
    for rod, state in zip(rods, loop.scene["rod_states"] if loop.resumed else []):
        rod.set_state(state)
    tools = ToolSet([drum, *rods])
    system = RodSystem(rods, list(range(1, len(rods) + 1)), drum, case.gravity,
                       clearance=ROD_CLEARANCE * case.mesh.size) if rods else None
    build = step_builder(case, [], tools, rods=system)
    settings = RemeshSettings.from_case(case.mesh, case.mesh.size, obstacles=[partial(inside_tools, tools)])
    domain = loop.resumed_domain(build, settings) if loop.resumed else PfemDomain(comm, particles, build, settings)
    scene = TumblingCharge(case, domain, tools, system, level, loop)
    # The snapshots of the figures: at rest, at the end of the ramp and at the end.
    events = ([Event("ramp end", mill.ramp_time)] if mill.ramp_time > 0 else []) + [Event("end", plan["end_s"])]
    try:
        stopped_because = loop.run(domain, scene, tuple(events))
    except SimulationError as exc:
        summarise_failure(comm, lambda: finish(case, outdir, loop, domain, scene, plan, f"failed: {exc}",
                                               completed=False))
        raise
    return finish(case, outdir, loop, domain, scene, plan, stopped_because)


class TumblingCharge(Scene):
    """The mill's outputs: the drum's torques averaged over every step of an output interval (`IntervalMean`), the
    charge's state and the rods at the output times, the charge's snapshots for the figures at the events."""

    headline = "torque N·m"
    reactions_every_step = True

    def __init__(self, case: Case, domain: PfemDomain, tools: ToolSet, system: RodSystem | None, rest_level: float,
                 loop: TimeLoop):
        self.case, self.domain, self.tools, self.system, self.rest_level = case, domain, tools, system, rest_level
        self.drum, self.rods = tools[0], list(tools)[1:]
        self.depth = case.mill.depth
        self.mass = case.material.density * domain.ledger.initial * self.depth
        self.rods_mass = sum(rod.mass for rod in self.rods) * self.depth
        self.fields = loop.field_writer()
        self.series = loop.table("timeseries.csv", TIMESERIES_COLUMNS)
        self.rod_table = loop.table("rods.csv", ROD_COLUMNS) if self.rods else None
        saved = loop.scene
        if saved is not None:
            self.history, self.interval = saved["history"], saved["interval"]
            self.rest_centroid = saved["rest_centroid"]
            self.snapshots = saved["snapshots"] if domain.comm.rank == 0 else []
            for key, value in saved["rod_extremes"].items():
                setattr(system, key, value)
            return
        self.rest_centroid = (self.mass * charge_centroid(domain.step) + self.depth * sum(
            (rod.mass * rod.centre(0.0) for rod in self.rods), np.zeros(2))) / (self.mass + self.rods_mass)
        self.history, self.snapshots = [], []      # snapshots: rank 0's
        self.interval = IntervalMean()
        self.snapshot(0.0)

    def snapshot(self, t: float) -> None:
        """Keep the charge at time `t` for the figures (rank 0)."""
        domain, drum = self.domain, self.drum
        state = gather_state(domain.step, domain.bundle, domain.particles)
        if domain.comm.rank == 0:
            self.snapshots.append({"time_s": t, "lifter_centres": drum.lifter_centres(t),
                                   "points": state.mesh.points, "triangles": state.mesh.triangles,
                                   "speed_m_s": np.linalg.norm(state.nodal["velocity"], axis=1),
                                   "pressure_pa": -state.nodal["pressure"],
                                   "plastic_factor": state.cells["plastic_factor"],
                                   "rods": [(*rod.centre(t), rod.radius) for rod in self.rods]})

    def after_step(self, t: float, dt: float) -> None:
        self.interval.add(drum_torques(self.domain.step, self.drum, t, self.depth), dt)

    def record(self, t: float, dt: float) -> None:
        step, drum, system, depth = self.domain.step, self.drum, self.system, self.depth
        row = energy_torque(self.interval.means())
        row.update(charge_state(step, t, self.mass, depth, self.case.gravity, system))
        row.update({"time_s": t, "dt_s": dt, "nodes": step.node_count(), "drum_angle_rad": drum.angle(t),
                    "drum_speed_rad_s": drum.angular_velocity(t),
                    "repose_angle_deg": repose_angle(self.domain, self.tools, t, self.case.mesh.size),
                    "max_velocity_m_s": step.max_speed(),
                    "max_penetration_m": deepest_penetration(step, self.tools, t),
                    "volume_m3": step.volume() * depth, "remeshes": len(self.domain.reports),
                    "rods_kinetic_energy_j": system.kinetic_energy() * depth if system else 0.0,
                    "rods_wall_penetration_rel": system.wall_penetration_rel if system else 0.0,
                    "rigid_bulk_plastic_share": rigid_bulk_plastic_share(step, drum, t, 0.5 * self.case.mill.diameter)})
        self.series.write(row)
        for k, rod in enumerate(self.rods):
            self.rod_table.write({"time_s": t, "rod": k + 1, "diameter_m": 2.0 * rod.radius,
                                  "x_m": rod.centre(t)[0], "y_m": rod.centre(t)[1], "angle_rad": rod.angle(t),
                                  "speed_m_s": float(np.hypot(*rod.centre_velocity(t)))})
        self.history.append(row)
        if self.fields and len(self.history) % FIELDS_EVERY == 1:
            self.fields.write(step, t)

    def at_event(self, event: Event, t: float) -> None:
        self.snapshot(t)

    def headline_value(self) -> float:
        return self.history[-1]["torque_tractions_nm"] if self.history else 0.0

    def state(self) -> dict:
        """The records and snapshots so far, the open output interval, the rest state and the rods' motion."""
        extremes = {key: getattr(self.system, key) for key in ROD_EXTREMES} if self.system else {}
        return {"history": self.history, "snapshots": self.snapshots, "interval": self.interval,
                "rest_level_m": self.rest_level, "rest_centroid": self.rest_centroid,
                "rod_states": [rod.get_state() for rod in self.rods], "rod_extremes": extremes}


def finish(case: Case, outdir: Path, loop: TimeLoop, domain: PfemDomain, scene: TumblingCharge, plan: dict,
           stopped_because: str | None, completed: bool = True) -> dict:
    """The summary (the steady revolution's analysis, `report`) and the figures; writes summary.json. A run
    that ended before its end time (a stop signal, a failure) says why in `stopped_because`; one that failed
    (`completed` false) has no figures and keeps its checkpoint."""
    comm, mill, step, system = domain.comm, case.mill, domain.step, scene.system
    volume = step.volume()
    initial_volume = domain.ledger.initial
    summary = {"scene": "mill", "model": case.model, "time_s": loop.t,
               **({"stopped_because": stopped_because} if stopped_because else {}),
               "steps": loop.steps, "nodes": step.node_count(), "remeshes": len(domain.reports), **plan,
               "speed_fraction": mill.speed_fraction, "max_dt_s": loop.control.max_dt, "charge_mass_kg": scene.mass,
               "rest_level_m": scene.rest_level, "rest_centroid_distance_m": float(np.hypot(*scene.rest_centroid)),
               "volume_change_rel": domain.ledger.material_change(volume) / initial_volume,
               "volume_drift_rel": volume / initial_volume - 1.0,
               "volume_merged_rel": sum(r.volume_merged for r in domain.reports) / initial_volume,
               "volume_compacted_rel": sum(r.volume_compacted for r in domain.reports) / initial_volume,
               "volume_torn_rel": sum(r.volume_torn for r in domain.reports) / initial_volume,
               "volume_ledger": domain.ledger.as_dict(volume)}
    summary["rods"] = len(scene.rods)
    summary["rods_mass_kg"] = scene.rods_mass
    summary["rods_wall_penetration_rel"] = system.wall_penetration_rel if system else 0.0
    summary["rods_overlap_m"] = system.overlap if system else 0.0
    summary.update(report.steady_revolution(scene.history, plan, mill.lifters, scene.mass + scene.rods_mass,
                                                 case.gravity, summary["rest_centroid_distance_m"]))
    summary["max_penetration_m"] = max((row["max_penetration_m"] for row in scene.history), default=0.0)
    summary["wall_time_s"] = loop.wall_time()
    summary["wall_time_per_simulated_s"] = summary["wall_time_s"] / loop.t
    summary["resumed_from_s"] = loop.resumed_from
    summary["ranks"] = comm.size
    summary["timings"] = {"step": domain.step_timings(), "remesh": domain.remesh_timings()}
    drawn = []
    if completed and case.output.figures and scene.history and comm.rank == 0:
        drawn = figures.draw(outdir, case, scene.history, scene.snapshots, summary)
    summary["figures"] = comm.bcast(drawn, root=0)
    write_summary(comm, outdir / "summary.json", summary)
    step.destroy()
    if completed:
        loop.finish()
    return summary


def inside_tools(tools, points: np.ndarray, t: float) -> np.ndarray:
    """True at the points inside the rigid tools at time t (the drum's shell and lifters): no merging there."""
    return tools.evaluate(points, t)[0] < 0.0


def charge_centroid(step) -> np.ndarray:
    """Centroid of the charge (x, y), m (collective)."""
    owned = step.num_owned_cells
    areas = np.abs(step.signed_areas()[:owned])
    centroids = step.cell_coordinates()[:owned].mean(axis=1)
    sums = step.comm.allreduce(np.array([areas.sum(), areas @ centroids[:, 0], areas @ centroids[:, 1]]),
                               op=MPI.SUM)
    return sums[1:] / sums[0]


class IntervalMean:
    """Time means of per-step values over the output interval (``add`` each step, ``means`` at an output time,
    which starts the next interval).  The torques carry the cascade's impacts and the lifters' passage at
    frequencies far above the output rate: sampled once per output they alias into the spectrum (at 65 %
    of critical speed 0.01 s samples showed a peak at 14 per revolution as strong as the lifters' 8); the
    interval mean is their exact average (the energy torque's kinetic-energy term telescopes to ΔK)."""

    def __init__(self):
        self._sums: dict[str, float] = {}
        self._duration = 0.0

    def add(self, values: dict, dt: float) -> None:
        for key, value in values.items():
            self._sums[key] = self._sums.get(key, 0.0) + value * dt
        self._duration += dt

    def means(self) -> dict:
        out = {key: total / self._duration for key, total in self._sums.items()} if self._duration > 0 else {}
        self._sums, self._duration = {}, 0.0
        return out


def drum_torques(step, drum, t: float, depth: float) -> dict:
    """The driving torque of the drum over the step just taken by tractions (N·m, full depth, counter-clockwise
    positive), the drum's power into the charge by energy balance and the energy budget's powers (W), and the
    drum's speed (rad/s), from the step's stored reactions and powers (collective).  `energy_torque` turns their
    interval means into the energy-balance torque.

    With free rods (`rods.RodSystem`) the energy balance needs no change: the rods' share of the tools' power is
    the material's work on them, which is not the drum's."""
    owned = step.msh.geometry.index_map().size_local
    loads = step.contact.tool_loads(step.contact_forces, owned, t)
    powers = step.powers
    others = sum(value for key, value in powers.items()
                 if key.startswith("tool_power:") and key != f"tool_power:{drum.name}")
    drum_power = (powers["kinetic_energy_rate"] + powers["internal"] - powers["gravity"] - powers["slip_power"]
                  - others) * depth
    return {"torque_tractions_nm": -loads[0]["torque_nm"] * depth,
            "energy_balance_power_w": drum_power, "drum_speed_rad_s": drum.angular_velocity(t),
            "internal_power_w": powers["internal"] * depth, "gravity_power_w": powers["gravity"] * depth,
            "slip_power_w": powers["slip_power"] * depth, "drum_power_w": powers[f"tool_power:{drum.name}"] * depth}


def energy_torque(means: dict) -> dict:
    """`means` of `drum_torques` over an interval with the energy-balance torque in place of its power and speed:
    the drum's work over the interval per radian turned, N·m (the mean of power/ω would blow up at the start of
    the ramp, where ω → 0)."""
    out = dict(means)
    power, omega = out.pop("energy_balance_power_w", float("nan")), out.pop("drum_speed_rad_s", 0.0)
    out["torque_energy_nm"] = power / omega if omega > 0.0 else float("nan")
    return out


RIGID_SPEED_SHARE = 0.05
"""A cell turns rigidly with the drum when each of its nodes moves within this share of the rim speed ω R of the
drum's rigid motion at that node."""
YIELDED_FACTOR = 0.99
"""A cell is on the yield surface when its plastic factor α = ‖s‖/‖s_trial‖ is below this."""


def rigid_bulk_plastic_share(step, drum, t: float, radius: float) -> float:
    """Area share of the rigidly turning charge that is on the yield surface, in [0, 1]; NaN while no cell turns
    rigidly (at rest, during the first instants of the ramp). Collective.

    A rigid rotation strains nothing, so this share measures how far the stress update is from objective (the
    bulk lifted with the drum should stay elastic, tests/test_objectivity.py guards the update itself).
    """
    owned = step.num_owned_cells
    nodes = step.cell_nodes[:owned]
    positions = step.msh.geometry.x[:, :2]
    deviation = np.linalg.norm(step.nodal_velocity() - drum.body_velocity(positions, t), axis=1)
    rigid = np.all(deviation[nodes] <= RIGID_SPEED_SHARE * abs(drum.angular_velocity(t)) * radius, axis=1)
    area = np.abs(step.signed_areas()[:owned])
    yielded = step.plastic_factor.x.array[:owned] < YIELDED_FACTOR
    rigid_area, yielded_area = step.comm.allreduce(np.array([area[rigid].sum(), area[rigid & yielded].sum()]),
                                                   op=MPI.SUM)
    return float(yielded_area / rigid_area) if rigid_area > 0.0 else float("nan")


def charge_state(step, t: float, mass: float, depth: float, gravity: float, rods=None) -> dict:
    """The lever-arm torque M g x_cm (N·m, full depth; with free rods, plus their weight's moment), the kinetic
    energy (J) and the centroid (m) of the charge at time `t` (collective)."""
    centroid = charge_centroid(step)
    return {"torque_lever_arm_nm": mass * gravity * centroid[0] + (rods.moment_of_weight(t) * depth if rods else 0.0),
            "kinetic_energy_j": step.kinetic_energy() * depth,
            "centroid_x_m": float(centroid[0]), "centroid_y_m": float(centroid[1])}


def repose_angle(domain: PfemDomain, tools, t: float, size: float) -> float:
    """Dynamic angle of repose, degrees (counter-clockwise positive): slope of the total-least-squares line
    through the free surface, the boundary nodes farther than one element `size` from every tool (the drum and
    the rods; collective)."""
    positions = domain.particle_positions()
    angle = None
    if domain.comm.rank == 0:
        nodes = np.unique(domain.particles.boundary_edges)
        points = positions[nodes]
        free = points[tools.distance(points, t) > size]
        if free.shape[0] >= 3:
            centred = free - free.mean(axis=0)
            direction = np.linalg.svd(centred, full_matrices=False)[2][0]
            angle = math.degrees(math.atan(direction[1] / direction[0])) if direction[0] != 0.0 else 90.0
        else:
            angle = float("nan")
    return domain.comm.bcast(angle, root=0)
