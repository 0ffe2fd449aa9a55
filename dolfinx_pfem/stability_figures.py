"""The stability map of one problem (`stability`): one panel per scheme, the fixed Δt across (log scale), the
mesh size up, each run's class as its marker."""

from __future__ import annotations

from pathlib import Path

#: (marker, colour, label) of each class; failures by reason.
STYLES = {
    "reference": ("*", "k", "reference"),
    "accurate": ("o", "#2a9d2a", "within 5 % of the reference"),
    "inaccurate": ("s", "#e69f00", "completes, further off"),
    "completed": ("D", "0.6", "completes (no reference)"),
    "NaN": ("X", "#c00000", "NaN"),
    "inverted element": ("v", "#c00000", "inverted element"),
    "Newton iteration failed": ("P", "#c00000", "Newton fails"),
    "linear solver failed": ("h", "#c00000", "linear solver fails"),
    "contact blow-up": ("^", "#c00000", "contact blow-up"),
    "energy growth": ("d", "#c00000", "energy growth"),
    "time limit (a hang, or far too slow)": ("x", "#800080", "time limit"),
    "other": ("+", "#c00000", "other failure"),
}


def _style(row: dict) -> tuple:
    if row["class"] != "failed":
        return STYLES[row["class"]]
    reason = row["reason"] if row["reason"] in STYLES else "other"
    return STYLES[reason]


def draw_map(path: Path, problem: str, rows: list[dict]) -> str:
    """stability_<problem>.png from the problem's rows of the table."""
    from dolfinx_pfem.plots import plt, save

    schemes = list(dict.fromkeys(row["scheme"] for row in rows))
    fig, axes = plt.subplots(1, len(schemes), figsize=(3.3 * len(schemes), 4.0), sharey=True, squeeze=False)
    shown = {}
    for ax, scheme in zip(axes[0], schemes):
        for row in (r for r in rows if r["scheme"] == scheme):
            marker, colour, label = _style(row)
            handle = ax.scatter([row["dt_s"]], [1000.0 * row["fine_size_m"]], marker=marker, color=colour, s=60)
            shown.setdefault(label, handle)
        ax.set_xscale("log")
        ax.set_title(scheme, fontsize=9)
        ax.set_xlabel("fixed Δt, s")
        ax.grid(True, which="major", lw=0.3)
    axes[0][0].set_ylabel("cell size (fine_size), mm")
    fig.legend(list(shown.values()), list(shown), loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncol=min(5, len(shown)), fontsize=7, frameon=False)
    fig.suptitle(f"stability map: {problem}", fontsize=10)
    fig.tight_layout(rect=(0, 0.16, 1, 0.95))
    return save(fig, path)
