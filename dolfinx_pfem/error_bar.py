"""``dolfinx-pfem run CASE --error-bar``: a run's headline numbers with their discretisation error bars.

The case runs as given (mesh 1, into DIR) and on two coarser meshes, `[mesh] size` and `fine_size` × r and × r²
(r = ``--refinement-ratio``, default √2: each coarser mesh has about half the nodes of the next), into
DIR/error-bar/coarse-1 and coarse-2. Every other setting, the adaptive Δt's travel limit included, is the
case's, so Δt refines with the mesh. Each headline of the scene (:data:`HEADLINES`) gets the grid-convergence
index of the fine run (`grid_convergence`: observed order, Richardson value, safety factor and whether the
three meshes are in the asymptotic range), written into DIR/summary.json under ``error_bar``, DIR/error_bar.csv
and DIR/error_bar.png.

The mill's mean power has a second term: the standard error SE of the mean over the measured window (batch
means, `scenes.mill.report.power_standard_error`). The bar is U = √(GCI² + (2 SE)²): two standard errors are
about the 95 % coverage the GCI's safety factor aims at.

The formal order of every headline is taken as 1 in h: the P1 interpolation of the free and wall surfaces
and the first-order layer of cells at the outlet's lip and along the tools set the error of a flow rate, a
runout or a power (the k_eff of the silo's flow rate is about one outlet cell).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from dolfinx_pfem.errors import ConfigError, SimulationError
from dolfinx_pfem.grid_convergence import grid_convergence

#: The default refinement ratio between the three meshes (Roache asks for at least 1.3).
REFINEMENT_RATIO = math.sqrt(2.0)
#: The formal order in h of the headlines (see the module's docstring).
FORMAL_ORDER = 1.0
#: Where the coarse runs go, inside the run's directory.
SUBDIRECTORY = "error-bar"


def _stagnant_mean(summary: dict) -> float | None:
    levels = [f for f in summary.get("stagnant_fraction") or [] if f is not None]
    return sum(levels) / len(levels) if levels else None


def _peak_wall_pressure(summary: dict) -> float | None:
    design = summary.get("wall_pressure_design") or {}
    if design.get("max_over_saturation") is None or design.get("saturation_pressure_pa") is None:
        return None
    return design["max_over_saturation"] * design["saturation_pressure_pa"]


@dataclass(frozen=True)
class Headline:
    """One headline number of a scene: its name in the summary, unit, label and how to read it (None: absent)."""

    name: str
    unit: str
    label: str
    read: Callable[[dict], float | None]


def _key(name: str) -> Callable[[dict], float | None]:
    return lambda summary: summary.get(name)


HEADLINES: dict[str, tuple[Headline, ...]] = {
    "silo": (Headline("volume_flow_rate_m3_s", "m³/s", "flow rate", _key("volume_flow_rate_m3_s")),
             Headline("stagnant_fraction_mean", "1", "stagnant fraction (mean of the marker levels)", _stagnant_mean),
             Headline("peak_wall_pressure_pa", "Pa", "largest wall pressure at the opening", _peak_wall_pressure)),
    "mill": (Headline("mean_power_w", "W", "mean power", _key("mean_power_w")),
             Headline("torque_period_s", "s", "torque period", _key("torque_period_s"))),
    "column": (Headline("runout_m", "m", "runout", _key("runout_m")),
               Headline("final_height_m", "m", "final height", _key("final_height_m"))),
}


def coarse_settings(case, ratio: float) -> list[tuple[str, list[str]]]:
    """(label, overrides) of the two coarser runs of `case` at mesh sizes × `ratio` and × `ratio`²."""
    if not (math.isfinite(ratio) and ratio >= 1.1):
        raise ConfigError(f"--refinement-ratio {ratio!r}: must be at least 1.1 (Roache asks for 1.3 or more)")
    runs = []
    for level in (1, 2):
        scale = ratio**level
        runs.append((f"coarse-{level}", [f"mesh.size={case.mesh.size * scale!r}",
                                         f"mesh.fine_size={case.mesh.fine_size * scale!r}",
                                         f'case.name="{case.name}-coarse-{level}"']))
    return runs


def headline_bars(scene: str, sizes: list[float], summaries: list[dict]) -> dict:
    """{headline: its bar} from the summaries of the fine and the two coarse runs (same order as `sizes`, fine
    first). A headline one of the runs lacks gets ``{"value": …, "error_bar": None, "reason": …}``."""
    bars = {}
    for headline in HEADLINES[scene]:
        values = [headline.read(summary) for summary in summaries]
        entry = {"unit": headline.unit, "label": headline.label, "sizes_m": sizes, "values": values}
        if any(v is None or not math.isfinite(v) for v in values):
            bars[headline.name] = {**entry, "value": values[0], "error_bar": None,
                                   "reason": "not measured on every mesh"}
            continue
        bar = grid_convergence(tuple(sizes), tuple(values), FORMAL_ORDER).as_dict()
        bars[headline.name] = {**entry, **bar, "grid_error_bar": bar["error_bar"]}
    if scene == "mill" and bars["mean_power_w"]["error_bar"] is not None:
        _add_scatter(bars["mean_power_w"], summaries[0].get("mean_power_standard_error_w"))
    return bars


def _add_scatter(bar: dict, standard_error: float | None) -> None:
    """Combine the mill power's grid bar with its revolution scatter: U = √(GCI² + (2 SE)²)."""
    bar["standard_error"] = standard_error
    if standard_error is None or not math.isfinite(standard_error):
        bar["scatter_note"] = "fewer than two batches measured: no standard error, the grid bar alone"
        return
    bar["error_bar"] = math.hypot(bar["grid_error_bar"], 2.0 * standard_error)
    bar["relative"] = bar["error_bar"] / abs(bar["value"]) if bar["value"] else math.inf


