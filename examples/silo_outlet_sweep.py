"""Flow rate of the quick silo against its outlet diameter, next to Beverloo's law.

One run per outlet diameter through the Python interface, then a post-processing step of our own: the steady
flow rate fitted to the discharged volume of each run's ``timeseries.csv`` (the last half of the discharge), the
exponent of Q ∝ D^n fitted across the outlets (Beverloo: 5/2 for a circular outlet) and a figure of both against
the summary's Beverloo band. Serial or under ``mpirun`` (every rank runs the script; rank 0 writes and prints)::

    python examples/silo_outlet_sweep.py                 # silo-quick, four outlets, minutes a run
    mpirun -n 2 python examples/silo_outlet_sweep.py --tiny   # a 1 m silo, two outlets, seconds
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from mpi4py import MPI

import dolfinx_pfem

FULL = {"outlets": (0.2, 0.24, 0.28, 0.32), "settings": {"time": {"end": 2.5}, "output": {"fields": False}}}
# A 1 m silo on a coarse mesh: filled in 0.1 s, opened at 0.2 s, material out from ~0.4 s.
TINY = {"outlets": (0.24, 0.32),
        "settings": {"silo": {"diameter": 1.0, "fill_height": 1.0, "outlet_edge_radius": 0.01, "fill_time": 0.1,
                              "outlet_open_time": 0.2},
                     "mesh": {"size": 0.1, "fine_size": 0.04},
                     "time": {"end": 0.6}, "output": {"every": 0.05, "fields": False, "figures": False}}}


def steady_rate(rundir: Path, opening: float) -> float:
    """The volume flow rate, m³/s, fitted to the discharged volume over the last half of the discharge."""
    with open(rundir / "timeseries.csv", newline="") as handle:
        rows = [(float(row["time_s"]), float(row["discharged_volume_m3"])) for row in csv.DictReader(handle)]
    t, out = np.array([row for row in rows if row[0] > opening]).T
    late = t >= 0.5 * (t[0] + t[-1])
    return float(np.polyfit(t[late], out[late], 1)[0]) if late.sum() >= 2 else float("nan")


def figure(path: Path, outlets, rates, bands) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    low, high = np.array(bands).T
    ax.fill_between(outlets, low, high, alpha=0.3, label="Beverloo band")
    ax.plot(outlets, rates, "o-", label="PFEM, fitted")
    ax.set_xlabel("outlet diameter D [m]")
    ax.set_ylabel("volume flow rate Q [m³/s]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="CI settings: a 1 m silo, two outlets, seconds a run")
    parser.add_argument("--out", type=Path, default=Path("results/example-silo-outlets"))
    args = parser.parse_args(argv)
    plan = TINY if args.tiny else FULL
    rank0 = MPI.COMM_WORLD.rank == 0
    rates, bands = [], []
    for outlet in plan["outlets"]:
        case = dolfinx_pfem.load_case("silo-quick", silo__outlet_diameter=outlet, **plan["settings"])
        summary = dolfinx_pfem.run(case, args.out / f"outlet-{outlet:g}")
        rate = steady_rate(args.out / f"outlet-{outlet:g}", case.silo.outlet_open_time) if rank0 else None
        rates.append(MPI.COMM_WORLD.bcast(rate, root=0))
        bands.append(summary["beverloo_band_m3_s"])
    usable = np.isfinite(rates) & (np.array(rates) > 0)
    exponent = float(np.polyfit(np.log(np.array(plan["outlets"])[usable]), np.log(np.array(rates)[usable]), 1)[0]) \
        if usable.sum() >= 2 else float("nan")
    if rank0:
        figure(args.out / "flow_rate_vs_outlet.png", plan["outlets"], rates, bands)
        for outlet, rate, (low, high) in zip(plan["outlets"], rates, bands):
            print(f"D = {outlet:.3g} m: Q = {rate:.4g} m³/s (Beverloo {low:.4g} to {high:.4g})")
        print(f"Q ∝ D^{exponent:.2f} (Beverloo: 2.5); figure: {args.out / 'flow_rate_vs_outlet.png'}")
    return {"outlets": list(plan["outlets"]), "rates_m3_s": rates, "beverloo_m3_s": bands, "exponent": exponent}


if __name__ == "__main__":
    main()
