"""Side by side: the headline numbers of silo runs made by two revisions of the code (a before/after table).

Usage::

    .venv/bin/python benchmarks/silo_before_after.py BEFORE_DIR AFTER_DIR [--json results/NAME.json]

Each directory is the output of ``dolfinx-pfem run silo-quick --out DIR`` (or of any silo case). The table gives
the flow rate (whole silo, m³/s), the stagnant fraction per marker level, the largest node speed (m/s), the
largest penetration (m), the lateral pressure ratio K and the wall pressure at the bottom at the opening (Pa), the
Janssen deviation, and the bottom material pressure rise during the discharge. A run made before `summary.json`
reported the whole plane-strain silo is taken as it was written (the two agree in axisymmetry).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROWS = [
    ("volume flow rate, m³/s", ("volume_flow_rate_m3_s",)),
    ("stagnant fraction per level", ("stagnant_fraction",)),
    ("flow pattern", ("flow_pattern",)),
    ("largest node speed, m/s", ("max_velocity_m_s",)),
    ("largest penetration, m", ("max_penetration_m",)),
    ("lateral pressure ratio K at the opening", ("confinement", "lateral_pressure_ratio")),
    ("wall pressure at the bottom at the opening, Pa", ("confinement", "wall_pressure_bottom_pa")),
    ("Janssen RMS deviation", ("confinement", "wall_pressure_rms_dev_rel")),
    ("wall load / weight at the opening", ("confinement", "wall_force_over_weight")),
    ("bottom material pressure rise", ("bottom_wall_pressure_rise_rel",)),
    ("volume change", ("volume_change_rel",)),
    ("steps", ("steps",)),
    ("wall time, s", ("wall_time_s",)),
]


def headline(summary: dict, path: tuple[str, ...]):
    """The value at `path` in a summary, or None where that run did not write it."""
    value = summary
    for key in path:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def formatted(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, list):
        return ", ".join(formatted(v) for v in value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--json", type=Path, help="also write the two columns to this JSON file")
    args = parser.parse_args(argv)
    runs = {name: json.loads((folder / "summary.json").read_text())
            for name, folder in (("before", args.before), ("after", args.after))}
    print("| quantity | before | after |\n|---|---|---|")
    table = {}
    for label, path in ROWS:
        values = {name: headline(summary, path) for name, summary in runs.items()}
        table[label] = values
        print(f"| {label} | {formatted(values['before'])} | {formatted(values['after'])} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"before": str(args.before), "after": str(args.after), "rows": table},
                                        indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
