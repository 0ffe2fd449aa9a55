"""The mill's figures (PNG, matplotlib with the Agg backend; rank 0 draws): the torques against time and the drum's
angle, the charge's fields at the snapshots (paper Figs. 13-16, 19), and the mill studies' power and torque
figures (Figs. 17, 20).

Torques are the motor's driving torque, N·m for the full drum depth, counter-clockwise positive; powers W.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.tri import Triangulation

from dolfinx_pfem.plots import plt, save
from dolfinx_pfem.scenes.mill.report import TORQUES, read_series


def draw(outdir: Path, case, history: list[dict], snapshots: list[dict], summary: dict) -> list[str]:
    """The mill's figures into `outdir`; returns their file names. The torques against the drum's angle need rows
    in the measured revolution, which a run stopped before it (a stop signal) has not."""
    measured = any(row["time_s"] >= summary["measured_from_s"] - 1e-9 for row in history)
    return [_torque_time(outdir / "torque_time.png", history, summary),
            *([_torque_angle(outdir / "torque_angle.png", history, summary)] if measured else []),
            _fields(outdir / "mill_fields.png", case, snapshots)]


def _series(history, key):
    return np.array([row[key] for row in history], dtype=float)


def _torque_time(path: Path, history, summary) -> str:
    """Fig. 15: the three torques against time over the ramp, the transient and the measured revolution."""
    t = _series(history, "time_s")
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.axvspan(0.0, summary["ramp_end_s"], color="0.92", label="speed ramp")
    ax.axvspan(summary["measured_from_s"], t[-1], color="#e0ecf8", label="measured revolution")
    for key, label in TORQUES.items():
        ax.plot(t, _series(history, key), lw=1.0, label=label)
    ax.axhline(summary["mean_torque_nm"], color="k", ls="--", lw=0.8,
               label=f"mean {summary['mean_torque_nm']:.3g} N·m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("driving torque (N·m)")
    ax.set_title(f"mill at {100 * summary['speed_fraction']:.0f} % of critical speed")
    ax.legend(fontsize=8, loc="lower right")
    return save(fig, path, dpi=120)


def _torque_angle(path: Path, history, summary) -> str:
    """Fig. 16: the torques over the measured revolution against the drum's angle."""
    rows = [row for row in history if row["time_s"] >= summary["measured_from_s"] - 1e-9]
    angle = np.degrees(np.array([row["drum_angle_rad"] for row in rows]))
    angle -= angle[0]
    fig, ax = plt.subplots(figsize=(8, 4))
    for key, label in TORQUES.items():
        ax.plot(angle, [row[key] for row in rows], lw=1.0, label=label)
    ax.axhline(summary["mean_torque_nm"], color="k", ls="--", lw=0.8, label="mean (tractions)")
    ax.set_xlabel("drum angle in the measured revolution (°)")
    ax.set_ylabel("driving torque (N·m)")
    ax.set_xlim(0, max(360.0, angle[-1]))
    ax.set_title(f"steady revolution: torque period {summary['torque_period_s']:.3g} s, "
                 f"lifter passage {summary['lifter_period_s']:.3g} s")
    ax.legend(fontsize=8)
    return save(fig, path, dpi=120)


def _drum_outline(ax, case, lifter_centres: np.ndarray) -> None:
    mill = case.mill
    radius = 0.5 * mill.diameter
    phi = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(radius * np.cos(phi), radius * np.sin(phi), color="k", lw=0.8)
    for centre in lifter_centres:
        ax.add_patch(plt.Circle(tuple(centre), 0.5 * mill.lifter_diameter, color="0.4"))


