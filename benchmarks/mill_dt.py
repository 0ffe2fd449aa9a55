"""Lab mill: the measured revolution's results against the largest time step, and what each costs.

Reads finished mill runs that differ in their largest Δt (`[time] max_dt`, or `[mill] step_angle`/ω as the summary's
`max_dt_s`; from each run's `summary.json` and resolved `case.toml`), e.g.

    M=".venv/bin/dolfinx-pfem run mill --set mill.speed_fraction=0.95 --set mill.step_angle=1"   # 1 rad: no bound
    OPENBLAS_NUM_THREADS=1 $M --out results/m95-1ms
    OPENBLAS_NUM_THREADS=1 $M --out results/m95-05ms --set time.max_dt=5e-4
    OPENBLAS_NUM_THREADS=1 $M --out results/m95-025ms --set time.max_dt=2.5e-4
    .venv/bin/python benchmarks/mill_dt.py results/m95-1ms results/m95-05ms results/m95-025ms ...

Per run: speed, max Δt, steps, wall time, the three torques and their relative differences, mean power, the
torque's dominant period over the lifter passage period, the dynamic angle of repose, volume drift and the deepest
penetration. Writes `benchmarks/results/mill_dt.json` and `mill_dt.png` (accuracy against max Δt and wall time:
the mill's speed-accuracy chart).
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ("steps", "wall_time_s", "mean_torque_nm", "torque_energy_nm", "torque_lever_arm_nm",
          "energy_vs_tractions_rel", "lever_arm_vs_tractions_rel", "mean_power_w",
          "torque_period_over_lifter_period", "lifter_band_period_over_lifter_period", "repose_angle_deg", "volume_drift_rel", "max_penetration_m")


def run_row(directory: Path) -> dict:
    """The Δt, cost and accuracy figures of one finished run directory."""
    summary = json.loads((directory / "summary.json").read_text())
    case = tomllib.loads((directory / "case.toml").read_text())
    max_dt = summary.get("max_dt_s", case["time"]["max_dt"])      # with [mill] step_angle the summary has it
    return {"run": str(directory), "speed_fraction": summary["speed_fraction"], "max_dt_s": max_dt,
            **{key: summary[key] for key in FIELDS}}


def chart(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for speed in sorted({row["speed_fraction"] for row in rows}):
        mine = sorted((row for row in rows if row["speed_fraction"] == speed), key=lambda row: row["max_dt_s"])
        dt = [1e3 * row["max_dt_s"] for row in mine]
        label = f"{100 * speed:.0f} % of critical"
        axes[0].plot(dt, [row["mean_torque_nm"] for row in mine], "o-", label=label)
        line, = axes[1].plot(dt, [row["torque_period_over_lifter_period"] for row in mine], "o-",
                             label=f"{label}: strongest")
        axes[1].plot(dt, [row["lifter_band_period_over_lifter_period"] for row in mine], "s--", mfc="none",
                     color=line.get_color(), label=f"{label}: strongest within ±25 % of the lifter period")
        axes[2].plot([row["wall_time_s"] / 60.0 for row in mine], [row["mean_torque_nm"] for row in mine], "o-",
                     label=label)
        for row in mine:
            axes[2].annotate(f"{1e3 * row['max_dt_s']:.2g} ms", (row["wall_time_s"] / 60.0, row["mean_torque_nm"]),
                             fontsize=7, xytext=(3, 3), textcoords="offset points")
    axes[0].set(xlabel="max Δt (ms)", ylabel="mean traction torque (N·m)", xscale="log")
    axes[1].axhspan(0.95, 1.05, color="0.9", label="±5 %")
    axes[1].set(xlabel="max Δt (ms)", ylabel="torque period / lifter period", xscale="log")
    axes[2].set(xlabel="wall time (min, shared machine)", ylabel="mean traction torque (N·m)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("lab mill: measured revolution against the largest time step")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="finished mill run directories")
    parser.add_argument("--out", type=Path, default=RESULTS / "mill_dt.json")
    args = parser.parse_args(argv)
    missing = [str(d) for d in args.runs if not (d / "summary.json").exists()]
    if missing:
        print(f"error: no summary.json in {', '.join(missing)}", file=sys.stderr)
        return 2
    rows = [run_row(directory) for directory in args.runs]
    from record import write_record

    write_record(args.out, rows)
    chart(rows, args.out.with_suffix(".png"))
    print("| speed | max Δt ms | steps | wall min | traction N·m | energy | lever arm | power W | period/lifter "
          "(lifter band) | repose ° | drift | penetration mm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in sorted(rows, key=lambda row: (row["speed_fraction"], -row["max_dt_s"])):
        print(f"| {100 * row['speed_fraction']:.0f} % | {1e3 * row['max_dt_s']:.3g} | {row['steps']:,} "
              f"| {row['wall_time_s'] / 60:.1f} | {row['mean_torque_nm']:.2f} "
              f"| {100 * row['energy_vs_tractions_rel']:+.1f} % | {100 * row['lever_arm_vs_tractions_rel']:+.1f} % "
              f"| {row['mean_power_w']:.1f} | {row['torque_period_over_lifter_period']:.3f} "
              f"({row['lifter_band_period_over_lifter_period']:.3f}) "
              f"| {row['repose_angle_deg']:.1f} | {100 * row['volume_drift_rel']:+.2f} % "
              f"| {1e3 * row['max_penetration_m']:.1f} |")
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
