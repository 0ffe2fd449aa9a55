"""PFEM remeshing of a running simulation: the particles, the step built on them, and the volume ledger.

A `PfemDomain` owns rank 0's particle mesh and the distributed `MixedStep` built from it. Its
`remesh()` is one PFEM remesh, collective:

1. gather the state to rank 0 as particle data (`particle_state.gather_state`);
2. remesh the moved particles there (`meshing.remesh.remesh`: sinks, removal, insertion, Delaunay
   with the material-surface boundary or the alpha shape, merging, smoothing);
3. transfer the data: particles keep their own velocity, acceleration and pressure, new ones
   interpolate; cell history by the containing old cell or the conservative projection
   (`meshing.transfer`);
4. distribute the new mesh (`create_mesh`), build a new step with the scene's `build_step`, load
   the state.

Triggers (`due`): every `every` steps, and whenever the worst Knupp shape metric of the current
(moved) cells falls below `min_quality`.

Tracers (`add_tracers`): passive material points that are not mesh nodes (nodes come and go). Each
holds its triangle of rank 0's particle mesh and its barycentric coordinates there; as the mesh moves
with the material between remeshes the tracer moves with it exactly (the P1 map), so a step costs
nothing. At a remesh each tracer is located in the new mesh; one that left through a sink is dropped
(its position becomes NaN).

Filling (`add_layer`): a flat layer of new material placed on the free surface (`meshing.layers`), the step
rebuilt on the grown mesh as after a remesh.

Volume ledger (m³; m² per metre of depth in plane strain): at any time
initial + added by filling = current + removed through sinks − changed by remeshing − changed by the
material, each term reported; the material term is the deformation's own (compaction, dilation).
"""

from __future__ import annotations

import time
from functools import partial
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
from mpi4py import MPI

from dolfinx_pfem.errors import SimulationError
from dolfinx_pfem.meshing.initial import WALL
from dolfinx_pfem.meshing.layers import stack_layer
from dolfinx_pfem.meshing.particles import ParticleMesh
from dolfinx_pfem.meshing.quality import shape_metric
from dolfinx_pfem.meshing.remesh import RemeshOptions, RemeshReport, first_new_id, remesh
from dolfinx_pfem.meshing.to_dolfinx import DolfinxMesh, to_dolfinx_mesh
from dolfinx_pfem.meshing.transfer import locate_points, transfer_cells, transfer_nodal
from dolfinx_pfem.particle_state import CELL_FIELDS, ParticleState, gather_state, load_state, with_new_material
from dolfinx_pfem.solver import MixedStep


def _stack(fields: dict, names) -> np.ndarray:
    """Columns of several per-row fields side by side, (rows, total components)."""
    return np.hstack([np.asarray(fields[name]).reshape(len(fields[name]), -1) for name in names])


def _split(stacked: np.ndarray, like: dict, names) -> dict:
    """Inverse of `_stack`, with the shapes of `like`'s fields."""
    out, start = {}, 0
    for name in names:
        shape = np.asarray(like[name]).shape[1:]
        width = int(np.prod(shape))
        out[name] = stacked[:, start:start + width].reshape((stacked.shape[0],) + shape)
        start += width
    return out


QUALITY_DEGRADATION = 0.8
"""The quality trigger fires on a cell below this share of its shape after the last remesh (see `PfemDomain.due`)."""


@dataclass
class RemeshSettings:
    """How and when to remesh.

    Attributes:
        target_size: element size (longest edge), m: a number, a `meshing.remesh.SizeField` or a callable.
        every: remesh every this many steps (0: only on the quality trigger).
        options: the geometric remesh's `meshing.remesh.RemeshOptions` (boundary method, alpha, smoothing,
            merging, ...); its ``min_quality`` (worst shape metric, 1 equilateral, 0 degenerate) is also the
            quality trigger. The domain's `axisymmetric` replaces the one given here.
        cell_transfer: ``"containing_cell"`` or ``"projection"`` (conservative, smears).
        sinks: predicates (N, 2) points → (N,) bool; material in them leaves the domain.
        obstacles: predicates (N, 2) points, t → (N,) bool, true inside the rigid tools at time t: no merge there.
    """

    target_size: object
    every: int = 10
    options: RemeshOptions = field(default_factory=RemeshOptions)
    cell_transfer: str = "containing_cell"
    sinks: Sequence[Callable] = ()
    obstacles: Sequence[Callable] = ()

    @classmethod
    def from_case(cls, mesh, target_size, sinks: Sequence[Callable] = (),
                  obstacles: Sequence[Callable] = ()) -> "RemeshSettings":
        """Settings from a case's `[mesh]` section (`config.MeshConfig`), a size field, the scene's sinks and
        its obstacles (`(points, t) -> inside a tool`)."""
        options = replace(RemeshOptions(), boundary=mesh.boundary, alpha=mesh.alpha, min_quality=mesh.min_quality,
                          merge_factor=mesh.merge_factor)
        return cls(target_size=target_size, every=mesh.remesh_every, options=options,
                   cell_transfer=mesh.cell_transfer, sinks=tuple(sinks), obstacles=tuple(obstacles))


