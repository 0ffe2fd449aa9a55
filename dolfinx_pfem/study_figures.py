"""The combined figures of a parameter study (`dolfinx_pfem.studies`), written on rank 0 with Matplotlib (Agg).

One job: from the study's finished runs (their summaries and tables), draw the figures the study's stage calls
for: the mill's through `scenes.mill.figures`; a discharge's marker layers, stagnant fractions and flow rate
against Beverloo's band; a confinement's wall-pressure profiles against the hydrostatic line or Janssen's law.
Matplotlib, NumPy and the scenes are imported when a figure is drawn.
"""

from __future__ import annotations

import math
from pathlib import Path

from dolfinx_pfem.studies import (HYDROSTATIC_BOTTOM_SHARE, Study, float_list, hydrostatic_deviation,
                                  last_wall_profile, level_count, marker_lines, number_at)


def _value_text(study: Study, value: float) -> str:
    if study.key == "material.friction":
        return f"b1 = {value:g}"
    if study.key == "silo.outlet_diameter":
        return f"R = {1000 * value / 2:.0f} mm"
    if study.key == "material.bulk_modulus":
        return f"κ = {value / 1e6:g} MPa"
    if study.key == "silo.fill_layers":
        return f"{int(value)} layers" if value else "gravity ramp"
    return f"{study.key} = {value:g}"


def study_figures(study: Study, outdir: Path, results) -> list[str]:
    """The study's combined figures; returns the written file names (relative to `outdir`)."""
    import matplotlib

    matplotlib.use("Agg")
    done = [r for r in results if r[3] is not None]
    if not done:
        return []
    if study.stage == "mill":
        from dolfinx_pfem.scenes.mill.figures import rods_figures, speed_figures

        runs = [(value, summary, rundir) for _, value, _, summary, rundir in done]
        if study.key == "mill.rods":
            return rods_figures(outdir, study.name, runs)
        return speed_figures(outdir, study.name, runs)
    if study.stage == "discharge":
        names = [_markers_figure(study, outdir, done), _stagnant_figure(study, outdir, done),
                 _flow_rate_figure(study, outdir, done)]
        if study.key == "silo.fill_layers":
            names.append(_design_pressure_figure(study, outdir, done))
        return names
    return [_wall_profiles_figure(study, outdir, done)]


def _save(fig, outdir: Path, name: str) -> str:
    """Lay the figure out, write it to `outdir/name` (130 dpi) and close it; returns `name`."""
    from dolfinx_pfem.plots import save

    return save(fig, outdir / name)


def _outline(ax, case):
    radius, outlet = 0.5 * case.silo.diameter, 0.5 * case.silo.outlet_diameter
    top = 1.1 * case.silo.fill_height
    ax.plot([radius, radius], [0.0, top], "k-", lw=2)
    ax.plot([outlet, radius], [0.0, 0.0], "k-", lw=3)
    ax.plot([0.0, 0.0], [0.0, top], "k-.", lw=0.6)


def _markers_figure(study, outdir, done) -> str:
    import matplotlib.pyplot as plt
    import numpy as np

    from dolfinx_pfem.scenes.silo.report import volume_unit

    silo = done[0][2].silo
    panel = max(1.3, 5.0 * (1.1 * 0.5 * silo.diameter) / (1.15 * silo.fill_height) + 0.35)  # equal-aspect panels
    fig, axes = plt.subplots(1, len(done), figsize=(panel * len(done) + 1.0, 5.6), sharey=True, squeeze=False)
    for ax, (label, value, case, summary, rundir) in zip(axes[0], done):
        first, last, volume = marker_lines(rundir, case.model)
        for k in range(first.shape[0]):
            ax.axhline(np.nanmean(first[k, :, 1]), color="0.6", lw=0.6, ls=":")
        for line in last:
            ax.plot(line[:, 0], line[:, 1], "b-", lw=1.1)
        _outline(ax, case)
        ax.set_xlim(-0.05, 0.5 * case.silo.diameter * 1.05)
        ax.set_ylim(-0.05 * case.silo.fill_height, 1.1 * case.silo.fill_height)
        ax.set_aspect("equal")
        ax.set_title(f"{_value_text(study, value)}\n{volume:.3g} {volume_unit(case)} out", fontsize=9)
        ax.set_xlabel("r [m]" if case.model == "axisymmetric" else "x [m]")
    axes[0][0].set_ylabel("height [m]")
    fig.suptitle(f"{study.name}: marker layers at the end of each run (dotted: initial levels)", fontsize=10)
    return _save(fig, outdir, f"{study.name}_markers.png")


