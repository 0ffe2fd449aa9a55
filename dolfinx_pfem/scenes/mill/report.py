"""Mill results from a run's time series: the steady revolution's means, the torque's oscillation period, the
torque-arm estimate from the dynamic angle of repose, and a study's row of a run (`figures` draws them).

Torques are the motor's driving torque, N·m for the full drum depth, counter-clockwise positive; powers W.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dolfinx_pfem.analytic import repose_torque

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


def batch_standard_error(t: np.ndarray, values: np.ndarray, batch: float) -> tuple[float, int]:
    """The standard error of the time mean of `values` over [t0, t_end] by batch means: the window cut into
    whole batches of `batch` seconds (the last partial one dropped), SE = std(batch means)/√n with n − 1
    degrees of freedom; (nan, n) for fewer than two batches. Batches as long as the signal's period are nearly
    independent, which is what makes √n right."""
    if t.size < 2 or not np.isfinite(batch) or batch <= 0:
        return float("nan"), 0
    count = int(np.floor((t[-1] - t[0]) / batch + 1e-9))
    if count < 2:
        return float("nan"), count
    means = []
    for k in range(count):
        inside = (t >= t[0] + k * batch - 1e-12) & (t <= t[0] + (k + 1) * batch + 1e-12)
        means.append(_time_mean(t[inside], values[inside]))
    return float(np.std(means, ddof=1) / np.sqrt(count)), count


def power_standard_error(t: np.ndarray, power: np.ndarray, period: float, lifter_period: float) -> dict:
    """The mean power's standard error (W) over the measured window: batches of one revolution when two or
    more were measured, else of one lifter passage (the torque's forcing period)."""
    revolutions = (t[-1] - t[0]) / period if t.size > 1 else 0.0
    batch = period if revolutions >= 2.0 - 1e-9 else lifter_period
    error, count = batch_standard_error(t, power, batch)
    return {"mean_power_standard_error_w": error, "power_batches": count, "power_batch_s": batch}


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
    scatter = power_standard_error(t, column["torque_tractions_nm"] * column["drum_speed_rad_s"], plan["period_s"],
                                   lifter_period)
    return {
        "measured_from_s": plan["measured_from_s"],
        "measured_revolutions": duration / plan["period_s"],
        "mean_torque_nm": tractions,
        "mean_power_w": power,
        **scatter,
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


# --------------------------------------------------------------------------------------------------- studies
#: The headline numbers of one mill run in a study's table (mill-speed), from its summary.
STUDY_COLUMNS = ("mean_power_w", "mean_power_standard_error_w", "mean_torque_nm", *TORQUES, "energy_vs_tractions_rel",
                 "lever_arm_vs_tractions_rel",
                 "repose_angle_deg", "power_repose_w", "torque_period_over_lifter_period",
                 "lifter_band_period_over_lifter_period", "lifter_band_amplitude_share", "volume_change_rel",
                 "volume_drift_rel", "max_penetration_m", "rods", "rods_mass_kg", "rods_wall_penetration_rel",
                 "time_s", "wall_time_per_simulated_s")


def study_row(summary: dict) -> dict:
    """A study table's row of a mill run (NaN where the run left no summary)."""
    values = {key: summary.get(key) for key in STUDY_COLUMNS}
    return {key: float("nan") if value is None else float(value) for key, value in values.items()}


def read_series(path: Path) -> dict:
    """A run's timeseries.csv as columns of floats."""
    table = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.atleast_1d(table[name]).astype(float) for name in table.dtype.names}
