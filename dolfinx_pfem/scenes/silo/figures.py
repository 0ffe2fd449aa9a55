"""The silo's figures (PNG, matplotlib with the Agg backend): the confinement's fields, wall pressure and
settling, the discharge's rate, speed and wall pressures, and from the run's files the marker layers, their
paths, the velocity fields and the revolved 3-D view. Collective where they take the step (its data is gathered
to rank 0, which draws); rank 0 only otherwise.

Pressures are drawn positive in compression (kPa); heights in m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.tri import Triangulation

from dolfinx_pfem.analytic import hydrostatic_pressure, janssen_wall_pressure
from dolfinx_pfem.plots import gather_soup, mirrored_triangulation, plt, save
from dolfinx_pfem.render3d import revolved_view
from dolfinx_pfem.scenes.silo.filling import Filling
from dolfinx_pfem.scenes.silo.report import (read_markers, read_snapshot, snapshot_files, snapshot_indices,
                                             symmetry_copies, volume_unit)


def confinement(outdir: Path, case, step, history, profiles, summary) -> list[str]:
    """Figures of the confinement stage; returns the written file names (on every rank)."""
    axisymmetric = case.model == "axisymmetric"
    pressure = gather_soup(step, nodal_values=-step.nodal_pressure())
    alpha = gather_soup(step, cell_values=step.plastic_factor.x.array)
    names = []
    if step.comm.rank == 0:
        names.append(_field_figure(outdir / "pressure_field.png", pressure[0], pressure[1] / 1e3, axisymmetric,
                                   "compressive pressure −p [kPa]", "viridis", case))
        names.append(_field_figure(outdir / "plastic_factor.png", alpha[0], alpha[2], axisymmetric,
                                   "plastic factor α (1 elastic, 0 fully plastic)", "magma", case, cellwise=True))
        names.append(_wall_pressure_figure(outdir / "wall_pressure.png", case, profiles, summary))
        names.append(_settling_figure(outdir / "settling.png", history))
    return step.comm.bcast(names, root=0)


def _field_figure(path, vertices, values, mirror, label, cmap, case, cellwise=False):
    tri, copies = mirrored_triangulation(vertices, mirror)
    fig, ax = plt.subplots(figsize=(5.5, 6.5))
    if cellwise:
        shade = ax.tripcolor(tri, facecolors=np.tile(values, copies), cmap=cmap, vmin=0.0, vmax=1.0)
    else:
        shade = ax.tripcolor(tri, np.tile(values, copies), shading="gouraud", cmap=cmap)
    fig.colorbar(shade, ax=ax, label=label)
    radius = 0.5 * case.silo.diameter
    outlet = 0.5 * case.silo.outlet_diameter
    left = -radius if mirror else 0.0
    ax.plot([left, left], [0, 1.15 * case.silo.fill_height], "k-", lw=2)
    ax.plot([radius, radius], [0, 1.15 * case.silo.fill_height], "k-", lw=2)
    ax.plot([left, -outlet if mirror else 0.0], [0, 0], "k-", lw=3)
    ax.plot([outlet, radius], [0, 0], "k-", lw=3)
    ax.plot([-outlet if mirror else 0.0, outlet], [0, 0], "k:", lw=2, label="closed gate")
    ax.set_aspect("equal")
    ax.set_xlabel("r [m]" if mirror else "x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"{case.name}: end of confinement")
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def _wall_pressure_figure(path, case, profiles, summary):
    rho_g = case.material.density * case.gravity
    height = summary["settled_height_m"]
    K = summary["lateral_pressure_ratio"]
    fig, ax = plt.subplots(figsize=(5.5, 6))
    t, z, wall, material = profiles[-1]
    depth = np.clip(height - z, 0.0, None)
    mu, hydraulic_radius = summary["wall_friction"], summary["hydraulic_radius_m"]
    ax.plot(wall / 1e3, z, "b.-", label="wall pressure (contact pressure)")
    ax.plot(material / 1e3, z, "g--", label="material pressure −p at the wall")
    ax.plot(janssen_wall_pressure(depth, rho_g, K, mu, hydraulic_radius) / 1e3, z, "k-", lw=1,
            label=f"Janssen, μ_wall = {mu:g}, K = {K:.3f} (measured)")
    ax.plot(hydrostatic_pressure(depth, rho_g) / 1e3, z, "k:", lw=1, label="vertical stress ρ g (H − z)")
    ax.set_xlabel("pressure [kPa] (compression positive)")
    ax.set_ylabel("height z [m]")
    ax.set_title(f"{case.name}: wall pressure at t = {t:.3g} s (confinement)")
    ax.set_ylim(0, 1.05 * height)
    ax.set_xlim(left=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def _settling_figure(path, history):
    t = np.array([row["time_s"] for row in history])
    energy = np.array([row["kinetic_energy_j"] for row in history])
    load = np.array([row["bottom_force_n"] / max(row["weight_n"], 1e-300) for row in history])
    wall = np.array([row["wall_friction_force_n"] / max(row["weight_n"], 1e-300) for row in history])
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 5.5), sharex=True)
    ax1.semilogy(t, np.maximum(energy, 1e-30), "r.-")
    ax1.set_ylabel("kinetic energy [J]")
    ax1.grid(alpha=0.3)
    ax2.plot(t, load, "b.-", label="floor")
    ax2.plot(t, wall, "g.-", label="wall (friction)")
    ax2.plot(t, load + wall, "k-", lw=1, label="floor + wall")
    ax2.axhline(1.0, color="k", lw=0.5, ls=":")
    ax2.set_ylabel("vertical load / weight")
    ax2.legend(fontsize=8)
    ax2.set_xlabel("time [s]")
    ax2.grid(alpha=0.3)
    fig.suptitle("filling (gravity ramped) and settling behind the closed gate")
    return save(fig, path)


def discharge(outdir: Path, case, history, profiles, summary) -> list[str]:
    """Figures of the discharge (rank 0 draws): the whole silo's discharged volume against the Beverloo band,
    maximum velocity (paper Fig. 8), and wall and material pressure along the wall at the opening and during the
    flow (Fig. 10). `history` rows are the solved domain's (`report.symmetry_copies` of it make the silo)."""
    opening = Filling.of(case).opening_time
    after = [row for row in history if row["time_s"] >= opening - 1e-9]
    if len(after) < 2:
        return []
    names = []
    copies, unit = symmetry_copies(case.model), volume_unit(case)
    t = np.array([row["time_s"] for row in after])
    out = copies * np.array([row["discharged_volume_m3"] for row in after])
    low, high = summary["beverloo_band_m3_s"]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.plot(t, out, "b.-", label="discharged (outlet sink)")
    ax.fill_between(t, low * (t - opening), high * (t - opening), color="0.8", label="Beverloo band, from the opening")
    rate = summary["volume_flow_rate_m3_s"]
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"discharged volume [{unit}]")
    ax.set_title(f"{case.name}: steady rate {rate:.3g} {unit}/s; Beverloo {low:.3g}–{high:.3g}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    names.append(save(fig, outdir / "discharge.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([row["time_s"] for row in history], [row["max_velocity_m_s"] for row in history], "r.-")
    ax.axvline(opening, color="k", lw=0.8, ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("maximum velocity [m/s]")
    ax.set_title("maximum material velocity (the gate opens at the dotted line)")
    ax.grid(alpha=0.3)
    names.append(save(fig, outdir / "max_velocity.png"))

    chosen = [p for p in profiles if p[0] >= opening - 1e-9]
    chosen = [chosen[i] for i in np.unique(np.linspace(0, len(chosen) - 1, min(5, len(chosen))).astype(int))]
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 5.5), sharey=True)
    for (time_s, z, wall, material), colour in zip(chosen, plt.cm.viridis(np.linspace(0, 0.9, len(chosen)))):
        volume = copies * np.interp(time_s, [row["time_s"] for row in history],
                                    [row["discharged_volume_m3"] for row in history])
        label = f"t = {time_s:.2f} s, {volume:.3g} {unit} out"
        left.plot(material / 1e3, z, color=colour, label=label)
        right.plot(wall / 1e3, z, color=colour, label=label)
    left.set_xlabel("material pressure −p at the wall [kPa]")
    right.set_xlabel("wall pressure (contact) [kPa]")
    left.set_ylabel("height z [m]")
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.set_xlim(left=0)
    right.legend(fontsize=7)
    fig.suptitle(f"{case.name}: pressures along the wall, at the opening and during the discharge")
    names.append(save(fig, outdir / "wall_pressure_discharge.png"))
    return names