def write_table(path: Path, bars: dict) -> None:
    """error_bar.csv: one row per headline."""
    columns = ("headline", "unit", "value", "error_bar", "relative", "extrapolated", "observed_order", "order_used",
               "safety_factor", "convergence", "asymptotic", "grid_error_bar", "standard_error")
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for name, bar in bars.items():
            writer.writerow([name, *(bar.get(column, "") if bar.get(column) is not None else ""
                                     for column in columns[1:])])


def draw(path: Path, bars: dict) -> str:
    """error_bar.png: each headline against the cell size, its Richardson value at h = 0 and the fine run's bar."""
    from dolfinx_pfem.plots import plt, save

    fig, axes = plt.subplots(1, len(bars), figsize=(4.2 * len(bars), 3.6), squeeze=False)
    for ax, (name, bar) in zip(axes[0], bars.items()):
        sizes = [1000.0 * h for h in bar["sizes_m"]]
        ax.plot(sizes, bar["values"], "o-", color="C0", label="runs")
        if bar["error_bar"] is not None:
            ax.errorbar([sizes[0]], [bar["value"]], yerr=[bar["error_bar"]], color="C3", capsize=4,
                        label=f"±{100 * bar['relative']:.1f} % ({bar['convergence']}"
                              f"{', asymptotic' if bar['asymptotic'] else ''})")
            ax.plot([0.0], [bar["extrapolated"]], "s", color="C2", label="Richardson value")
        ax.set_xlim(left=0.0)
        ax.set_xlabel("mesh size (fine_size), mm")
        ax.set_ylabel(f"{name} ({bar['unit']})")
        ax.set_title(bar["label"], fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def run_with_error_bar(source, overrides, out, ratio: float = REFINEMENT_RATIO) -> dict:
    """Run the case `source` with `overrides` (as ``run`` takes them) into `out`, then on two coarser meshes
    (collective); returns the fine run's summary with its ``error_bar``. Every case is validated before anything
    runs (ConfigError); raises SimulationError, after writing what it has, when a coarse run fails."""
    from mpi4py import MPI

    from dolfinx_pfem import api, scenes
    from dolfinx_pfem.io import write_summary

    case = api.load_case(source, overrides)
    scenes.validate(case)
    coarse = []
    for label, items in coarse_settings(case, ratio):
        try:
            coarse.append((label, api.load_case(source, [*overrides, *items])))
            scenes.validate(coarse[-1][1])
        except ConfigError as exc:
            raise ConfigError(f"--error-bar: the {label} run's mesh ({', '.join(items[:2])}): {exc}") from None
    outdir = api.run_directory(case, out)
    summary = api.run(case, outdir)
    summaries, failed = [summary], None
    for label, coarse_case in coarse:
        try:
            summaries.append(api.run(coarse_case, outdir / SUBDIRECTORY / label))
        except SimulationError as exc:
            failed = f"{label} ({outdir / SUBDIRECTORY / label}) failed: {exc}"
            break
    comm = MPI.COMM_WORLD
    sizes = [case.mesh.fine_size * ratio**level for level in range(3)]
    record = {"refinement_ratio": ratio, "runs": [str(outdir)] + [str(outdir / SUBDIRECTORY / label)
                                                                  for label, _ in coarse]}
    if failed is None:
        record["headlines"] = headline_bars(case.scene, sizes, summaries)
    else:
        record["status"] = failed
    summary = {**summary, "error_bar": record}
    if comm.rank == 0:
        if failed is None:
            write_table(outdir / "error_bar.csv", record["headlines"])
            if case.output.figures:
                summary["figures"] = [*summary.get("figures", []), draw(outdir / "error_bar.png", record["headlines"])]
    write_summary(comm, outdir / "summary.json", summary)
    summary = comm.bcast(summary, root=0)
    if failed is not None:
        raise SimulationError(f"--error-bar: {failed}; the fine run's results are in {outdir}/")
    return summary
