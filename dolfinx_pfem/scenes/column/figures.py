"""The column's figures (PNG, matplotlib with the Agg backend): the material boundary at the output times, the
runout and height against time, and the final deposit's pressure (compression positive, kPa). Collective: the
deposit is gathered to rank 0, which draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.tri import Triangulation

from dolfinx_pfem.plots import gather_soup, plt, save


def draw(outdir: Path, case, domain, history, outlines, summary) -> list[str]:
    """Deposit profiles, runout vs time and the final deposit's pressure; returns the file names (every rank)."""
    step = domain.step
    soup = gather_soup(step, nodal_values=-step.nodal_pressure())
    names = []
    if domain.comm.rank == 0:
        names.append(_profiles_figure(outdir / "deposit_profiles.png", case, outlines, summary))
        names.append(_runout_figure(outdir / "runout.png", case, history, summary))
        names.append(_pressure_figure(outdir / "deposit_pressure.png", case, soup, summary))
    return domain.comm.bcast(names, root=0)


def _profiles_figure(path, case, outlines, summary):
    col = case.column
    count = min(len(outlines), 7)
    picks = sorted(set(np.linspace(0, len(outlines) - 1, count).round().astype(int)))
    cmap = plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for k, index in enumerate(picks):
        t, segments = outlines[index]
        colour = cmap(k / max(len(picks) - 1, 1))
        ax.add_collection(LineCollection(segments, colors=[colour], linewidths=1.4))
        ax.plot([], [], color=colour, label=f"t = {t:.3g} s")
    empirical = summary["empirical_runout_normalised"]
    for value, style in ((empirical["low"], ":"), (empirical["high"], "--")):
        ax.axvline(col.width * (1.0 + value), color="0.4", ls=style, lw=0.8)
    ax.plot([], [], color="0.4", ls=":", lw=0.8, label="empirical runout range")
    ax.axhline(0.0, color="k", lw=2)
    ax.axvline(0.0, color="k", lw=2)
    ax.set_xlim(-0.02 * col.width, 1.1 * max(summary["runout_m"], col.width * (1.0 + empirical["high"])))
    ax.set_ylim(-0.02 * col.height, 1.08 * col.height)
    ax.set_aspect("equal")
    ax.set_xlabel("r [m]" if case.model == "axisymmetric" else "x [m]")
    ax.set_ylabel("y [m]")
    m = case.material
    law = f"b1 = {m.friction:g}" if m.law == "drucker_prager" else f"μ(I): μs = {m.mu_static:g}, μ2 = {m.mu_dynamic:g}"
    ax.set_title(f"{case.name}: material boundary (a = {summary['aspect_ratio']:.3g}, {law},"
                 f" μ_floor = {col.floor_friction:g})", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    return save(fig, path)


def _runout_figure(path, case, history, summary):
    col = case.column
    t = np.array([0.0] + [row["time_s"] for row in history])
    front = np.array([col.width] + [row["front_m"] for row in history])
    height = np.array([col.height] + [row["height_m"] for row in history])
    energy = np.array([row["kinetic_energy_j"] for row in history])
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.5, 6), sharex=True)
    ax1.plot(t, (front - col.width) / col.width, "b.-", ms=3, label="(L − L0)/L0")
    ax1.plot(t, height / col.height, "g.-", ms=3, label="H / H0")
    empirical = summary["empirical_runout_normalised"]
    ax1.axhspan(empirical["low"], empirical["high"], color="0.85", label="empirical final runout")
    ax1.set_ylabel("normalised runout, height")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.semilogy(t[1:], np.maximum(energy, 1e-30), "r.-", ms=3)
    if summary["kinetic_energy_peak_j"] > 0:
        rest_fraction = summary["rest_fraction"]
        ax2.axhline(rest_fraction * summary["kinetic_energy_peak_j"], color="k", lw=0.8, ls=":",
                    label=f"rest threshold ({rest_fraction:g} × peak)")
        ax2.legend(fontsize=8)
    ax2.set_ylabel("kinetic energy [J]" + (" per m" if case.model == "plane_strain" else ""))
    ax2.set_xlabel("time [s]")
    ax2.grid(alpha=0.3)
    state = "at rest" if summary["at_rest"] else summary["stopped_because"].split(":")[0]
    fig.suptitle(f"{case.name}: {state} at t = {summary['time_s']:.3g} s, (L∞ − L0)/L0 = "
                 f"{summary['runout_normalised']:.3g}", fontsize=9)
    return save(fig, path)


def _pressure_figure(path, case, soup, summary):
    vertices, values, _ = soup
    tri = Triangulation(vertices[:, 0], vertices[:, 1], np.arange(vertices.shape[0]).reshape(-1, 3))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    shade = ax.tripcolor(tri, values / 1e3, shading="gouraud", cmap="viridis")
    ax.triplot(tri, color="w", lw=0.15, alpha=0.5)
    fig.colorbar(shade, ax=ax, label="compressive pressure −p [kPa]")
    ax.axhline(0.0, color="k", lw=2)
    ax.axvline(0.0, color="k", lw=2)
    ax.set_aspect("equal")
    ax.set_xlabel("r [m]" if case.model == "axisymmetric" else "x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{case.name}: deposit at t = {summary['time_s']:.3g} s, runout {summary['runout_m']:.3g} m",
                 fontsize=9)
    return save(fig, path)
