"""Mill results from a run's time series and snapshots: the steady revolution's means, the torque's oscillation
period, the torque-arm estimate from the dynamic angle of repose, and the figures (paper Figs. 13-16, 19).

Torques are the motor's driving torque, N·m for the full drum depth, counter-clockwise positive; powers W.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

from dolfinx_pfem.analytic import repose_torque  # noqa: E402

TORQUES = {"torque_tractions_nm": "contact tractions", "torque_energy_nm": "energy balance",
           "torque_lever_arm_nm": "lever arm M g x_cm"}


def _time_mean(t: np.ndarray, values: np.ndarray) -> float:
    """Trapezoidal time average of samples, ignoring NaN samples."""
    ok = np.isfinite(values)
    t, values = t[ok], values[ok]
    if t.size < 2 or t[-1] <= t[0]:
        return float(np.mean(values)) if values.size else float("nan")
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def dominant_period(t: np.ndarray, values: np.ndarray, shortest_cycles: float = 1.5) -> float:
    """Period of the strongest oscillation of uniformly sampled `values` (s): the peak of the Hann-windowed,
    64× zero-padded periodogram of the linearly detrended signal, above `shortest_cycles` cycles per window."""
    if t.size < 8:
        return float("nan")
    duration = t[-1] - t[0]
    detrended = values - np.polyval(np.polyfit(t, values, 1), t)
    padded = 64 * t.size
    spectrum = np.abs(np.fft.rfft(detrended * np.hanning(t.size), n=padded))
    frequency = np.fft.rfftfreq(padded, d=duration / (t.size - 1))
    band = frequency > shortest_cycles / duration
    if not band.any():
        return float("nan")
    return float(1.0 / frequency[band][np.argmax(spectrum[band])])


def band_period(t: np.ndarray, values: np.ndarray, period: float, width: float = 0.25) -> tuple[float, float]:
    """The strongest oscillation of `values` with a period within ±`width` of `period` (s), as (its period,
    its amplitude over the dominant one's), from the same periodogram as `dominant_period`."""
    if t.size < 8 or not np.isfinite(period):
        return float("nan"), float("nan")
    duration = t[-1] - t[0]
    detrended = values - np.polyval(np.polyfit(t, values, 1), t)
    padded = 64 * t.size
    spectrum = np.abs(np.fft.rfft(detrended * np.hanning(t.size), n=padded))
    frequency = np.fft.rfftfreq(padded, d=duration / (t.size - 1))
    band = (frequency > 1.0 / ((1.0 + width) * period)) & (frequency < 1.0 / ((1.0 - width) * period))
    usable = frequency > 1.5 / duration
    if not band.any() or not usable.any():
        return float("nan"), float("nan")
    k = np.argmax(np.where(band, spectrum, -np.inf))
    return float(1.0 / frequency[k]), float(spectrum[k] / spectrum[usable].max())


def steady_revolution(history: list[dict], plan: dict, lifters: int, mass: float, gravity: float,
                      rest_centroid_distance: float) -> dict:
    """Means over the measured revolution (rows from `plan["measured_from_s"]` on) and the checks on them."""
    rows = [row for row in history if row["time_s"] >= plan["measured_from_s"] - 1e-9]
    t = np.array([row["time_s"] for row in rows])
    column = {key: np.array([row[key] for row in rows], dtype=float)
              for key in (*TORQUES, "drum_speed_rad_s", "repose_angle_deg")}
    rigid_share = np.array([row.get("rigid_bulk_plastic_share", np.nan) for row in rows], dtype=float)
    rigid_share_mean = float(np.nanmean(rigid_share)) if np.any(np.isfinite(rigid_share)) else float("nan")
    means = {key: _time_mean(t, column[key]) for key in TORQUES}
    tractions = means["torque_tractions_nm"]
    power = _time_mean(t, column["torque_tractions_nm"] * column["drum_speed_rad_s"])
    repose = _time_mean(t, column["repose_angle_deg"])
    torque_repose = repose_torque(mass, gravity, rest_centroid_distance, repose)
    period = dominant_period(t, column["torque_tractions_nm"])
    lifter_period = plan["period_s"] / lifters if lifters else float("nan")
    band, band_share = band_period(t, column["torque_tractions_nm"], lifter_period)
    duration = float(t[-1] - t[0]) if t.size else 0.0
    return {
        "measured_from_s": plan["measured_from_s"],
        "measured_revolutions": duration / plan["period_s"],
        "mean_torque_nm": tractions,
        "mean_power_w": power,
        **means,
        "energy_vs_tractions_rel": (means["torque_energy_nm"] - tractions) / abs(tractions),
        "lever_arm_vs_tractions_rel": (means["torque_lever_arm_nm"] - tractions) / abs(tractions),
        "lever_arm_vs_energy_rel": (means["torque_lever_arm_nm"] - means["torque_energy_nm"])
        / abs(means["torque_energy_nm"]),
        "torque_std_nm": float(np.nanstd(column["torque_tractions_nm"])),
        "repose_angle_deg": repose,
        "rigid_bulk_plastic_share": rigid_share_mean,
        "torque_repose_nm": torque_repose,
        "power_repose_w": torque_repose * plan["omega_rad_s"],
        "torque_period_s": period,
        "lifter_period_s": lifter_period,
        "torque_period_over_lifter_period": period / lifter_period,
        "torque_lifter_band_period_s": band,
        "lifter_band_period_over_lifter_period": band / lifter_period,
        "lifter_band_amplitude_share": band_share,
    }


def figures(outdir: Path, case, history: list[dict], snapshots: list[dict], summary: dict) -> list[str]:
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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path.name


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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path.name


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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


# --------------------------------------------------------------------------------------------------- studies
#: The headline numbers of one mill run in a study's table (mill-speed), from its summary.
STUDY_COLUMNS = ("mean_power_w", "mean_torque_nm", *TORQUES, "energy_vs_tractions_rel", "lever_arm_vs_tractions_rel",
                 "repose_angle_deg", "power_repose_w", "torque_period_over_lifter_period",
                 "lifter_band_period_over_lifter_period", "lifter_band_amplitude_share", "volume_change_rel",
                 "volume_drift_rel", "max_penetration_m", "rods", "rods_mass_kg", "rods_wall_penetration_rel",
                 "time_s", "wall_time_per_simulated_s")


def study_row(summary: dict) -> dict:
    """A study table's row of a mill run (NaN where the run left no summary)."""
    values = {key: summary.get(key) for key in STUDY_COLUMNS}
    return {key: float("nan") if value is None else float(value) for key, value in values.items()}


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
    fig.tight_layout()
    power_name = f"{name}_power.png"
    fig.savefig(outdir / power_name, dpi=130)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for value, summary, rundir in runs:
        try:
            rows = _read_series(Path(rundir) / "timeseries.csv")
        except (OSError, KeyError, ValueError):
            continue
        steady = rows["time_s"] >= summary["measured_from_s"] - 1e-9
        angle = np.degrees(rows["drum_angle_rad"][steady])
        ax.plot(angle - angle[0], rows["torque_tractions_nm"][steady], lw=1.0, label=f"{100 * value:.0f} %")
    ax.set_xlabel("drum angle in the measured revolution (°)")
    ax.set_ylabel("driving torque, contact tractions (N·m)")
    ax.legend(fontsize=8, title="speed")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    torque_name = f"{name}_torque_angle.png"
    fig.savefig(outdir / torque_name, dpi=120)
    plt.close(fig)
    return [power_name, torque_name]


def rods_figures(outdir: Path, name: str, runs: list[tuple]) -> list[str]:
    """Fig. 20: the traction torque over time without and with rods (`runs`: (0 or 1, summary, run directory)),
    the measured revolution's mean marked; returns the file name written into `outdir`."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for value, summary, rundir in sorted((r for r in runs if r[1]), key=lambda r: r[0]):
        try:
            rows = _read_series(Path(rundir) / "timeseries.csv")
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
    fig.tight_layout()
    file = f"{name}_torque.png"
    fig.savefig(outdir / file, dpi=120)
    plt.close(fig)
    return [file]


def _read_series(path: Path) -> dict:
    """A run's timeseries.csv as columns of floats."""
    table = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.atleast_1d(table[name]).astype(float) for name in table.dtype.names}