def _level_heights(case, summary) -> list[float]:
    heights = summary.get("marker_heights_m") if summary else None
    if isinstance(heights, list) and len(heights) == level_count(case):
        return [float(h) for h in heights]
    from dolfinx_pfem.scenes.silo.driver import marker_levels

    return marker_levels(case)


def _stagnant_figure(study, outdir, done) -> str:
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 5))
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(done)))
    means = []
    for colour, (label, value, case, summary, rundir) in zip(colours, done):
        fractions = float_list(summary.get("stagnant_fraction"), level_count(case))
        left.plot(fractions, _level_heights(case, summary), "o-", color=colour, label=_value_text(study, value))
        finite = [f for f in fractions if math.isfinite(f)]
        means.append(float(np.mean(finite)) if len(finite) == len(fractions) and finite else float("nan"))
    left.set_xlim(-0.02, 1.02)
    left.set_xlabel("stagnant fraction of the marker level (area-weighted)")
    left.set_ylabel("initial height of the level [m]")
    left.grid(alpha=0.3)
    left.legend(fontsize=8)
    x = [_x_value(study, value) for _, value, *_ in done]
    right.plot(x, means, "ks-")
    right.set_xlabel(_x_label(study))
    right.set_ylabel("mean stagnant fraction over the levels")
    right.set_ylim(-0.02, 1.02)
    right.grid(alpha=0.3)
    fig.suptitle(f"{study.name}: stagnant fraction at the end of the run (0 = all moved, 1 = none moved)",
                 fontsize=10)
    return _save(fig, outdir, f"{study.name}_stagnant.png")


def _x_value(study, value):
    return 1000 * value / 2 if study.key == "silo.outlet_diameter" else value


def _x_label(study):
    return {"material.friction": "b1 (material.friction)", "silo.outlet_diameter": "outlet radius R [mm]",
            "material.bulk_modulus": "bulk modulus κ [Pa]",
            "silo.fill_layers": "layers (0: gravity ramp)"}.get(study.key, study.key)


def _design_pressure_figure(study, outdir, done) -> str:
    """Each run's wall pressure at the opening and its discharge envelope, with EN 1991-4's filling pressure of
    the first run (`scenes.silo.design`)."""
    import matplotlib.pyplot as plt

    from dolfinx_pfem.scenes.silo.report import read_table

    fig, ax = plt.subplots(figsize=(6.0, 6.0))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    en_drawn = False
    for colour, (label, value, case, summary, rundir) in zip(colours, done):
        path = Path(rundir) / "wall_pressure_design.csv"
        if not path.is_file():
            continue
        table = read_table(path)
        ax.plot(table["filling_pa"] / 1e3, table["height_m"], "-", color=colour,
                label=f"{_value_text(study, value)}: at the opening")
        ax.plot(table["discharge_envelope_pa"] / 1e3, table["height_m"], ":", color=colour,
                label=f"{_value_text(study, value)}: discharge envelope")
        if not en_drawn:
            ax.plot(table["en_filling_pa"] / 1e3, table["height_m"], "k--", label="EN 1991-4 filling")
            ax.plot(table["en_discharge_pa"] / 1e3, table["height_m"], "k-.", label="EN 1991-4 discharge")
            en_drawn = True
    ax.set_xlabel("horizontal wall pressure [kPa]")
    ax.set_ylabel("height above the floor [m]")
    ax.legend(fontsize=7)
    return _save(fig, outdir, f"{study.name}_wall_pressure.png")