@dataclass
class VolumeLedger:
    """Volume bookkeeping over a run, m³ (m² per metre in plane strain).

    Attributes:
        initial: volume of the material at the start.
        sinks: total volume removed through sinks.
        remeshing: total volume change made by the remesh passes themselves (boundary coarsening, edges).
        inflow: total volume of the layers placed by filling.
    """

    initial: float
    sinks: float = 0.0
    remeshing: float = 0.0
    inflow: float = 0.0

    def material_change(self, current: float) -> float:
        """Volume change by the material's own deformation: current − initial − inflow + sinks − remeshing."""
        return current - self.initial - self.inflow + self.sinks - self.remeshing

    def as_dict(self, current: float) -> dict:
        return {"initial_m3": self.initial, "added_by_filling_m3": self.inflow, "current_m3": current,
                "removed_through_sinks_m3": self.sinks,
                "changed_by_remeshing_m3": self.remeshing, "changed_by_material_m3": self.material_change(current),
                "remeshing_change_rel": self.remeshing / self.initial}


@dataclass
class PfemDomain:
    """Rank 0's particles and the distributed step built from them (collective methods).

    Args:
        comm: the communicator.
        particles: rank 0's initial particle mesh (None or ignored on other ranks).
        build_step: makes the scene's `MixedStep` for a new `DolfinxMesh` (same material, supports, solver).
        settings: remeshing settings.
        axisymmetric: volumes are 2π ∫ r dA.
    """

    comm: MPI.Intracomm
    particles: ParticleMesh | None
    build_step: Callable[[DolfinxMesh], MixedStep]
    settings: RemeshSettings
    axisymmetric: bool = False
    reports: list = field(default_factory=list)
    timings: list = field(default_factory=list)

    def __post_init__(self):
        self.bundle = to_dolfinx_mesh(self.comm, self.particles)
        self.step = self.build_step(self.bundle)
        self.ledger = VolumeLedger(initial=self.step.volume())
        self.steps_since_remesh = 0
        self.shape_after_remesh = self.cell_shapes()    # owned cells' shapes as the last remesh left them
        self.retired_step_timings: dict = {}     # the time steps' phase totals on the meshes remeshed away
        self.next_id = None
        self.tracer_cells = np.empty(0, dtype=np.int64)     # rank 0: triangle row per tracer (−1: left)
        self.tracer_bary = np.empty((0, 3))
        self.loaded_state = None    # rank 0: the particle state the last remesh loaded into `step` (a checkpoint's)

    @classmethod
    def resume(cls, comm: MPI.Intracomm, books: dict | None, build_step: Callable[[DolfinxMesh], MixedStep],
               settings: RemeshSettings, axisymmetric: bool = False) -> "PfemDomain":
        """The domain a remesh left, rebuilt from its `books` (rank 0's, as `books()` gave them; collective): the
        mesh, step and state are made the way `remesh` makes them, so the steps that follow are the same."""
        state = books["state"] if comm.rank == 0 else None
        domain = cls(comm, state.mesh if comm.rank == 0 else None, build_step, settings, axisymmetric)
        load_state(domain.step, domain.bundle, state)
        shared = comm.bcast({key: books[key] for key in ("ledger", "next_id", "reports", "timings",
                                                         "retired_step_timings")} if comm.rank == 0 else None, root=0)
        domain.ledger, domain.next_id = shared["ledger"], shared["next_id"]
        domain.reports, domain.timings = shared["reports"], shared["timings"]
        domain.retired_step_timings = shared["retired_step_timings"]
        if comm.rank == 0:
            domain.tracer_cells, domain.tracer_bary = books["tracer_cells"], books["tracer_bary"]
            domain.loaded_state = state
        return domain

    def books(self) -> dict | None:
        """Everything `resume` needs, right after a remesh (rank 0; None elsewhere; collective): the loaded
        particle state, the volume ledger, the next particle id, the tracers, the remesh reports and timings."""
        step_timings = self.step_timings()
        if self.comm.rank != 0:
            return None
        if self.loaded_state is None or self.steps_since_remesh:
            raise RuntimeError("books are kept right after a remesh only")
        return {"state": self.loaded_state, "ledger": self.ledger, "next_id": self.next_id,
                "tracer_cells": self.tracer_cells.copy(), "tracer_bary": self.tracer_bary.copy(),
                "reports": self.reports, "timings": self.timings, "retired_step_timings": step_timings}

    # ---------------------------------------------------------------- tracers
    def add_tracers(self, points: np.ndarray) -> None:
        """Seed passive tracers at `points` (rank 0's (n, 2) array, m) in the current material (collective)."""
        positions = self.particle_positions()
        if self.comm.rank == 0:
            mesh = replace(self.particles, points=positions)
            cells, bary = locate_points(mesh, np.asarray(points, dtype=float).reshape(-1, 2))
            self.tracer_cells = np.concatenate([self.tracer_cells, cells])
            self.tracer_bary = np.concatenate([self.tracer_bary, bary])

    def particle_positions(self) -> np.ndarray | None:
        """Current positions of rank 0's particles, in their row order (collective; None on other ranks)."""
        owned = self.step.msh.geometry.index_map().size_local
        ids = self.comm.gather(self.bundle.node_particle[:owned], root=0)
        xy = self.comm.gather(self.step.msh.geometry.x[:owned, :2], root=0)
        if self.comm.rank != 0:
            return None
        ids, xy = np.concatenate(ids), np.concatenate(xy)
        order = np.argsort(ids)
        rows = np.searchsorted(ids[order], self.particles.particle_id)
        return xy[order][rows]

    def tracer_positions(self, positions: np.ndarray | None = None) -> np.ndarray | None:
        """Tracer positions (n, 2), m, NaN for tracers that left (rank 0; collective unless `positions` is given)."""
        if positions is None:
            positions = self.particle_positions()
        if self.comm.rank != 0:
            return None
        out = np.full((self.tracer_cells.size, 2), np.nan)
        alive = self.tracer_cells >= 0
        corners = positions[self.particles.triangles[self.tracer_cells[alive]]]
        out[alive] = np.einsum("ij,ijk->ik", self.tracer_bary[alive], corners)
        return out

    def cell_shapes(self) -> np.ndarray:
        """Knupp shape metric of the owned (moved) cells, orientation-independent (local)."""
        coordinates = self.step.cell_coordinates()[: self.step.num_owned_cells]
        triangles = np.arange(coordinates.shape[0] * 3).reshape(-1, 3)
        return np.abs(shape_metric(coordinates.reshape(-1, 2), triangles))

    def due(self) -> bool:
        """Remesh now? Every `settings.every` steps, or when a cell's shape falls below `min_quality` and below
        QUALITY_DEGRADATION of its own shape after the last remesh (collective). A remesh cannot always lift a
        boundary sliver (its nodes are material-surface nodes, never smoothed): re-triggering on it remeshed the
        mill at 62 % of its steps, half of the run's wall time; a threshold from the worst shape the remesh left
        instead let a sliver near a lifter collapse unseen (the mill at 65 % stopped on it)."""
        every = self.settings.every
        if every and self.steps_since_remesh >= every:
            return True
        threshold = np.minimum(self.settings.options.min_quality, QUALITY_DEGRADATION * self.shape_after_remesh)
        return bool(self.comm.allreduce(bool((self.cell_shapes() < threshold).any()), op=MPI.LOR))

    def step_timings(self) -> dict:
        """The time steps' wall-clock seconds per phase and counts, summed over every mesh of the run."""
        total = dict(self.retired_step_timings)
        _accumulate(total, self.step.timings.as_dict())
        return total

    def remesh_timings(self) -> dict:
        """Remeshing's wall-clock seconds per phase (gather, remesh, transfer, distribute, build, load, total),
        summed over the run, and the number of remeshes."""
        total = {"remeshes": len(self.timings)}
        for phases in self.timings:
            _accumulate(total, {f"{k}_s": v for k, v in phases.items()})
        return total

    def step_taken(self) -> None:
        """Count a committed step for the `every` trigger."""
        self.steps_since_remesh += 1

    def remesh(self) -> RemeshReport:
        """One PFEM remesh; replaces `self.step` and `self.bundle`; returns the report (on every rank; its scalars,
        without the pass's per-node maps).

        Wall-clock seconds per phase (gather, remesh, transfer, distribute, build, load) are appended to
        `self.timings`; the geometric remesh's own split is in the report's `timings`.
        """
        clock = time.perf_counter
        phases = {}
        t0 = clock()
        state = gather_state(self.step, self.bundle, self.particles)
        phases["gather"] = clock() - t0
        report, new_state = None, None
        if self.comm.rank == 0:
            s = self.settings
            t1 = clock()
            new_mesh, report = remesh(state.mesh, s.target_size, replace(s.options, axisymmetric=self.axisymmetric),
                                      sinks=s.sinks, next_id=self.next_id,
                                      obstacles=[partial(inside, t=state.time) for inside in s.obstacles])
            t2 = clock()
            # One transfer call per kind of data: the point location is done once for all fields.
            nodal_fields = sorted(state.nodal)
            nodal = _split(transfer_nodal(state.mesh, _stack(state.nodal, nodal_fields), new_mesh),
                           state.nodal, nodal_fields)
            cells = _split(transfer_cells(state.mesh, _stack(state.cells, CELL_FIELDS), new_mesh,
                                          method=s.cell_transfer, axisymmetric=self.axisymmetric),
                           state.cells, CELL_FIELDS)
            phases["remesh"], phases["transfer"] = t2 - t1, clock() - t2
            new_state = ParticleState(mesh=new_mesh, nodal=nodal, cells=cells, dt_old=state.dt_old, time=state.time)
            # The per-node maps (new node -> old, moved) are the remesh pass's own bookkeeping: kept in every
            # report, they grew the reference silo's memory by 57 kB per remesh on each rank (0.5 GB by its end).
            report = replace(report, source=np.empty(0, np.int64), moved=np.empty(0, bool))
            tracers = self.tracer_positions(state.mesh.points)
            self.particles = new_mesh
            alive = self.tracer_cells >= 0
            self.tracer_cells[alive], self.tracer_bary[alive] = locate_points(new_mesh, tracers[alive])
        report = self.comm.bcast(report, root=0)
        if report.quality.get("inverted", 0):
            raise SimulationError(f"remesh produced {report.quality['inverted']} inverted elements "
                                  f"(quality {report.quality})")
        self.next_id = report.next_id
        phases.update(self._install(new_state))
        phases["total"] = clock() - t0
        self.timings.append(self.comm.bcast(phases, root=0))
        self.ledger.sinks += report.volume_sink
        self.ledger.remeshing += report.volume_change
        self.reports.append(report)
        return report

    def add_layer(self, top: float, size: float) -> float:
        """Place a flat layer of new material, at rest and stress-free, on the free surface up to the height
        `top` with nodes about `size` apart (m; `meshing.layers.stack_layer`), and rebuild the step on the grown
        mesh as a remesh does (collective). The layer's volume (m³, m² per metre in plane strain) is booked as
        the ledger's inflow and returned. Raises SimulationError when the surface cannot take a flat layer."""
        state = gather_state(self.step, self.bundle, self.particles)
        outcome = None
        if self.comm.rank == 0:
            try:
                layer = stack_layer(state.mesh, top, size, first_new_id(state.mesh, self.next_id), self.axisymmetric)
            except ValueError as exc:
                outcome = str(exc)
            else:
                state = with_new_material(state, layer.mesh)
                wall_side = np.intersect1d(layer.new_rows, layer.mesh.boundary_nodes(WALL))
                corner = layer.surface_rows[-1]
                for name in state.nodal:
                    if name.startswith("contact_active"):
                        state.nodal[name][wall_side] = state.nodal[name][corner]
                self.particles = layer.mesh     # old triangles keep their rows: the tracers stay where they are
                outcome = (layer.volume, int(layer.mesh.particle_id.max()) + 1)
        outcome = self.comm.bcast(outcome, root=0)
        if isinstance(outcome, str):
            raise SimulationError(f"filling: cannot place a layer up to {top:.6g} m: {outcome}")
        volume, self.next_id = outcome
        self._install(state)
        self.ledger.inflow += volume
        return volume

    def _install(self, state: ParticleState | None) -> dict:
        """Replace the step by one built on rank 0's `self.particles` and load `state` (rank 0's, made for
        them) into it (collective); returns the wall-clock seconds of distribute, build and load."""
        clock = time.perf_counter
        t0 = clock()
        _accumulate(self.retired_step_timings, self.step.timings.as_dict())
        self.step.destroy()
        self.bundle = to_dolfinx_mesh(self.comm, self.particles)
        t1 = clock()
        self.step = self.build_step(self.bundle)
        t2 = clock()
        load_state(self.step, self.bundle, state)
        self.loaded_state = state
        self.steps_since_remesh = 0
        self.shape_after_remesh = self.cell_shapes()
        return {"distribute": t1 - t0, "build": t2 - t1, "load": clock() - t2}


def _accumulate(total: dict, part: dict) -> None:
    for key, value in part.items():
        total[key] = total.get(key, 0) + value