def markers(outdir: Path, case, volumes, positions, snapshots) -> list[str]:
    """Marker layers at the snapshot volumes (paper Figs. 3, 5, 6: 1, 5, 10, 15, 17, 20 m³ of 20 m³); rank 0.

    `volumes` (T,) the whole silo's discharged volume per output row, `positions` (T, levels, per level, 2),
    `snapshots` [(target volume, row)] from `report.snapshot_indices`. The initial heights of the 2nd and
    4th levels are drawn dotted red, as in the paper.
    """
    if not snapshots:
        return []
    radius = 0.5 * case.silo.diameter
    first = snapshots[0][1]
    fig, axes = plt.subplots(1, len(snapshots), figsize=(2.2 * len(snapshots) + 1, 5), sharey=True)
    for ax, (target, row) in zip(np.atleast_1d(axes), snapshots):
        for k in (1, 3):
            if k < positions.shape[1]:
                ax.axhline(np.nanmean(positions[first, k, :, 1]), color="r", lw=0.8, ls=":")
        for line in positions[row]:
            ax.plot(line[:, 0], line[:, 1], "b-", lw=1)
        ax.set_xlim(0, radius)
        ax.set_ylim(-0.1 * case.silo.fill_height, 1.05 * case.silo.fill_height)
        ax.set_aspect("equal")
        ax.set_title(f"{volumes[row]:.3g} {volume_unit(case)}", fontsize=9)
        ax.set_xlabel("r [m]" if case.model == "axisymmetric" else "x [m]")
    np.atleast_1d(axes)[0].set_ylabel("height [m]")
    fig.suptitle(f"{case.name}: marker layers during the discharge")
    return [save(fig, outdir / "markers.png")]


