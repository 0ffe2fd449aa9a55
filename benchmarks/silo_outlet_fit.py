"""The quick silo's dead layer at the outlet: Beverloo's k_eff fitted on each mesh from two outlet sizes.

On each mesh the steady flow rate of two outlets D_1 < D_2 gives Beverloo's Q = C √g (D − k_eff)^{5/2} exactly:
Q^{2/5} is linear in D, so k_eff = D − Q^{2/5}/slope (m), and C follows. k_eff is reported against the outlet
cell size h_o (`[mesh] fine_size`); a k_eff that scales with h_o is a dead layer set by the numerics, not by the
grain (Beverloo's k d is about 1.4 grain diameters).

    .venv/bin/python benchmarks/silo_outlet_fit.py --workdir /tmp/outlet_fit [--code DIR] [--label NAME]

`--code DIR` runs another checkout of the package (its directory goes first on PYTHONPATH), so two revisions can be
compared on one machine; `--reuse` re-reads finished runs. Writes `results/silo_outlet_fit[_LABEL].json`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SIZES = ((0.1, 0.04), (0.07, 0.028), (0.05, 0.02))
"""(`[mesh] size`, `fine_size`) in m, the three coarser meshes of benchmarks/silo_cost.py."""
OUTLETS = (0.24, 0.36)
"""Outlet diameters D_o, m (the quick silo's, and 1.5× it)."""
END = 3.0
"""s: the gate opens at 0.5 s; the summary's rate is fitted over the second half of the discharge."""
GRAVITY = 9.81


def run(workdir: Path, code: Path | None, size: tuple[float, float], outlet: float, reuse: bool) -> dict:
    """One silo-quick discharge; returns its summary."""
    out = workdir / f"h{size[1]}_D{outlet}"
    if not (reuse and (out / "summary.json").is_file()):
        overrides = {"mesh.size": size[0], "mesh.fine_size": size[1], "silo.outlet_diameter": outlet,
                     "time.end": END, "output.fields": "false", "output.figures": "false"}
        args = [sys.executable, "-m", "dolfinx_pfem", "run", "silo-quick", "--out", str(out)]
        for key, value in overrides.items():
            args += ["--set", f"{key}={value}"]
        env = dict(os.environ)
        if code is not None:
            env["PYTHONPATH"] = f"{code}{os.pathsep}{env.get('PYTHONPATH', '')}"
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "run.log", "w") as log:
            subprocess.run(args, env=env, cwd=code or HERE.parent, stdout=log, stderr=subprocess.STDOUT, check=True)
    return json.loads((out / "summary.json").read_text())


def fit(outlets: tuple[float, float], rates: tuple[float, float]) -> tuple[float, float]:
    """(k_eff, m; C) of Q = C √g (D − k_eff)^{5/2} through two (D, Q) points."""
    (d1, d2), (q1, q2) = outlets, rates
    slope = (q2**0.4 - q1**0.4) / (d2 - d1)
    k_eff = d1 - q1**0.4 / slope
    return k_eff, slope**2.5 / math.sqrt(GRAVITY)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", type=Path, required=True)
    parser.add_argument("--code", type=Path, help="checkout of the package to run (default: this one)")
    parser.add_argument("--label", default="", help="suffix of the results file")
    parser.add_argument("--reuse", action="store_true", help="re-read finished runs")
    args = parser.parse_args(argv)
    rows = []
    for size in SIZES:
        summaries = [run(args.workdir, args.code, size, outlet, args.reuse) for outlet in OUTLETS]
        rates = tuple(s["volume_flow_rate_m3_s"] for s in summaries)
        k_eff, coefficient = fit(OUTLETS, rates)
        rows.append({"size_m": size[0], "outlet_cell_m": size[1], "nodes": [s["nodes"] for s in summaries],
                     "outlets_m": list(OUTLETS), "flow_rates_m3_s": list(rates), "k_eff_m": k_eff,
                     "k_eff_over_outlet_cell": k_eff / size[1], "beverloo_c": coefficient,
                     "wall_time_s": [s["wall_time_s"] for s in summaries]})
        print(f"h_o {size[1]:.3f} m: Q {rates[0]:.4g}, {rates[1]:.4g} m³/s → k_eff {k_eff * 1e3:.1f} mm "
              f"= {k_eff / size[1]:.2f} h_o, C {coefficient:.3f}", flush=True)
    name = "silo_outlet_fit" + (f"_{args.label}" if args.label else "") + ".json"
    (HERE / "results" / name).write_text(json.dumps({
        "command": "python3 benchmarks/silo_outlet_fit.py " + " ".join(argv or sys.argv[1:]),
        "code": str(args.code or HERE.parent), "end_s": END, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
