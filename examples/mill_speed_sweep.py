"""Power draw of the lab mill against its rotation speed.

One run of the built-in ``mill`` case per speed (a fraction of the critical speed) through the Python interface,
then a figure of the mean power over the measured revolution against the speed, with the estimate from the
charge's weight acting at its rest centroid turned by the measured angle of repose (``power_repose_w``), and a
table ``power_vs_speed.csv``. Serial or under ``mpirun`` (every rank runs the script; rank 0 writes and prints)::

    python examples/mill_speed_sweep.py                  # four speeds, the paper's mesh, tens of minutes a run
    mpirun -n 2 python examples/mill_speed_sweep.py --tiny   # two speeds, a coarse mesh, a tenth of a turn
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from mpi4py import MPI

import dolfinx_pfem

FULL = {"speeds": (0.35, 0.5, 0.65, 0.8), "settings": {"output": {"fields": False}}}
# A coarse mesh, the speed ramped up in 0.1 s, then a tenth of a revolution measured.
TINY = {"speeds": (0.35, 0.65),
        "settings": {"mesh": {"size": 0.012, "fine_size": 0.012}, "time": {"max_dt": 2e-3},
                     "mill": {"ramp_time": 0.1, "revolutions": 0.1, "step_angle": 1.0},
                     "output": {"every": 0.01, "fields": False, "figures": False}}}
COLUMNS = ("speed_fraction", "speed_rpm", "mean_power_w", "power_repose_w", "mean_torque_nm", "repose_angle_deg")


def figure(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    speeds = [row["speed_fraction"] for row in rows]
    ax.plot(speeds, [row["mean_power_w"] for row in rows], "o-", label="PFEM, drum tractions")
    ax.plot(speeds, [row["power_repose_w"] for row in rows], "s--", label="weight at the repose angle")
    ax.set_xlabel("speed / critical speed")
    ax.set_ylabel("mean power [W]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="CI settings: two speeds, a coarse mesh, seconds a run")
    parser.add_argument("--out", type=Path, default=Path("results/example-mill-speeds"))
    args = parser.parse_args(argv)
    plan = TINY if args.tiny else FULL
    rows = []
    for speed in plan["speeds"]:
        case = dolfinx_pfem.load_case("mill", mill__speed_fraction=speed, **plan["settings"])
        summary = dolfinx_pfem.run(case, args.out / f"speed-{speed:g}")
        rpm = summary["omega_rad_s"] * 60.0 / (2.0 * math.pi)
        rows.append({"speed_fraction": speed, "speed_rpm": rpm, **{key: summary[key] for key in COLUMNS[2:]}})
    if MPI.COMM_WORLD.rank == 0:
        with open(args.out / "power_vs_speed.csv", "w", newline="") as handle:
            writer = csv.DictWriter(handle, COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        figure(args.out / "power_vs_speed.png", rows)
        for row in rows:
            print(f"{row['speed_fraction']:.2f} of critical ({row['speed_rpm']:.1f} rpm): {row['mean_power_w']:.3g} W "
                  f"(repose estimate {row['power_repose_w']:.3g} W, repose {row['repose_angle_deg']:.1f}°)")
        print(f"table: {args.out / 'power_vs_speed.csv'}; figure: {args.out / 'power_vs_speed.png'}")
    return rows


if __name__ == "__main__":
    main()