def marker_trajectories(outdir: Path, case, positions, snapshots, opening_row: int, every: int = 5) -> list[str]:
    """Paper Fig. 4: the odd levels (1st, 3rd, ... from the bottom), every `every`-th marker's path from the opening
    (grey), and the level through those markers at each snapshot (blue line, black dots); rank 0."""
    if not snapshots:
        return []
    radius = 0.5 * case.silo.diameter
    fig, ax = plt.subplots(figsize=(4.5, 6.5))
    chosen = np.arange(0, positions.shape[2], every)
    for level in range(0, positions.shape[1], 2):
        paths = positions[opening_row:, level, chosen]          # (T, markers, 2)
        for k in range(chosen.size):
            ax.plot(paths[:, k, 0], paths[:, k, 1], color="0.6", lw=0.6)
        for _, row in [(None, opening_row)] + list(snapshots):
            points = positions[row, level, chosen]
            ax.plot(points[:, 0], points[:, 1], "b-", lw=0.9)
            ax.plot(points[:, 0], points[:, 1], "k.", ms=3)
    ax.set_xlim(0, radius)
    ax.set_ylim(-0.05 * case.silo.fill_height, 1.05 * case.silo.fill_height)
    ax.set_aspect("equal")
    ax.set_xlabel("r [m]" if case.model == "axisymmetric" else "x [m]")
    ax.set_ylabel("height [m]")
    ax.set_title(f"{case.name}: odd levels at the opening and the snapshots,\nevery {every}th marker's path (grey)",
                 fontsize=9)
    return [save(fig, outdir / "marker_trajectories.png")]


def velocity_fields(outdir: Path, case, fields, threshold: float = 0.1) -> list[str]:
    """Paper Fig. 7: material faster than `threshold` (m/s) dark, slower light, at each snapshot; rank 0.

    `fields`: [(the whole silo's discharged volume, vertices (n, 2), triangles (m, 3), speed (n,))].
    """
    if not fields:
        return []
    mirror = case.model == "axisymmetric"
    fig, axes = plt.subplots(1, len(fields), figsize=(2.6 * len(fields) + 1, 5), sharey=True)
    for ax, (volume, vertices, triangles, speed) in zip(np.atleast_1d(axes), fields):
        if mirror:
            vertices = np.concatenate([vertices, vertices * [-1.0, 1.0]])
            triangles = np.concatenate([triangles, triangles + speed.size])
            speed = np.concatenate([speed, speed])
        tri = Triangulation(vertices[:, 0], vertices[:, 1], triangles)
        top = max(float(speed.max()), threshold) * 1.01 + 1e-12
        ax.tricontourf(tri, speed, levels=[0.0, threshold, top], colors=["#f2e6c9", "#3b2a1a"])
        ax.set_aspect("equal")
        ax.set_title(f"{volume:.3g} {volume_unit(case)}", fontsize=9)
        ax.set_xlabel("r [m]" if mirror else "x [m]")
    np.atleast_1d(axes)[0].set_ylabel("height [m]")
    fig.suptitle(f"{case.name}: speed above {threshold:g} m/s dark, below light")
    return [save(fig, outdir / "velocity_fields.png")]


def from_run_files(outdir: Path, case) -> list[str]:
    """Marker layers, marker trajectories, velocity fields at the snapshots and the revolved 3-D view of the last
    snapshot, from the run's files (rank 0 only), labelled with the whole silo's discharged volume; returns the
    written file names."""
    silo = case.silo
    times, volumes, positions = read_markers(outdir / "markers.csv")
    volumes = symmetry_copies(case.model) * volumes
    opening = min(int(np.searchsorted(times, Filling.of(case).opening_time * (1 - 1e-9))), times.size - 1)
    snapshots = snapshot_indices(volumes, opening) if volumes[-1] > volumes[opening] else []
    names = markers(outdir, case, volumes, positions, snapshots)
    names += marker_trajectories(outdir, case, positions, snapshots, opening)
    files = snapshot_files(outdir)
    if len(files) != times.size:        # no field snapshots (`[output] fields = false`) or an incomplete run
        return names
    fields = [(volumes[row], *read_snapshot(files[row])) for _, row in snapshots]
    names += velocity_fields(outdir, case, fields)
    vertices, triangles, speed = read_snapshot(files[-1])
    title = f"{case.name}: t = {times[-1]:.3g} s, {volumes[-1]:.3g} {volume_unit(case)} discharged"
    view = revolved_view(outdir / "silo_3d.png", vertices, triangles, speed, "speed [m/s]",
                         case.model == "axisymmetric", title,
                         wall_radius=0.5 * silo.diameter, wall_height=silo.fill_height)
    return names + ([view] if view else [])