def _flow_rate_figure(study, outdir, done) -> str:
    import matplotlib.pyplot as plt
    import numpy as np

    from dolfinx_pfem.scenes.silo.report import volume_unit
    from dolfinx_pfem import analytic

    fig, ax = plt.subplots(figsize=(6, 4.5))
    rates = [number_at(summary, "volume_flow_rate_m3_s") for _, _, _, summary, _ in done]
    case0 = done[0][2]
    axisymmetric = case0.model == "axisymmetric"
    beverloo_band = analytic.beverloo_band
    (c_low, c_high), (k_low, k_high) = ((analytic.BEVERLOO_CIRCULAR_C, analytic.BEVERLOO_CIRCULAR_K)
                                        if axisymmetric else (analytic.BEVERLOO_SLOT_C, analytic.BEVERLOO_SLOT_K))
    if study.key == "silo.outlet_diameter":
        diameters = np.array([value for _, value, *_ in done])
        grid = np.linspace(0.8 * diameters.min(), 1.2 * diameters.max(), 60)
        band = np.array([beverloo_band(d, case0.gravity, axisymmetric) for d in grid])
        ax.fill_between(grid, band[:, 0], band[:, 1], color="0.82",
                        label=f"Beverloo band (C {c_low:g}-{c_high:g}, k {k_low:g}-{k_high:g})")
        ax.plot(diameters, rates, "bo-", label="PFEM (steady rate)")
        ax.set_xlabel("outlet diameter D_o = 2R [m]")
    else:
        x = [value for _, value, *_ in done]
        lows = [c.silo.outlet_diameter for _, _, c, _, _ in done]
        low, high = beverloo_band(lows[0], case0.gravity, axisymmetric)
        ax.axhspan(low, high, color="0.82", label=f"Beverloo band, D_o = {lows[0]:g} m")
        ax.plot(x, rates, "bo-", label="PFEM (steady rate)")
        ax.set_xlabel(_x_label(study))
    ax.set_ylabel(f"volume flow rate of the whole silo [{volume_unit(case0)}/s]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{study.name}: discharge flow rate", fontsize=10)
    return _save(fig, outdir, f"{study.name}_flow_rate.png")


def _wall_profiles_figure(study, outdir, done) -> str:
    import matplotlib.pyplot as plt
    import numpy as np

    from dolfinx_pfem.analytic import hydrostatic_pressure, janssen_wall_pressure

    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(done)))
    top = 0.0
    for colour, (label, value, case, summary, rundir) in zip(colours, done):
        confinement = summary.get("confinement") or {}
        height = number_at(confinement, "settled_height_m")
        z, wall, _ = last_wall_profile(rundir)
        rho_g = case.material.density * case.gravity
        top = max(top, height if math.isfinite(height) else case.silo.fill_height)
        if study.name == "silo-hydrostatic":
            rms, _ = hydrostatic_deviation(z, wall, rho_g, height)
            ax.plot(wall / 1e3, z, ".-", color=colour, ms=3,
                    label=f"{_value_text(study, value)}: RMS dev. {100 * rms:.2g} % of ρgH")
            ax.plot(hydrostatic_pressure(height - z, rho_g) / 1e3, z, ":", color=colour, lw=1)
        else:
            K = number_at(confinement, "lateral_pressure_ratio")
            mu = case.silo.wall_friction
            hydraulic_radius = number_at(confinement, "hydraulic_radius_m")
            ax.plot(wall / 1e3, z, ".-", color=colour, ms=3, label=f"{_value_text(study, value)} (K = {K:.2f})")
            if all(math.isfinite(v) for v in (K, hydraulic_radius, height)):
                depth = np.linspace(0.0, height, 100)
                ax.plot(janssen_wall_pressure(depth, rho_g, K, mu, hydraulic_radius) / 1e3, height - depth, "--",
                        color=colour, lw=1)
    if study.name == "silo-hydrostatic":
        ax.plot([], [], "k:", lw=1, label="hydrostatic ρ g (H − z), H settled (per run)")
        ax.axhspan(0.0, HYDROSTATIC_BOTTOM_SHARE * top, color="0.9", zorder=0,
                   label=f"not compared (z < {HYDROSTATIC_BOTTOM_SHARE:g} H: floor corner)")
        case0 = done[0][2]
        title = (f"{study.name}: wall pressure, b1 = {case0.material.friction:g}, "
                 f"μ_wall = {case0.silo.wall_friction:g}, end of confinement")
    else:
        mu = done[0][2].silo.wall_friction
        ax.plot([], [], "k--", lw=1, label=f"Janssen with the measured K, μ_wall = {mu:g}")
        title = f"{study.name}: wall pressure at the end of confinement"
    ax.set_xlabel("wall pressure (contact) [kPa]")
    ax.set_ylabel("height z [m]")
    ax.set_ylim(0, 1.05 * top)
    ax.set_xlim(left=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return _save(fig, outdir, f"{study.name}_wall_pressure.png")
