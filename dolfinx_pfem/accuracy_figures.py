"""The charts of an accuracy study (`accuracy`): per headline, the relative error against CPU seconds on log-log
axes, each run coloured by the knob it turns, the Pareto front and the built-in case marked."""

from __future__ import annotations

from pathlib import Path

KNOB_COLOURS = {"mesh": "C0", "time step": "C1", "scheme": "C2", "remesh": "C4", "law": "C3"}


def pareto_front(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points (cost, error) no other point beats on both: sorted by cost, each more accurate than all cheaper."""
    front, best = [], float("inf")
    for cost, error in sorted(points):
        if error < best:
            front.append((cost, error))
            best = error
    return front


def draw_charts(outdir: Path, name: str, headlines, rows: list[dict], refs: dict) -> list[str]:
    """<name>_<headline>.png for each headline with a reference; returns their names."""
    from dolfinx_pfem.plots import plt, save

    names = []
    for headline in headlines:
        reference = refs.get(headline.name, {})
        usable = [r for r in rows if r.get(f"{headline.name}_error") is not None and r["cpu_s"] > 0]
        if reference.get("value") is None or not usable:
            continue
        floor = max(reference.get("uncertainty_rel") or 0.0, 1e-4)
        error = {r["run"]: abs(r[f"{headline.name}_error"]) for r in usable}
        # On a log axis an error of 0 has no place: errors below 0.3 of the grey band are drawn at its foot.
        shown = {run: max(e, 0.3 * floor) for run, e in error.items()}
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        for knob, colour in KNOB_COLOURS.items():
            chosen = [r for r in usable if r["knob"] == knob]
            ax.scatter([r["cpu_s"] for r in chosen], [shown[r["run"]] for r in chosen], color=colour, label=knob,
                       zorder=3)
            for r in chosen:
                ax.annotate(r["run"], (r["cpu_s"], shown[r["run"]]), fontsize=6, xytext=(3, 2),
                            textcoords="offset points")
        front = pareto_front([(r["cpu_s"], error[r["run"]]) for r in usable])
        ax.step([c for c, _ in front], [max(e, 0.3 * floor) for _, e in front], where="post", color="k", lw=0.8,
                label="Pareto front")
        for r in (r for r in usable if r.get("built_in")):
            ax.scatter([r["cpu_s"]], [shown[r["run"]]], marker="*", s=220, facecolor="none", edgecolor="k",
                       label=f"built-in case {r['built_in']}", zorder=4)
        ax.axhspan(1e-12, floor, color="0.9", label="below the reference's uncertainty")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(bottom=0.2 * floor)
        ax.set_xlabel("CPU seconds")
        ax.set_ylabel(f"|relative error| of {headline.name}")
        ax.set_title(f"{name}: {headline.label} (reference {reference['value']:.4g} {headline.unit} "
                     f"± {100 * floor:.1f} %)", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        names.append(save(fig, outdir / f"{name}_{headline.name}.png"))
    return names