def _fields(path: Path, case, snapshots) -> str:
    """Figs. 13, 14, 19: speed, pressure (compression positive) and plastic factor α at the snapshots."""
    rows = [("speed_m_s", "speed (m/s)", "viridis", False, 1.0),
            ("pressure_pa", "pressure (kPa)", "magma_r", False, 1e-3),
            ("plastic_factor", "plastic factor α", "coolwarm", True, 1.0)]
    radius = 0.5 * case.mill.diameter
    fig, axes = plt.subplots(len(rows), len(snapshots), figsize=(3.2 * len(snapshots), 3.0 * len(rows)),
                             squeeze=False)
    for j, snap in enumerate(snapshots):
        tri = Triangulation(snap["points"][:, 0], snap["points"][:, 1], snap["triangles"])
        for i, (key, label, cmap, cellwise, scale) in enumerate(rows):
            ax = axes[i, j]
            values = snap[key] * scale
            if cellwise:
                art = ax.tripcolor(tri, facecolors=values, cmap=cmap, vmin=0.0, vmax=1.0)
            else:
                art = ax.tripcolor(tri, values, shading="gouraud", cmap=cmap)
            _drum_outline(ax, case, snap["lifter_centres"])
            for x, y, rod_radius in snap.get("rods", ()):
                ax.add_patch(plt.Circle((x, y), rod_radius, facecolor="0.75", edgecolor="k", lw=0.5))
            ax.set_aspect("equal")
            ax.set_xlim(-1.05 * radius, 1.05 * radius)
            ax.set_ylim(-1.05 * radius, 1.05 * radius)
            ax.set_xticks([])
            ax.set_yticks([])
            fig.colorbar(art, ax=ax, shrink=0.8, label=label)
            if i == 0:
                ax.set_title(f"t = {snap['time_s']:.2f} s")
    return save(fig, path, dpi=110)


def speed_figures(outdir: Path, name: str, runs: list[tuple]) -> list[str]:
    """Fig. 17: mean power against the speed (three torque estimates times ω, and the angle-of-repose estimate),
    and the steady revolution's traction torque against the drum angle at every speed. `runs` holds
    (speed_fraction, summary, run directory); returns the file names written into `outdir`."""
    runs = sorted((r for r in runs if r[1]), key=lambda r: r[0])
    if not runs:
        return []
    percent = np.array([100.0 * value for value, _, _ in runs])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for key, label in TORQUES.items():
        power = [s.get(key, float("nan")) * s["omega_rad_s"] for _, s, _ in runs]
        ax.plot(percent, power, "o-", label=f"{label} × ω")
    ax.plot(percent, [s.get("power_repose_w", float("nan")) for _, s, _ in runs], "k^--",
            label="M g d_c sin θ_r × ω (angle of repose)")
    ax.set_xlabel("drum speed (% of critical)")
    ax.set_ylabel("mean power over the measured revolution (W)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{name}: mean power vs speed (Fig. 17)", fontsize=10)
    power_name = save(fig, outdir / f"{name}_power.png")

    fig, ax = plt.subplots(figsize=(8, 4))
    for value, summary, rundir in runs:
        try:
            rows = read_series(Path(rundir) / "timeseries.csv")
        except (OSError, KeyError, ValueError):
            continue
        steady = rows["time_s"] >= summary["measured_from_s"] - 1e-9
        angle = np.degrees(rows["drum_angle_rad"][steady])
        ax.plot(angle - angle[0], rows["torque_tractions_nm"][steady], lw=1.0, label=f"{100 * value:.0f} %")
    ax.set_xlabel("drum angle in the measured revolution (°)")
    ax.set_ylabel("driving torque, contact tractions (N·m)")
    ax.legend(fontsize=8, title="speed")
    ax.grid(alpha=0.3)
    return [power_name, save(fig, outdir / f"{name}_torque_angle.png", dpi=120)]


def rods_figures(outdir: Path, name: str, runs: list[tuple]) -> list[str]:
    """Fig. 20: the traction torque over time without and with rods (`runs`: (0 or 1, summary, run directory)),
    the measured revolution's mean marked; returns the file name written into `outdir`."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for value, summary, rundir in sorted((r for r in runs if r[1]), key=lambda r: r[0]):
        try:
            rows = read_series(Path(rundir) / "timeseries.csv")
        except (OSError, KeyError, ValueError):
            continue
        label = f"{summary.get('rods', 0)} rods" if value else "no rods"
        line, = ax.plot(rows["time_s"], rows["torque_tractions_nm"], lw=0.8,
                        label=f"{label}: mean {summary['mean_torque_nm']:.3g} N·m, {summary['mean_power_w']:.3g} W")
        ax.hlines(summary["mean_torque_nm"], summary["measured_from_s"], rows["time_s"][-1], color=line.get_color(),
                  ls="--", lw=1.2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("driving torque, contact tractions (N·m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{name}: torque with and without rods (Fig. 20)", fontsize=10)
    return [save(fig, outdir / f"{name}_torque.png", dpi=120)]
